//! The integration tests: one binary, a module per area (keeps link time down).

mod map;
mod support;
mod wire;
