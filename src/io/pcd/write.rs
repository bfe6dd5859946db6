//! Writing PCD files: the fields of a [`PointCloud`] (`x y z`, then `intensity`, `t` in
//! seconds and `ring` when present), in any of the three encodings.

use super::header::Encoding;
use super::lzf;
use crate::io::PointCloud;
use std::path::Path;

/// One output column: name, `SIZE`, `TYPE`, and the value of point `i` as little-endian bytes
/// (binary) or text (ascii).
struct Column<'a> {
    name: &'static str,
    size: usize,
    kind: char,
    value: Box<dyn Fn(usize) -> (Vec<u8>, String) + 'a>,
}

fn f32_column<'a>(name: &'static str, get: impl Fn(usize) -> f32 + 'a) -> Column<'a> {
    Column {
        name,
        size: 4,
        kind: 'F',
        value: Box::new(move |i| {
            let v = get(i);
            (v.to_le_bytes().to_vec(), format!("{v}"))
        }),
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
            value: Box::new(move |i| (v[i].to_le_bytes().to_vec(), v[i].to_string())),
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
                let line: Vec<String> = cols.iter().map(|c| (c.value)(i).1).collect();
                out.extend_from_slice(line.join(" ").as_bytes());
                out.push(b'\n');
            }
        }
        Encoding::Binary => {
            for i in 0..n {
                cols.iter().for_each(|c| out.extend((c.value)(i).0));
            }
        }
        Encoding::BinaryCompressed => {
            let by_field: Vec<u8> = cols
                .iter()
                .flat_map(|c| (0..n).flat_map(|i| (c.value)(i).0))
                .collect();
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
