//! The odometry pipeline on simulated flights and drives, real sequences, and bad input.

mod bad_clocks;
mod bad_input;
mod gicp;
mod global;
pub(crate) mod imu;
mod lines;
mod metrics;
mod odometry_only;
mod real_data;
mod robust;
pub(crate) mod sim_runs;
