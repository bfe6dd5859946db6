//! The integration tests: one binary, a module per area (keeps link time down).
// Test helpers outside `#[test]` functions unwrap and use unbounded channels freely: a failure
// there is a test failure, and a test ends.
#![allow(clippy::unwrap_used, clippy::disallowed_methods)]

mod assembler;
#[cfg(all(feature = "zenoh", feature = "mcap"))]
mod cli;
#[cfg(all(feature = "zenoh", feature = "mcap"))]
mod demo;
mod detection;
mod eval;
#[cfg(feature = "zenoh")]
mod faults;
mod fuzz;
mod io;
mod map;
#[cfg(feature = "mcap")]
mod mcap;
mod pipeline;
mod pointcloud2;
#[cfg(feature = "mcap")]
mod record;
mod registration;
#[cfg(feature = "zenoh")]
mod ros2;
#[cfg(feature = "zenoh")]
mod security;
#[cfg(feature = "zenoh")]
mod server;
mod sim;
mod slam;
#[allow(dead_code)] // not every test module uses every helper
mod support;
mod wire;
