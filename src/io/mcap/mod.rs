//! MCAP files: the hardened reader every read path goes through, the bounded recorder, and
//! ground truth stored inside a recording.

mod entry;
pub mod foxglove;
mod ground_truth;
pub mod read;
pub mod record;
mod stream;
mod writer;

pub use ground_truth::{
    RecordedTruth, TOPIC_GT_POSE, ground_truth_from, gt_entry, read_ground_truth,
};
