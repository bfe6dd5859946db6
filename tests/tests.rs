//! The integration tests: one binary, a module per area (keeps link time down).

mod map;
#[cfg(feature = "zenoh")]
mod server;
mod support;
mod wire;
