//! Scans of an MCAP file as pipeline inputs: each scan with the odometry samples that came
//! before it in the file (our `egomap.v1.Scan` channels or ROS 2 `PointCloud2`).

use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use super::ScanInput;
use crate::OdomSample;
use crate::io::mcap::read::{McapReadError, ReadOptions, Record, RecordingReader};

/// The scans of an MCAP file in file order; a message that fails to decode is an `Err` item
/// and reading goes on; a damaged file ends early and [`McapScans::warning`] says why.
pub struct McapScans {
    reader: RecordingReader<BufReader<File>>,
    odom: Vec<OdomSample>,
}

impl McapScans {
    /// Opens `path`.
    pub fn open(path: &Path, options: ReadOptions) -> Result<Self, McapReadError> {
        Ok(Self {
            reader: RecordingReader::open(path, options)?,
            odom: Vec::new(),
        })
    }

    /// Why reading stopped before the end of the file, once the iteration is over.
    pub fn warning(&self) -> Option<&McapReadError> {
        self.reader.warning()
    }

    /// [`Self::warning`], taken out.
    pub fn take_warning(&mut self) -> Option<McapReadError> {
        self.reader.take_warning()
    }
}

impl Iterator for McapScans {
    type Item = Result<ScanInput, McapReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.reader.next()? {
                Ok(Record::Scan { scan, topic, .. }) => {
                    let odom = std::mem::take(&mut self.odom);
                    let name = format!("{topic} scan {}", scan.seq);
                    return Some(Ok(ScanInput { scan, odom, name }));
                }
                Ok(Record::Odometry { sample, .. }) => self.odom.push(sample),
                Ok(Record::Pose { .. }) => {}
                Err(e) => return Some(Err(e)),
            }
        }
    }
}
