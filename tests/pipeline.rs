//! The odometry pipeline on simulated flights and drives, real sequences, and bad input.

mod metrics;
mod sim_runs;
