//! The integration tests: one binary, a module per area (keeps link time down).

mod eval;
#[cfg(feature = "zenoh")]
mod faults;
mod fuzz;
#[allow(dead_code)] // not every test module uses every helper
mod io;
mod map;
mod registration;
#[cfg(feature = "zenoh")]
mod security;
#[cfg(feature = "zenoh")]
mod server;
mod sim;
mod support;
mod wire;
