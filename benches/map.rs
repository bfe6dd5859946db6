//! Map benchmarks (filled in next).

fn main() {}
