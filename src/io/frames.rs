//! A folder of frames (`.pcd`, `.bin`) in natural file-name order (`full9` before `full10`).

use super::{IoError, PointCloud, kitti, pcd};
use std::cmp::Ordering;
use std::path::{Path, PathBuf};

/// The `.pcd` and `.bin` files of `dir` (not recursive), in natural order. A folder without
/// frames is an error ([`IoError::NoFrames`]).
pub fn list_frames(dir: &Path) -> Result<Vec<PathBuf>, IoError> {
    let read_err = |source| IoError::Read {
        path: dir.to_path_buf(),
        source,
    };
    let mut frames = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(read_err)? {
        let path = entry.map_err(read_err)?.path();
        if path.is_file() && frame_kind(&path).is_some() {
            frames.push(path);
        }
    }
    if frames.is_empty() {
        return Err(IoError::NoFrames {
            path: dir.to_path_buf(),
        });
    }
    frames.sort_by(|a, b| natural_cmp(&file_name(a), &file_name(b)));
    Ok(frames)
}

/// Reads one frame, by extension: `.pcd` as PCD, `.bin` as KITTI (layout detected).
pub fn read_frame(path: &Path) -> Result<PointCloud, IoError> {
    match frame_kind(path) {
        Some(FrameKind::Pcd) => pcd::read_pcd(path),
        Some(FrameKind::Bin) => kitti::read_bin(path),
        None => Err(
            super::FormatError::Unsupported("a frame must be a .pcd or .bin file".into()).at(path),
        ),
    }
}

/// The last number in a frame's file name (`full24.pcd` → 24, `000123.bin` → 123): BALM and
/// KITTI index their poses by it.
pub fn frame_index(path: &Path) -> Option<u64> {
    let stem = path.file_stem()?.to_str()?;
    let digits: String = stem
        .chars()
        .rev()
        .skip_while(|c| !c.is_ascii_digit())
        .take_while(char::is_ascii_digit)
        .collect();
    digits.chars().rev().collect::<String>().parse().ok()
}

enum FrameKind {
    Pcd,
    Bin,
}

fn frame_kind(path: &Path) -> Option<FrameKind> {
    let ext = path.extension()?.to_str()?.to_ascii_lowercase();
    match ext.as_str() {
        "pcd" => Some(FrameKind::Pcd),
        "bin" => Some(FrameKind::Bin),
        _ => None,
    }
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Compares names chunk by chunk, digit runs by their numeric value (then by length, so
/// `07` and `7` still order deterministically).
pub fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (ca, cb) = (chunks(a), chunks(b));
    for (x, y) in ca.iter().zip(&cb) {
        let order = match (
            x.as_bytes()[0].is_ascii_digit(),
            y.as_bytes()[0].is_ascii_digit(),
        ) {
            (true, true) => numeric_cmp(x, y),
            _ => x.cmp(y),
        };
        if order != Ordering::Equal {
            return order;
        }
    }
    ca.len().cmp(&cb.len())
}

fn numeric_cmp(x: &str, y: &str) -> Ordering {
    let (tx, ty) = (x.trim_start_matches('0'), y.trim_start_matches('0'));
    tx.len()
        .cmp(&ty.len())
        .then_with(|| tx.cmp(ty))
        .then_with(|| x.len().cmp(&y.len()))
}

fn chunks(s: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut start = 0;
    let bytes = s.as_bytes();
    for i in 1..=bytes.len() {
        if i == bytes.len() || bytes[i].is_ascii_digit() != bytes[i - 1].is_ascii_digit() {
            out.push(&s[start..i]);
            start = i;
        }
    }
    out
}
