//! Map pieces on the wire: surfels and cell indices (for snapshots and deltas).

use super::proto;
use crate::map::CellKey;
use crate::surfel::Surfel;

impl From<&Surfel> for proto::Surfel {
    /// Covariance as its upper triangle xx, xy, xz, yy, yz, zz.
    fn from(s: &Surfel) -> Self {
        let c = &s.covariance;
        Self {
            mean: Some((&s.mean).into()),
            covariance_upper: vec![
                c[(0, 0)],
                c[(0, 1)],
                c[(0, 2)],
                c[(1, 1)],
                c[(1, 2)],
                c[(2, 2)],
            ],
            normal: Some((&s.normal).into()),
            eigenvalues: s.eigenvalues.iter().copied().collect(),
            point_count: s.count,
        }
    }
}

impl From<CellKey> for proto::CellIndex {
    fn from(key: CellKey) -> Self {
        Self {
            x: i64::from(key[0]),
            y: i64::from(key[1]),
            z: i64::from(key[2]),
        }
    }
}

impl TryFrom<&proto::CellIndex> for CellKey {
    type Error = super::WireError;

    /// Rejects indices outside the `i32` range of map keys.
    fn try_from(index: &proto::CellIndex) -> Result<Self, super::WireError> {
        let component = |v: i64, i: usize| {
            i32::try_from(v).map_err(|_| super::WireError::OutOfRange {
                field: "cell index",
                index: i,
                reason: "must fit in i32",
            })
        };
        Ok([
            component(index.x, 0)?,
            component(index.y, 1)?,
            component(index.z, 2)?,
        ])
    }
}
