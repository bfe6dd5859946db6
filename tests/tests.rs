//! The integration tests: one binary, a module per area (keeps link time down).

mod map;
mod sim;
#[allow(dead_code)] // not every test module uses every helper
mod io;
mod support;
mod wire;
