//! Every enumerated option of the command line as a `clap::ValueEnum` (its possible values in
//! `--help`, in errors and in shell completions), mapped to the library's types.

use clap::ValueEnum;
use egomap::io::poses::PoseFormat;

/// The name clap shows and parses for a value.
pub fn name<T: ValueEnum>(value: &T) -> String {
    value
        .to_possible_value()
        .map(|v| v.get_name().to_string())
        .unwrap_or_default()
}

/// A trajectory file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PoseFormatArg {
    /// 12 numbers a line (row-major 3×4), line i = frame i.
    Kitti,
    /// `t tx ty tz qx qy qz qw`, matched by time.
    Tum,
    /// BALM's `alidarPose.csv`.
    Balm,
}

impl From<PoseFormatArg> for PoseFormat {
    fn from(arg: PoseFormatArg) -> Self {
        match arg {
            PoseFormatArg::Kitti => Self::Kitti,
            PoseFormatArg::Tum => Self::Tum,
            PoseFormatArg::Balm => Self::Balm,
        }
    }
}

/// A simulated world.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum WorldArg {
    /// Furnished rooms off a corridor.
    Indoor,
    /// A road loop over a hill with buildings, trees and cars.
    Outdoor,
    /// The indoor storey in a yard.
    Mixed,
    /// A corridor between two rows of identical rooms (self-similar: wrong loops to refuse).
    #[value(name = "identical_rooms")]
    IdenticalRooms,
}

/// A simulated scanner.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ScannerArg {
    /// A Hokuyo-like 2D laser on a rotating mount (2 Hz half-rotation scans).
    Rotating2d,
    /// A VLP-16-like spinning lidar (10 Hz).
    Vlp16,
    /// An OS1-64-like spinning lidar (10 Hz).
    #[value(name = "os1-64")]
    Os1_64,
}

/// The simulated vehicle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PlatformArg {
    /// A multicopter (every world).
    Mav,
    /// A car (the outdoor world).
    Car,
}

/// What `egomap sim` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum SimFormatArg {
    /// A folder of PCD frames with gt.tum and odom.tum.
    Pcd,
    /// One MCAP file (`--out` is the file).
    Mcap,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_names_are_the_librarys() {
        let scanners: Vec<String> = ScannerArg::value_variants().iter().map(name).collect();
        assert_eq!(scanners, egomap::sim::ScannerKind::NAMES);
        let worlds: Vec<String> = WorldArg::value_variants().iter().map(name).collect();
        assert_eq!(worlds, egomap::sim::World::NAMES);
        for format in PoseFormatArg::value_variants() {
            let parsed: PoseFormat = name(format).parse().unwrap();
            assert_eq!(parsed, PoseFormat::from(*format));
        }
    }
}
