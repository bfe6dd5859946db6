//! PCD edge cases built by hand: field types and counts, time units, hand-made compressed
//! data, and malformed files (clear errors, never a panic).

use egomap::io::pcd::{Encoding, parse_pcd, to_pcd_bytes};
use egomap::io::{FormatError, PointCloud};
use nalgebra::Vector3;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};

fn header(fields: &str, size: &str, kind: &str, count: &str, n: usize, data: &str) -> String {
    format!(
        "# .PCD v0.7\nVERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {kind}\nCOUNT {count}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n"
    )
}

fn reason(bytes: &[u8]) -> FormatError {
    parse_pcd(bytes)
        .unwrap_err()
        .format_reason()
        .unwrap()
        .clone()
}

fn sample_cloud(n: usize) -> PointCloud {
    let f = |i: usize, k: f32| ((i as f32) * 0.37 + k).sin() * 10.0;
    PointCloud {
        positions: (0..n)
            .map(|i| Vector3::new(f(i, 0.0), f(i, 1.0), f(i, 2.0)))
            .collect(),
        intensity: Some((0..n).map(|i| (i % 256) as f32).collect()),
        time: Some((0..n).map(|i| i as f32 * 1e-4).collect()),
        ring: Some((0..n).map(|i| (i % 16) as u16).collect()),
    }
}

#[test]
fn every_encoding_round_trips() {
    let cloud = sample_cloud(500);
    for encoding in [
        Encoding::Ascii,
        Encoding::Binary,
        Encoding::BinaryCompressed,
    ] {
        let back = parse_pcd(&to_pcd_bytes(&cloud, encoding)).unwrap();
        assert_eq!(back, cloud, "{encoding:?}");
    }
}

#[test]
fn integer_times_are_nanoseconds_and_start_at_zero() {
    let text = header(
        "x y z t ring",
        "4 4 4 4 2",
        "F F F U U",
        "1 1 1 1 1",
        3,
        "ascii",
    ) + "1 2 3 5000000 7\n4 5 6 1000000 8\n\n7 8 9 3000000 9\n";
    let cloud = parse_pcd(text.as_bytes()).unwrap();
    assert_eq!(cloud.time, Some(vec![0.004, 0.0, 0.002]));
    assert_eq!(cloud.ring, Some(vec![7, 8, 9]));
    assert_eq!(cloud.positions[2], Vector3::new(7.0, 8.0, 9.0));
}

#[test]
fn binary_fields_of_every_type_and_count_are_found() {
    // x as f64, a 3-element u8 pad, y as i16, z as f32, timestamp as absolute f64 seconds.
    let mut bytes = header(
        "x _ y z timestamp",
        "8 1 2 4 8",
        "F U I F F",
        "1 3 1 1 1",
        2,
        "binary",
    )
    .into_bytes();
    for (x, y, z, t) in [
        (1.5f64, -3i16, 2.5f32, 1.7e9f64),
        (-2.0, 300, -1.0, 1.7e9 + 0.05),
    ] {
        bytes.extend(x.to_le_bytes());
        bytes.extend([9u8, 9, 9]);
        bytes.extend(y.to_le_bytes());
        bytes.extend(z.to_le_bytes());
        bytes.extend(t.to_le_bytes());
    }
    let cloud = parse_pcd(&bytes).unwrap();
    assert_eq!(
        cloud.positions,
        vec![
            Vector3::new(1.5, -3.0, 2.5),
            Vector3::new(-2.0, 300.0, -1.0)
        ]
    );
    let time = cloud.time.unwrap();
    assert!(time[0] == 0.0 && (time[1] - 0.05).abs() < 1e-6, "{time:?}");
}

#[test]
fn compressed_data_is_field_major() {
    // An LZF stream of literals only is valid LZF, independent of our compressor.
    let values: [f32; 6] = [1.0, 2.0, 10.0, 20.0, 100.0, 200.0]; // x x y y z z
    let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    let mut bytes = header("x y z", "4 4 4", "F F F", "1 1 1", 2, "binary_compressed").into_bytes();
    bytes.extend(((raw.len() + 1) as u32).to_le_bytes());
    bytes.extend((raw.len() as u32).to_le_bytes());
    bytes.push(raw.len() as u8 - 1);
    bytes.extend(&raw);
    let cloud = parse_pcd(&bytes).unwrap();
    assert_eq!(
        cloud.positions,
        vec![
            Vector3::new(1.0, 10.0, 100.0),
            Vector3::new(2.0, 20.0, 200.0)
        ]
    );
}

#[test]
fn malformed_files_get_clear_errors() {
    let good = to_pcd_bytes(&sample_cloud(20), Encoding::Binary);
    let text = String::from_utf8_lossy(&good).into_owned();
    let binary_start = text.find("DATA binary\n").unwrap() + 12;
    let lie = |from: &str, to: &str| {
        let mut b = good.clone();
        let at = text.find(from).unwrap();
        b.splice(at..at + from.len(), to.bytes());
        b
    };
    let truncated = reason(&good[..good.len() - 5]);
    assert!(
        matches!(truncated, FormatError::Truncated { .. }),
        "{truncated}"
    );
    assert!(matches!(
        reason(&lie("POINTS 20", "POINTS 21")),
        FormatError::Inconsistent(_)
    ));
    assert!(matches!(
        reason(&lie("WIDTH 20", "WIDTH 19")),
        FormatError::Inconsistent(_)
    ));
    assert!(matches!(
        reason(&lie("WIDTH 20\nHEIGHT 1\n", "WIDTH 10\nHEIGHT 3\n")),
        FormatError::Inconsistent(_)
    ));
    assert!(matches!(
        reason(&lie("SIZE 4 4", "SIZE 3 4")),
        FormatError::BadField { .. }
    ));
    assert!(matches!(
        reason(&lie("SIZE 4 4", "SIZE 4")),
        FormatError::Inconsistent(_)
    ));
    assert!(matches!(
        reason(&lie("TYPE F", "TYPE Q")),
        FormatError::BadLine { line: 5, .. }
    ));
    assert!(matches!(
        reason(&lie("VIEWPOINT 0", "VIEWPOINT nan")),
        FormatError::BadLine { .. }
    ));
    assert!(matches!(
        reason(&lie("FIELDS x", "FIELDS q")),
        FormatError::BadField { .. }
    ));
    assert!(matches!(
        reason(&lie("WIDTH 20", "WIDTH nan")),
        FormatError::BadLine { .. }
    ));
    assert!(matches!(
        reason(&lie("DATA binary", "DATA zip")),
        FormatError::BadLine { .. }
    ));
    let mut longer = good.clone();
    longer.extend([1, 2, 3, 4]);
    assert!(matches!(reason(&longer), FormatError::Inconsistent(_)));
    assert!(matches!(
        reason(b"\x89PNG\r\n\x1a\n garbage \xff\xfe"),
        FormatError::BadLine { line: 1, .. }
    ));
    assert!(matches!(reason(b""), FormatError::Inconsistent(_)));
    let err = parse_pcd(&good[..binary_start + 7])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("<memory>") && err.contains("truncated"),
        "{err}"
    );
}

#[test]
fn malformed_ascii_and_compressed_data_are_errors() {
    let ascii = header("x y z", "4 4 4", "F F F", "1 1 1", 2, "ascii");
    let short_line = reason((ascii.clone() + "1 2 3\n4 5\n").as_bytes());
    assert!(
        matches!(short_line, FormatError::BadLine { line: 13, .. }),
        "{short_line}"
    );
    let word = reason((ascii.clone() + "1 2 3\n4 5 z\n").as_bytes());
    assert!(
        matches!(word, FormatError::BadLine { line: 13, .. }),
        "{word}"
    );
    assert!(matches!(
        reason((ascii.clone() + "1 2 3\n").as_bytes()),
        FormatError::Truncated { .. }
    ));
    assert!(matches!(
        reason((ascii + "1 2 3\n1 2 3\n1 2 3\n").as_bytes()),
        FormatError::Inconsistent(_)
    ));
    let packed = to_pcd_bytes(&sample_cloud(50), Encoding::BinaryCompressed);
    let start = packed
        .windows(23)
        .position(|w| w == b"DATA binary_compressed\n")
        .unwrap()
        + 23;
    let mut lying_size = packed.clone();
    lying_size[start + 4] ^= 0x10;
    assert!(matches!(reason(&lying_size), FormatError::Inconsistent(_)));
    let mut huge = packed.clone();
    huge[start + 4..start + 8].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(reason(&huge), FormatError::Inconsistent(_)));
    assert!(matches!(
        reason(&packed[..packed.len() - 3]),
        FormatError::Truncated { .. }
    ));
}

#[test]
fn nan_points_are_kept_then_dropped_and_counted() {
    let mut cloud = sample_cloud(10);
    cloud.positions[3].x = f32::NAN;
    cloud.positions[7].z = f32::INFINITY;
    for encoding in [
        Encoding::Ascii,
        Encoding::Binary,
        Encoding::BinaryCompressed,
    ] {
        let back = parse_pcd(&to_pcd_bytes(&cloud, encoding)).unwrap();
        assert_eq!(back.non_finite_count(), 2);
        let (scan, dropped) = back.into_scan_counted(0, 0.0);
        assert_eq!((scan.points.len(), dropped), (8, 2));
        assert!(scan.points.iter().all(|p| p.is_finite()));
    }
}

/// A mutation of a valid file: overwrite, insert, delete or truncate at a position.
#[derive(Clone, Debug)]
enum Mutation {
    Set(usize, u8),
    Insert(usize, u8),
    Remove(usize),
    Truncate(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Set(i, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Insert(i, b)),
        any::<usize>().prop_map(Mutation::Remove),
        any::<usize>().prop_map(Mutation::Truncate),
    ]
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    let n = bytes.len().max(1);
    match *m {
        Mutation::Set(i, b) if !bytes.is_empty() => bytes[i % n] = b,
        Mutation::Insert(i, b) => bytes.insert(i % (bytes.len() + 1), b),
        Mutation::Remove(i) if !bytes.is_empty() => drop(bytes.remove(i % n)),
        Mutation::Truncate(i) => bytes.truncate(i % n),
        _ => {}
    }
}

proptest! {
    #![proptest_config(Config { cases: 600, rng_seed: RngSeed::Fixed(20261214), failure_persistence: None, ..Config::default() })]
    #[test]
    fn mutated_files_never_panic(encoding in 0..3usize, mutations in prop::collection::vec(mutation(), 1..6)) {
        let encoding = [Encoding::Ascii, Encoding::Binary, Encoding::BinaryCompressed][encoding];
        let mut bytes = to_pcd_bytes(&sample_cloud(40), encoding);
        for m in &mutations {
            apply(&mut bytes, m);
        }
        if let Ok(cloud) = parse_pcd(&bytes) {
            cloud.assert_well_formed();
            let _ = cloud.into_scan(0, 0.0);
        }
    }
}

#[test]
fn float_times_are_seconds_even_when_negative() {
    // Velodyne drivers write `time` relative to the scan end: negative seconds.
    let text = header("x y z time", "4 4 4 4", "F F F F", "1 1 1 1", 3, "ascii")
        + "1 0 0 -0.1\n2 0 0 -0.05\n3 0 0 nan\n";
    let cloud = parse_pcd(text.as_bytes()).unwrap();
    let t = cloud.time.clone().unwrap();
    assert!(
        t[0] == 0.0 && (t[1] - 0.05).abs() < 1e-7 && t[2].is_nan(),
        "{t:?}"
    );
    let (scan, dropped) = cloud.into_scan_counted(0, 0.0);
    assert_eq!(
        (scan.points.len(), dropped),
        (2, 1),
        "a NaN time drops the point"
    );
}

fn bin(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

#[test]
fn kitti_bin_layouts_and_their_ambiguity() {
    use egomap::io::kitti::{BinLayout, detect_layout, parse_bin};
    // 64 bytes: only 16-byte records fit.
    let xyzi = bin(&[
        1.0, 2.0, 3.0, 0.5, -1.0, -2.0, -3.0, 0.25, 4.0, 5.0, 6.0, 0.0, 7.0, 8.0, 9.0, 1.0,
    ]);
    let cloud = parse_bin(&xyzi, BinLayout::Auto).unwrap();
    assert_eq!(cloud.len(), 4);
    assert_eq!(cloud.intensity.as_deref(), Some(&[0.5, 0.25, 0.0, 1.0][..]));
    // 48 bytes: 3 × 16 or 4 × 12. Intensities in [0, 65535] decide for x y z i ...
    assert_eq!(detect_layout(&xyzi[..48]), Ok(BinLayout::Xyzi));
    // ... and a negative value where an intensity would be decides for x y z.
    let xyz = bin(&[
        1.0, 2.0, -1.7, 3.0, -4.0, -1.7, 5.0, 6.0, -1.7, 7.0, 8.0, -1.7,
    ]);
    assert_eq!(detect_layout(&xyz), Ok(BinLayout::Xyz));
    assert_eq!(
        parse_bin(&xyz, BinLayout::Auto).unwrap().positions[1],
        Vector3::new(3.0, -4.0, -1.7)
    );
    // An explicit layout is obeyed, and a size that fits neither is an error.
    assert_eq!(parse_bin(&xyz, BinLayout::Xyzi).unwrap().len(), 3);
    assert!(parse_bin(&xyz[..40], BinLayout::Xyzi).is_err());
    let err = parse_bin(&xyz[..13], BinLayout::Auto).unwrap_err();
    assert!(err.to_string().contains("neither"), "{err}");
    let mut nan = xyz.clone();
    nan[..4].copy_from_slice(&f32::NAN.to_le_bytes());
    let (scan, dropped) = parse_bin(&nan, BinLayout::Xyz)
        .unwrap()
        .into_scan_counted(1, 0.0);
    assert_eq!((scan.points.len(), dropped), (3, 1));
}
