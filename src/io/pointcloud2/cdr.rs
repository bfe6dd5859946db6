//! The PointCloud2 message layout in CDR, read with the shared [`CdrReader`].

use super::{PointCloud2, PointCloud2Error, PointField};
use crate::io::cdr::{CdrError, CdrReader};

fn field(r: &mut CdrReader<'_>) -> Result<PointField, CdrError> {
    Ok(PointField {
        name: r.string("fields[].name")?,
        offset: r.u32("fields[].offset")?,
        datatype: r.u8("fields[].datatype")?,
        count: r.u32("fields[].count")?,
    })
}

/// Decodes the message and checks its layout.
pub(super) fn decode_point_cloud2(bytes: &[u8]) -> Result<PointCloud2, PointCloud2Error> {
    let mut r = CdrReader::new(bytes)?;
    let stamp_secs = r.time_secs("header.stamp")?;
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
        stamp_secs,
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
