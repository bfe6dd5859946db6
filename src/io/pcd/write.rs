//! Writing PCD files: the fields of a [`PointCloud`] (`x y z`, then `intensity`, `t` in
//! seconds and `ring` when present), in any of the three encodings.

use super::header::Encoding;
use super::lzf;
use crate::io::PointCloud;
use std::path::Path;

/// Appends the little-endian bytes of point `i`'s value.
type AppendBytes<'a> = Box<dyn Fn(usize, &mut Vec<u8>) + 'a>;

/// One output column: name, `SIZE`, `TYPE`, and the value of point `i` appended as
/// little-endian bytes (binary) or as text (ascii).
struct Column<'a> {
    name: &'static str,
    size: usize,
    kind: char,
    bytes: AppendBytes<'a>,
    text: Box<dyn Fn(usize) -> String + 'a>,
}

fn f32_column<'a>(name: &'static str, get: impl Fn(usize) -> f32 + Copy + 'a) -> Column<'a> {
    Column {
        name,
        size: 4,
        kind: 'F',
        bytes: Box::new(move |i, out| out.extend_from_slice(&get(i).to_le_bytes())),
        text: Box::new(move |i| format!("{}", get(i))),
    }
}

fn columns(cloud: &PointCloud) -> Vec<Column<'_>> {
    let p = &cloud.positions;
    let mut cols = vec![
        f32_column("x", move |i| p[i].x),
        f32_column("y", move |i| p[i].y),
        f32_column("z", move |i| p[i].z),
    ];
    if let Some(v) = &cloud.intensity {
        cols.push(f32_column("intensity", move |i| v[i]));
    }
    if let Some(v) = &cloud.time {
        cols.push(f32_column("t", move |i| v[i]));
    }
    if let Some(v) = &cloud.ring {
        cols.push(Column {
            name: "ring",
            size: 2,
            kind: 'U',
            bytes: Box::new(move |i, out| out.extend_from_slice(&v[i].to_le_bytes())),
            text: Box::new(move |i| v[i].to_string()),
        });
    }
    cols
}

/// The bytes of a PCD v0.7 file holding `cloud` (`HEIGHT 1`).
pub fn to_pcd_bytes(cloud: &PointCloud, encoding: Encoding) -> Vec<u8> {
    cloud.assert_well_formed();
    let cols = columns(cloud);
    let n = cloud.len();
    let join = |f: &dyn Fn(&Column) -> String| cols.iter().map(f).collect::<Vec<_>>().join(" ");
    let data = match encoding {
        Encoding::Ascii => "ascii",
        Encoding::Binary => "binary",
        Encoding::BinaryCompressed => "binary_compressed",
    };
    let mut out = format!(
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n",
        join(&|c| c.name.to_string()),
        join(&|c| c.size.to_string()),
        join(&|c| c.kind.to_string()),
        join(&|_| "1".to_string()),
    )
    .into_bytes();
    match encoding {
        Encoding::Ascii => {
            for i in 0..n {
                let line: Vec<String> = cols.iter().map(|c| (c.text)(i)).collect();
                out.extend_from_slice(line.join(" ").as_bytes());
                out.push(b'\n');
            }
        }
        Encoding::Binary => {
            out.reserve(n * cols.iter().map(|c| c.size).sum::<usize>());
            for i in 0..n {
                cols.iter().for_each(|c| (c.bytes)(i, &mut out));
            }
        }
        Encoding::BinaryCompressed => {
            let mut by_field = Vec::with_capacity(n * cols.iter().map(|c| c.size).sum::<usize>());
            for c in &cols {
                (0..n).for_each(|i| (c.bytes)(i, &mut by_field));
            }
            let packed = lzf::compress(&by_field);
            out.extend((packed.len() as u32).to_le_bytes());
            out.extend((by_field.len() as u32).to_le_bytes());
            out.extend(packed);
        }
    }
    out
}

/// Writes `cloud` as a PCD file.
pub fn write_pcd(path: &Path, cloud: &PointCloud, encoding: Encoding) -> std::io::Result<()> {
    std::fs::write(path, to_pcd_bytes(cloud, encoding))
}
