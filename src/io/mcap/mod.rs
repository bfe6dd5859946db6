//! MCAP files: the hardened reader every read path goes through, the bounded recorder, and
//! ground truth stored inside a recording.

mod ground_truth;
pub mod read;
pub mod record;
mod stream;
mod writer;

pub use ground_truth::{TOPIC_GT_POSE, gt_entry, read_ground_truth};
