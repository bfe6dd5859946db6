//! The integration tests: one binary, a module per area (keeps link time down).

#[cfg(feature = "mcap")]
mod mcap;
mod pointcloud2;
#[allow(dead_code)] // not every helper is used by every feature set
mod support;
mod wire;
