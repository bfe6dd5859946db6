//! Input and output at the edge: files and recordings.

#[cfg(feature = "mcap")]
pub mod mcap_read;
#[cfg(feature = "mcap")]
pub mod mcap_record;
#[cfg(feature = "mcap")]
mod mcap_writer;
pub mod pointcloud2;
