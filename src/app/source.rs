//! Scans of an MCAP file as pipeline inputs: each scan with the odometry samples that came
//! before it in the file (our `egomap.v1.Scan` channels or ROS 2 `PointCloud2`).

use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use crate::io::mcap::read::{McapReadError, ReadOptions, Record, RecordingReader};
use crate::{OdomSample, Scan};

/// One pipeline input: a scan and the odometry samples received since the previous scan.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanInput {
    /// The scan.
    pub scan: Scan,
    /// Odometry samples, oldest first (may be empty).
    pub odom: Vec<OdomSample>,
}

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
}

impl Iterator for McapScans {
    type Item = Result<ScanInput, McapReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.reader.next()? {
                Ok(Record::Scan { scan, .. }) => {
                    let odom = std::mem::take(&mut self.odom);
                    return Some(Ok(ScanInput { scan, odom }));
                }
                Ok(Record::Odometry { sample, .. }) => self.odom.push(sample),
                Ok(Record::Pose { .. }) => {}
                Err(e) => return Some(Err(e)),
            }
        }
    }
}
