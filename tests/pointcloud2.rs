//! `sensor_msgs/msg/PointCloud2` CDR decoding against an encoder written here, independently,
//! from the ROS 2 message definition; layout checks; time units; garbage never panics.

use egomap::io::pointcloud2::{
    PointCloud2, PointCloud2Error, PointField, ScanConversion, TimeEncoding, scan_from_cdr, to_scan,
};
use proptest::prelude::*;

/// A CDR (XCDR1) writer: primitives aligned to their size from the end of the 4-byte header.
struct Cdr {
    bytes: Vec<u8>,
    little: bool,
}

impl Cdr {
    fn new(little: bool) -> Self {
        let bytes = if little {
            vec![0, 1, 0, 0]
        } else {
            vec![0, 0, 0, 0]
        };
        Self { bytes, little }
    }
    fn pad_to(&mut self, n: usize) {
        while !(self.bytes.len() - 4).is_multiple_of(n) {
            self.bytes.push(0);
        }
    }
    fn u8(&mut self, v: u8) {
        self.bytes.push(v);
    }
    fn u32(&mut self, v: u32) {
        self.pad_to(4);
        let b = if self.little {
            v.to_le_bytes()
        } else {
            v.to_be_bytes()
        };
        self.bytes.extend_from_slice(&b);
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.bytes.extend_from_slice(s.as_bytes());
        self.bytes.push(0);
    }
}

/// Encodes the message field by field, in the order of `sensor_msgs/msg/PointCloud2`.
pub fn encode(m: &PointCloud2, little: bool, sec: i32, nanosec: u32) -> Vec<u8> {
    let mut w = Cdr::new(little);
    w.u32(sec as u32); // std_msgs/Header.stamp.sec (int32)
    w.u32(nanosec);
    w.string(&m.frame_id);
    w.u32(m.height);
    w.u32(m.width);
    w.u32(m.fields.len() as u32);
    for f in &m.fields {
        w.string(&f.name);
        w.u32(f.offset);
        w.u8(f.datatype);
        w.u32(f.count);
    }
    w.u8(m.is_bigendian as u8);
    w.u32(m.point_step);
    w.u32(m.row_step);
    w.u32(m.data.len() as u32);
    w.bytes.extend_from_slice(&m.data);
    w.u8(m.is_dense as u8);
    w.bytes
}

fn field(name: &str, offset: u32, datatype: u8) -> PointField {
    PointField {
        name: name.into(),
        offset,
        datatype,
        count: 1,
    }
}

/// An Ouster-style cloud: x y z f32, intensity f32 at 16, t u32 ns at 20, ring u16 at 24.
pub fn ouster(points: &[[f32; 3]], t_ns: &[u32], big: bool) -> PointCloud2 {
    let step = 32;
    let mut data = vec![0u8; step * points.len()];
    for (i, (p, t)) in points.iter().zip(t_ns).enumerate() {
        let d = &mut data[i * step..(i + 1) * step];
        let put = |d: &mut [u8], at: usize, b: [u8; 4]| d[at..at + 4].copy_from_slice(&b);
        for (k, c) in p.iter().enumerate() {
            put(
                d,
                4 * k,
                if big {
                    c.to_be_bytes()
                } else {
                    c.to_le_bytes()
                },
            );
        }
        let intensity = i as f32;
        put(
            d,
            16,
            if big {
                intensity.to_be_bytes()
            } else {
                intensity.to_le_bytes()
            },
        );
        put(
            d,
            20,
            if big {
                t.to_be_bytes()
            } else {
                t.to_le_bytes()
            },
        );
        let ring = (i % 128) as u16;
        d[24..26].copy_from_slice(&if big {
            ring.to_be_bytes()
        } else {
            ring.to_le_bytes()
        });
    }
    PointCloud2 {
        stamp_secs: 0.0,
        frame_id: "os_lidar".into(),
        height: 1,
        width: points.len() as u32,
        fields: vec![
            field("x", 0, 7),
            field("y", 4, 7),
            field("z", 8, 7),
            field("intensity", 16, 7),
            field("t", 20, 6),
            field("ring", 24, 4),
        ],
        is_bigendian: big,
        point_step: step as u32,
        row_step: (step * points.len()) as u32,
        data,
        is_dense: true,
    }
}

const SEC: i32 = 1_700_000_000;
const NANOSEC: u32 = 250_000_000;

#[test]
fn decodes_what_the_independent_encoder_wrote_in_both_byte_orders() {
    let points = [[1.0, 2.0, 3.0], [-4.5, 0.25, 8.0], [0.0, 0.0, 1.0]];
    let t_ns = [3_000, 1_000, 2_000_000];
    for (little_cdr, big_data) in [(true, false), (false, true), (true, true)] {
        let cloud = ouster(&points, &t_ns, big_data);
        let bytes = encode(&cloud, little_cdr, SEC, NANOSEC);
        let decoded = PointCloud2::from_cdr(&bytes).unwrap();
        let expected = PointCloud2 {
            stamp_secs: f64::from(SEC) + 0.25,
            ..cloud
        };
        assert_eq!(decoded, expected);
        let scan = to_scan(&decoded, 9, &ScanConversion::default()).unwrap();
        assert_eq!(scan.seq, 9);
        assert_eq!(scan.points.len(), 3);
        // The earliest point (1 µs) is the scan stamp; offsets are from it.
        assert!((scan.stamp_secs - (f64::from(SEC) + 0.25 + 1e-6)).abs() < 1e-7);
        assert!((scan.points[0].time_offset_secs - 2e-6).abs() < 1e-9);
        assert_eq!(scan.points[1].time_offset_secs, 0.0);
        assert_eq!(scan.points[1].position.x, -4.5);
        assert_eq!(scan.points[2].intensity, 2.0);
        assert_eq!(scan.points[2].ring, 2);
    }
}

fn decode_err(cloud: &PointCloud2) -> PointCloud2Error {
    PointCloud2::from_cdr(&encode(cloud, true, SEC, NANOSEC)).expect_err("must be rejected")
}

#[test]
fn a_lying_field_offset_is_rejected() {
    let mut cloud = ouster(&[[1.0, 2.0, 3.0]], &[0], false);
    cloud.fields[5].offset = 31; // ring u16 at 31 ends at 33 > point_step 32
    assert!(matches!(
        decode_err(&cloud),
        PointCloud2Error::FieldOutOfBounds { ref name, offset: 31, .. } if name == "ring"
    ));
    cloud.fields[5].offset = u32::MAX;
    assert!(matches!(
        decode_err(&cloud),
        PointCloud2Error::FieldOutOfBounds { .. }
    ));
}

#[test]
fn a_data_length_that_does_not_match_is_rejected() {
    let mut cloud = ouster(&[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], &[0, 0], false);
    cloud.data.pop();
    assert!(matches!(decode_err(&cloud), PointCloud2Error::Layout(_)));
    let mut cloud = ouster(&[[1.0, 2.0, 3.0]], &[0], false);
    cloud.width = 3;
    cloud.row_step = 96;
    assert!(matches!(decode_err(&cloud), PointCloud2Error::Layout(_)));
    let mut cloud = ouster(&[[1.0, 2.0, 3.0]], &[0], false);
    cloud.row_step = 16; // shorter than one point
    assert!(matches!(decode_err(&cloud), PointCloud2Error::Layout(_)));
}

#[test]
fn unknown_datatypes_and_missing_or_mistyped_xyz_are_rejected() {
    let mut cloud = ouster(&[[1.0, 2.0, 3.0]], &[0], false);
    cloud.fields[3].datatype = 9;
    assert!(matches!(
        decode_err(&cloud),
        PointCloud2Error::UnknownDatatype { datatype: 9, .. }
    ));
    let mut cloud = ouster(&[[1.0, 2.0, 3.0]], &[0], false);
    cloud.fields.remove(2);
    let err = scan_from_cdr(&encode(&cloud, true, SEC, 0), 0, &ScanConversion::default());
    assert_eq!(err.unwrap_err(), PointCloud2Error::MissingField("z"));
    let mut cloud = ouster(&[[1.0, 2.0, 3.0]], &[0], false);
    cloud.fields[0].datatype = 4;
    let err = scan_from_cdr(&encode(&cloud, true, SEC, 0), 0, &ScanConversion::default());
    assert!(matches!(
        err.unwrap_err(),
        PointCloud2Error::FieldType { .. }
    ));
}

#[test]
fn a_bad_encapsulation_or_cut_message_is_an_error() {
    let cloud = ouster(&[[1.0, 2.0, 3.0]], &[0], false);
    let mut bytes = encode(&cloud, true, SEC, 0);
    bytes[1] = 7;
    assert!(matches!(
        PointCloud2::from_cdr(&bytes),
        Err(PointCloud2Error::Cdr(
            egomap::io::cdr::CdrError::Encapsulation(7)
        ))
    ));
    let bytes = encode(&cloud, true, SEC, 0);
    for cut in 0..bytes.len() {
        assert!(
            PointCloud2::from_cdr(&bytes[..cut]).is_err(),
            "cut at {cut}"
        );
    }
}

/// A cloud of two points with one time field of the given datatype and raw values.
fn timed(name: &str, datatype: u8, values: [f64; 2]) -> PointCloud2 {
    let mut cloud = ouster(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], &[0, 0], false);
    cloud.fields.retain(|f| f.name != "t");
    let step = 40;
    let mut data = vec![0u8; 2 * step];
    for i in 0..2 {
        data[i * step..i * step + 32].copy_from_slice(&cloud.data[i * 32..(i + 1) * 32]);
        let d = &mut data[i * step + 32..];
        match datatype {
            7 => d[..4].copy_from_slice(&(values[i] as f32).to_le_bytes()),
            8 => d[..8].copy_from_slice(&values[i].to_le_bytes()),
            _ => d[..4].copy_from_slice(&(values[i] as u32).to_le_bytes()),
        }
    }
    cloud.fields.push(field(name, 32, datatype));
    cloud.point_step = step as u32;
    cloud.row_step = 2 * step as u32;
    cloud.data = data;
    cloud
}

/// Stamp and the two offsets of a timed cloud decoded with `encoding`.
fn times(cloud: PointCloud2, encoding: TimeEncoding) -> Result<(f64, [f32; 2]), PointCloud2Error> {
    let bytes = encode(&cloud, true, SEC, NANOSEC);
    let conversion = ScanConversion {
        time: encoding,
        ..Default::default()
    };
    let scan = scan_from_cdr(&bytes, 0, &conversion)?;
    let stamp = f64::from(SEC) + 0.25;
    Ok((
        scan.stamp_secs - stamp,
        [
            scan.points[0].time_offset_secs,
            scan.points[1].time_offset_secs,
        ],
    ))
}

#[test]
fn time_fields_in_their_common_types_and_units() {
    let auto = TimeEncoding::Auto;
    let close = |a: f64, b: f64| (a - b).abs() < 1e-6;
    // Velodyne: float32 s relative to the header, negative allowed.
    let (start, off) = times(timed("time", 7, [0.01, -0.04]), auto).unwrap();
    assert!(close(start, -0.04) && close(off[0].into(), 0.05) && off[1] == 0.0);
    // Ouster: uint32 ns relative.
    let (start, off) = times(timed("t", 6, [50_000_000.0, 0.0]), auto).unwrap();
    assert!(close(start, 0.0) && close(off[0].into(), 0.05));
    // Hesai: float64 s absolute.
    let abs = f64::from(SEC) + 0.3;
    let (start, off) = times(timed("timestamp", 8, [abs, abs + 0.02]), auto).unwrap();
    assert!(
        close(start, 0.05) && close(off[1].into(), 0.02),
        "{start} {off:?}"
    );
    // Livox: float64 ns absolute.
    let ns = abs * 1e9;
    let (start, off) = times(timed("timestamp", 8, [ns + 2e7, ns]), auto).unwrap();
    assert!(
        close(start, 0.05) && close(off[0].into(), 0.02),
        "{start} {off:?}"
    );
    // float64 s relative.
    let (start, _) = times(timed("time", 8, [0.5, 0.6]), auto).unwrap();
    assert!(close(start, 0.5));
    // Explicit encodings override the guess.
    let (start, off) = times(timed("t", 6, [3.0, 0.0]), TimeEncoding::RelativeSecs).unwrap();
    assert!(close(start, 0.0) && off[0] == 3.0);
    // A misread unit shows as an absurd span: an error, not a smeared scan.
    let err = times(timed("t", 6, [5e8, 0.0]), TimeEncoding::RelativeSecs).unwrap_err();
    assert!(matches!(err, PointCloud2Error::BadTime { .. }), "{err}");
}

#[test]
fn nan_and_zero_points_are_skipped() {
    let cloud = ouster(
        &[
            [f32::NAN, 1.0, 1.0],
            [0.0, 0.0, 0.0],
            [1.0, f32::INFINITY, 0.0],
            [1.0, 2.0, 3.0],
        ],
        &[0, 0, 0, 0],
        false,
    );
    let scan = scan_from_cdr(&encode(&cloud, true, SEC, 0), 0, &ScanConversion::default()).unwrap();
    assert_eq!(scan.points.len(), 1);
    assert_eq!(scan.points[0].position.z, 3.0);
}

#[test]
fn too_many_points_is_rejected() {
    let cloud = ouster(&[[1.0, 2.0, 3.0]; 11], &[0; 11], false);
    let conversion = ScanConversion {
        max_points: 10,
        ..Default::default()
    };
    let err = scan_from_cdr(&encode(&cloud, true, SEC, 0), 0, &conversion).unwrap_err();
    assert_eq!(err, PointCloud2Error::TooManyPoints { count: 11, max: 10 });
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, rng_seed: proptest::test_runner::RngSeed::Fixed(6), ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        if let Ok(cloud) = PointCloud2::from_cdr(&bytes) {
            let _ = to_scan(&cloud, 0, &ScanConversion::default());
        }
    }

    #[test]
    fn mutated_messages_never_panic(
        n in 1usize..20,
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..6),
        little in any::<bool>(),
    ) {
        let points: Vec<[f32; 3]> = (0..n).map(|i| [i as f32 + 1.0, 2.0, 3.0]).collect();
        let t: Vec<u32> = (0..n as u32).map(|i| i * 1000).collect();
        let mut bytes = encode(&ouster(&points, &t, !little), little, SEC, NANOSEC);
        for (at, value) in flips {
            let i = at % bytes.len();
            bytes[i] = value;
        }
        if let Ok(cloud) = PointCloud2::from_cdr(&bytes) {
            let _ = to_scan(&cloud, 0, &ScanConversion::default());
        }
    }

    #[test]
    fn any_valid_layout_decodes_to_its_points(
        pad in proptest::collection::vec(0u32..9, 4),
        xs in proptest::collection::vec(-100.0f32..100.0, 1..30),
        big in any::<bool>(),
        little_cdr in any::<bool>(),
    ) {
        // Fields z, y, x, intensity in that order with random padding in between.
        let mut offset = 0;
        let mut fields = Vec::new();
        for (name, p) in ["z", "y", "x", "intensity"].iter().zip(&pad) {
            offset += p;
            fields.push(field(name, offset, 7));
            offset += 4;
        }
        let step = offset + pad[0];
        let mut data = Vec::new();
        for (i, x) in xs.iter().enumerate() {
            let mut point = vec![0u8; step as usize];
            let values = [1.5f32, -2.0, *x, i as f32];
            for (f, v) in fields.iter().zip(values) {
                let b = if big { v.to_be_bytes() } else { v.to_le_bytes() };
                point[f.offset as usize..f.offset as usize + 4].copy_from_slice(&b);
            }
            data.extend(point);
        }
        let cloud = PointCloud2 {
            stamp_secs: 0.0,
            frame_id: String::new(),
            height: 1,
            width: xs.len() as u32,
            fields,
            is_bigendian: big,
            point_step: step,
            row_step: step * xs.len() as u32,
            data,
            is_dense: true,
        };
        let scan = scan_from_cdr(&encode(&cloud, little_cdr, SEC, 0), 0, &ScanConversion::default()).unwrap();
        prop_assert_eq!(scan.points.len(), xs.len());
        for (i, (p, x)) in scan.points.iter().zip(&xs).enumerate() {
            prop_assert_eq!(p.position.x, *x);
            prop_assert_eq!(p.position.y, -2.0);
            prop_assert_eq!(p.position.z, 1.5);
            prop_assert_eq!(p.intensity, i as f32);
        }
    }
}
