//! The integration tests: one binary, a module per area (keeps link time down).

mod eval;
mod io;
mod support;
