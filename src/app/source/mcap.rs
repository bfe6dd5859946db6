//! Scans of an MCAP file as pipeline inputs (our `egomap.v1.Scan` channels or ROS 2
//! `PointCloud2`), each with the odometry and IMU samples that came before it in the file (and
//! the IMU's mount from the `egomap.imu` metadata record), and the scans assembled from a
//! rotating 2D laser's lines and rotator readings (`egomap.v1.LaserLine`,
//! `egomap.v1.RotatorAngle`).

use std::collections::VecDeque;
use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use super::ScanInput;
use crate::app::recording_config::imu_mount_of;
use crate::assembler::{Assembler, AssemblerConfig, LaserInput};
use crate::config::ConfigError;
use crate::io::mcap::read::{McapReadError, ReadOptions, Record, RecordingReader};
use crate::pipeline::ImuMount;
use crate::{ImuSample, OdomSample};

/// The scans of an MCAP file in file order; a message that fails to decode is an `Err` item
/// and reading goes on; a damaged file ends early and [`McapScans::warning`] says why.
pub struct McapScans {
    reader: RecordingReader<BufReader<File>>,
    odom: Vec<OdomSample>,
    imu: Vec<ImuSample>,
    imu_mount: Option<ImuMount>,
    assembler: Assembler,
    ready: VecDeque<Result<ScanInput, McapReadError>>,
    finished: bool,
}

impl McapScans {
    /// Opens `path`; lines are assembled with the default [`AssemblerConfig`].
    pub fn open(path: &Path, options: ReadOptions) -> Result<Self, McapReadError> {
        let reader = RecordingReader::open(path, options)?;
        let metadata = crate::io::mcap::read::leading_metadata(path)?;
        let imu_mount = imu_mount_of(&metadata).map_err(|e| {
            McapReadError::Config(format!("{}: metadata `egomap.imu`: {e}", path.display()))
        })?;
        Ok(Self {
            reader,
            odom: Vec::new(),
            imu: Vec::new(),
            imu_mount,
            assembler: Assembler::new(AssemblerConfig::default())
                .map_err(|e| McapReadError::Config(e.to_string()))?,
            ready: VecDeque::new(),
            finished: false,
        })
    }

    /// Assembles lines with `config` instead of the default.
    pub fn assembling_with(mut self, config: AssemblerConfig) -> Result<Self, ConfigError> {
        self.assembler = Assembler::new(config)?;
        Ok(self)
    }

    /// The mount of the file's IMU (its `egomap.imu` metadata record), when it says it.
    pub fn imu_mount(&self) -> Option<ImuMount> {
        self.imu_mount
    }

    /// The input of `scan`: it takes the odometry and IMU samples read since the last one.
    fn input(&mut self, scan: crate::Scan, name: String) -> ScanInput {
        ScanInput {
            scan,
            odom: std::mem::take(&mut self.odom),
            imu: std::mem::take(&mut self.imu),
            name,
        }
    }

    /// The assembler (its counters).
    pub fn assembler(&self) -> &Assembler {
        &self.assembler
    }

    /// Why reading stopped before the end of the file, once the iteration is over.
    pub fn warning(&self) -> Option<&McapReadError> {
        self.reader.warning()
    }

    /// [`Self::warning`], taken out.
    pub fn take_warning(&mut self) -> Option<McapReadError> {
        self.reader.take_warning()
    }

    /// Feeds a line or reading to the assembler and queues what came out.
    fn assemble(&mut self, input: LaserInput) {
        if let Err(source) = self.assembler.push(input) {
            self.ready.push_back(Err(McapReadError::Assembly(source)));
        }
        self.collect();
    }

    /// Queues the assembled scans (with the odometry read so far) and the assembler's issues.
    fn collect(&mut self) {
        for issue in self.assembler.take_issues() {
            self.ready.push_back(Err(McapReadError::Assembly(issue)));
        }
        while let Some(scan) = self.assembler.pop_scan() {
            let name = format!("assembled scan {}", scan.seq);
            let input = self.input(scan, name);
            self.ready.push_back(Ok(input));
        }
    }
}

impl Iterator for McapScans {
    type Item = Result<ScanInput, McapReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(item) = self.ready.pop_front() {
                return Some(item);
            }
            if self.finished {
                return None;
            }
            match self.reader.next() {
                None => {
                    self.finished = true;
                    self.assembler.finish();
                    self.collect();
                }
                Some(Ok(Record::Scan { scan, topic, .. })) => {
                    let name = format!("{topic} scan {}", scan.seq);
                    return Some(Ok(self.input(scan, name)));
                }
                Some(Ok(Record::Odometry { sample, .. })) => self.odom.push(sample),
                Some(Ok(Record::Imu { sample, .. })) => self.imu.push(sample),
                Some(Ok(Record::Line { line, .. })) => self.assemble(LaserInput::Line(*line)),
                Some(Ok(Record::Rotator { angle, .. })) => {
                    self.assemble(LaserInput::Angle(angle));
                }
                Some(Ok(Record::Pose { .. })) => {}
                Some(Err(e)) => return Some(Err(e)),
            }
        }
    }
}
