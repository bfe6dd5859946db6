//! A minimal binary PCD (v0.7) writer for simulated scans: fields `x y z intensity t ring`,
//! `t` in seconds from the scan start, little-endian, one row per point in acquisition order.

use std::io::{self, Write};

use crate::scan::Scan;

/// Bytes of one point record (five f32 and one u16).
pub const PCD_POINT_BYTES: usize = 5 * 4 + 2;

/// The PCD header for `points` points with the fields above.
pub fn pcd_header(points: usize) -> String {
    format!(
        "# .PCD v0.7 - Point Cloud Data file format\n\
         VERSION 0.7\n\
         FIELDS x y z intensity t ring\n\
         SIZE 4 4 4 4 4 2\n\
         TYPE F F F F F U\n\
         COUNT 1 1 1 1 1 1\n\
         WIDTH {points}\n\
         HEIGHT 1\n\
         VIEWPOINT 0 0 0 1 0 0 0\n\
         POINTS {points}\n\
         DATA binary\n"
    )
}

/// Writes the scan's returns as a binary PCD (no-returns are not part of PCD).
pub fn write_pcd(out: &mut impl Write, scan: &Scan) -> io::Result<()> {
    let mut bytes = Vec::with_capacity(scan.points.len() * PCD_POINT_BYTES + 256);
    bytes.extend_from_slice(pcd_header(scan.points.len()).as_bytes());
    for p in &scan.points {
        for value in [
            p.position.x,
            p.position.y,
            p.position.z,
            p.intensity,
            p.time_offset_secs,
        ] {
            bytes.extend_from_slice(&value.to_le_bytes());
        }
        bytes.extend_from_slice(&p.ring.to_le_bytes());
    }
    out.write_all(&bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scan::ScanPoint;

    #[test]
    fn records_follow_the_header_byte_for_byte() {
        let mut scan = Scan::default();
        scan.points.push(ScanPoint {
            time_offset_secs: 0.25,
            intensity: 7.0,
            ring: 513,
            ..ScanPoint::at(1.0, -2.0, 3.5)
        });
        let mut bytes = Vec::new();
        write_pcd(&mut bytes, &scan).unwrap();
        let header = pcd_header(1);
        assert!(bytes.starts_with(header.as_bytes()));
        let body = &bytes[header.len()..];
        assert_eq!(body.len(), PCD_POINT_BYTES);
        let f = |i: usize| f32::from_le_bytes(body[4 * i..4 * i + 4].try_into().unwrap());
        assert_eq!([f(0), f(1), f(2), f(3), f(4)], [1.0, -2.0, 3.5, 7.0, 0.25]);
        assert_eq!(u16::from_le_bytes([body[20], body[21]]), 513);
    }
}
