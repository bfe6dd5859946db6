//! The integration tests: one binary, a module per area (keeps link time down).

mod eval;
mod io;
mod map;
#[cfg(feature = "mcap")]
mod mcap;
mod pointcloud2;
mod registration;
#[cfg(feature = "zenoh")]
mod server;
mod sim;
#[allow(dead_code)] // not every test module uses every helper
mod support;
mod wire;
