//! A bounds-checked CDR (XCDR1) reader for the PointCloud2 message layout.
//!
//! CDR aligns each primitive to its size, counted from the byte after the 4-byte encapsulation
//! header; strings are a u32 length (including the NUL) and the bytes; sequences a u32 count and
//! the elements.

use super::{PointCloud2, PointCloud2Error, PointField};

/// A cursor over the CDR body.
struct Reader<'a> {
    body: &'a [u8],
    pos: usize,
    little_endian: bool,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], PointCloud2Error> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.body.len());
        let end = end.ok_or(PointCloud2Error::Truncated {
            what,
            offset: self.pos + 4,
        })?;
        let out = &self.body[self.pos..end];
        self.pos = end;
        Ok(out)
    }

    fn align(&mut self, n: usize, what: &'static str) -> Result<(), PointCloud2Error> {
        let pad = (n - self.pos % n) % n;
        self.take(pad, what).map(|_| ())
    }

    fn u8(&mut self, what: &'static str) -> Result<u8, PointCloud2Error> {
        Ok(self.take(1, what)?[0])
    }

    fn u32(&mut self, what: &'static str) -> Result<u32, PointCloud2Error> {
        self.align(4, what)?;
        let b: [u8; 4] = self.take(4, what)?.try_into().expect("took 4 bytes");
        Ok(if self.little_endian {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    fn string(&mut self, what: &'static str) -> Result<String, PointCloud2Error> {
        let len = self.u32(what)? as usize;
        let bytes = self.take(len, what)?;
        match bytes.split_last() {
            Some((0, text)) => std::str::from_utf8(text)
                .map(str::to_owned)
                .map_err(|_| PointCloud2Error::BadString(what)),
            // Some writers omit the NUL of an empty string (length 0).
            None => Ok(String::new()),
            Some(_) => Err(PointCloud2Error::BadString(what)),
        }
    }

    /// A sequence length, bounded by the bytes left (each element takes at least `min_size`).
    fn count(&mut self, min_size: usize, what: &'static str) -> Result<usize, PointCloud2Error> {
        let n = self.u32(what)? as usize;
        if n.saturating_mul(min_size) > self.body.len() - self.pos {
            return Err(PointCloud2Error::Truncated {
                what,
                offset: self.pos + 4,
            });
        }
        Ok(n)
    }
}

fn field(r: &mut Reader<'_>) -> Result<PointField, PointCloud2Error> {
    Ok(PointField {
        name: r.string("fields[].name")?,
        offset: r.u32("fields[].offset")?,
        datatype: r.u8("fields[].datatype")?,
        count: r.u32("fields[].count")?,
    })
}

/// Decodes the message and checks its layout.
pub(super) fn decode_point_cloud2(bytes: &[u8]) -> Result<PointCloud2, PointCloud2Error> {
    let header = bytes.get(..4).ok_or(PointCloud2Error::Truncated {
        what: "encapsulation header",
        offset: 0,
    })?;
    let little_endian = match u16::from_be_bytes([header[0], header[1]]) {
        0x0001 => true,
        0x0000 => false,
        other => return Err(PointCloud2Error::Encapsulation(other)),
    };
    let mut r = Reader {
        body: &bytes[4..],
        pos: 0,
        little_endian,
    };
    let sec = r.u32("header.stamp.sec")? as i32;
    let nanosec = r.u32("header.stamp.nanosec")?;
    let frame_id = r.string("header.frame_id")?;
    let height = r.u32("height")?;
    let width = r.u32("width")?;
    let n_fields = r.count(13, "fields")?;
    let fields = (0..n_fields)
        .map(|_| field(&mut r))
        .collect::<Result<Vec<_>, _>>()?;
    let is_bigendian = r.u8("is_bigendian")? != 0;
    let point_step = r.u32("point_step")?;
    let row_step = r.u32("row_step")?;
    let data_len = r.count(1, "data")?;
    let data = r.take(data_len, "data")?.to_vec();
    let is_dense = r.u8("is_dense")? != 0;
    let cloud = PointCloud2 {
        stamp_secs: f64::from(sec) + f64::from(nanosec) * 1e-9,
        frame_id,
        height,
        width,
        fields,
        is_bigendian,
        point_step,
        row_step,
        data,
        is_dense,
    };
    cloud.check_layout()?;
    Ok(cloud)
}
