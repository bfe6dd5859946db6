//! Topological neighbourhoods of a scan (Holz & Behnke): an approximate surface reconstruction
//! over the scan's range image, and from it GICP's per-point covariances.
//!
//! Every point has its place `(ring, beam)` in the scan: the line and the beam within it for a
//! rotating 2D scanner, the laser ring and azimuth column for a multi-beam lidar. The range
//! image connects a point with its neighbours along its line (the `line_step_beams` beams on
//! each side) and across the neighbouring lines (the beams of lines `ring ± 1` in the same
//! window); an edge whose two ranges differ by more than `jump_range_ratio` is a jump edge and
//! is cut. The four sides (along +, across +, along −, across −), each the mean of its connected
//! points, span a fan of triangles around the point; the normal is their area-weighted sum, and
//! the covariance GICP's plane prior `R diag(ε, 1, 1) Rᵀ` in the normal's frame
//! (`I − (1 − ε) n nᵀ`). A point whose neighbourhood spans no triangle (the end of a line, a
//! lonely line, every edge cut) has no covariance and is not registered.
//!
//! A scan without topology (every `ring` and `beam` zero: KITTI `.bin`, most PCD files) falls
//! back to the `knn` nearest neighbours of each point among the registered points (small_gicp's
//! way): the normal is the smallest eigenvector of their covariance.

use std::collections::HashMap;
use std::hash::BuildHasherDefault;

use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

use super::FxHasher;
use super::config::GicpConfig;
use super::kdtree::KdTree;

/// A point's place in its scan's topology: its line (ring) and its beam within the line.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct LineBeam {
    /// Line of a rotating 2D scanner, ring of a multi-beam lidar.
    pub ring: u16,
    /// Beam within the line, azimuth column of a multi-beam lidar.
    pub beam: u16,
}

/// Where a registration's per-point covariances came from (reported in its result).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Neighbourhoods {
    /// The method uses no per-point neighbourhoods (surfel GMM, point-to-plane).
    #[default]
    NotUsed,
    /// The scan's own topology: the range-image mesh.
    Topology,
    /// k nearest neighbours: the scan had no topology.
    KnnFallback,
}

impl Neighbourhoods {
    /// Lower-case name, as in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::NotUsed => "not-used",
            Self::Topology => "topology",
            Self::KnnFallback => "knn-fallback",
        }
    }
}

/// `true` when `lines` carries a topology: not every point at ring 0, beam 0.
pub fn has_topology(lines: &[LineBeam]) -> bool {
    lines.iter().any(|l| l.ring != 0 || l.beam != 0)
}

/// `true` when `lines` has rings but no columns: every beam 0, some ring not. PCD files and
/// PointCloud2 messages of multi-beam lidars carry a `ring` field, not the azimuth column.
pub fn rings_without_columns(lines: &[LineBeam]) -> bool {
    lines.iter().all(|l| l.beam == 0) && lines.iter().any(|l| l.ring != 0)
}

/// The places of a ring-only scan (`points` in the sensor frame) with each point's azimuth
/// column: its azimuth about the sensor's z axis, in columns as wide as the azimuth step
/// between neighbouring returns of the fullest ring (the median step, so that missing returns
/// and second echoes do not widen or narrow them). A spinning lidar fires its rings at the same
/// azimuths, so a column lines up across the rings as the range image needs.
pub fn azimuth_columns(points: &[Vector3<f64>], lines: &[LineBeam]) -> Vec<LineBeam> {
    use std::f64::consts::{PI, TAU};
    let azimuth = |p: &Vector3<f64>| p.y.atan2(p.x);
    let rings = lines.iter().map(|l| usize::from(l.ring)).max().unwrap_or(0) + 1;
    let mut per_ring = vec![0usize; rings];
    for l in lines {
        per_ring[usize::from(l.ring)] += 1;
    }
    let (fullest, count) = per_ring
        .iter()
        .copied()
        .enumerate()
        .max_by_key(|&(_, n)| n)
        .unwrap_or((0, 1));
    let mut azimuths: Vec<f64> = lines
        .iter()
        .zip(points)
        .filter(|(l, _)| usize::from(l.ring) == fullest)
        .map(|(_, p)| azimuth(p))
        .filter(|a| a.is_finite())
        .collect();
    azimuths.sort_by(f64::total_cmp);
    let mut steps: Vec<f64> = azimuths
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|&step| step > 1e-7)
        .collect();
    let columns = if steps.is_empty() {
        count
    } else {
        let middle = steps.len() / 2;
        let (_, median, _) = steps.select_nth_unstable_by(middle, f64::total_cmp);
        (TAU / *median).round() as usize
    }
    .clamp(1, usize::from(u16::MAX));
    lines
        .iter()
        .zip(points)
        .map(|(l, p)| {
            let turn = (azimuth(p) + PI) / TAU;
            // `as` saturates (NaN to 0), and the modulo keeps +π in the first column.
            let column = ((turn * columns as f64) as usize) % columns;
            LineBeam {
                ring: l.ring,
                beam: column as u16,
            }
        })
        .collect()
}

/// GICP's plane prior `R diag(ε, 1, 1) Rᵀ` for unit normal `n`: `I − (1 − ε) n nᵀ`.
pub fn plane_covariance(normal: &Vector3<f64>, epsilon: f64) -> Matrix3<f64> {
    Matrix3::identity() - (1.0 - epsilon) * normal * normal.transpose()
}

/// Beyond this many cells per point the range image is a hash map instead of a dense array
/// (a scan whose ring and beam numbers are sparse, or hostile).
const DENSE_CELLS_PER_POINT: usize = 8;

/// The range image of one scan: the point at each `(ring, beam)`, and every point's range.
#[derive(Debug)]
pub struct RangeImage<'p> {
    points: &'p [Vector3<f64>],
    lines: &'p [LineBeam],
    ranges: Vec<f64>,
    lookup: Lookup,
}

#[derive(Debug)]
enum Lookup {
    /// `cells[ring · beams + beam]`: point index + 1, 0 for none.
    Dense {
        beams: usize,
        cells: Vec<u32>,
    },
    Sparse(HashMap<LineBeam, u32, BuildHasherDefault<FxHasher>>),
}

impl<'p> RangeImage<'p> {
    /// The range image of `points` (sensor frame) at `lines` (the same length); `None` when
    /// the lengths differ or the scan has no topology. A second point at an occupied place (a
    /// second echo) is not in the image; it still gets its own neighbourhood.
    pub fn new(points: &'p [Vector3<f64>], lines: &'p [LineBeam]) -> Option<Self> {
        if points.len() != lines.len() || !has_topology(lines) || points.len() >= u32::MAX as usize
        {
            return None;
        }
        let rings = lines.iter().map(|l| usize::from(l.ring)).max()? + 1;
        let beams = lines.iter().map(|l| usize::from(l.beam)).max()? + 1;
        let lookup = if rings * beams <= DENSE_CELLS_PER_POINT * points.len() + 1024 {
            let mut cells = vec![0u32; rings * beams];
            for (i, l) in lines.iter().enumerate() {
                let cell = &mut cells[usize::from(l.ring) * beams + usize::from(l.beam)];
                if *cell == 0 {
                    *cell = i as u32 + 1;
                }
            }
            Lookup::Dense { beams, cells }
        } else {
            let mut map = HashMap::with_capacity_and_hasher(points.len(), Default::default());
            for (i, l) in lines.iter().enumerate() {
                map.entry(*l).or_insert(i as u32 + 1);
            }
            Lookup::Sparse(map)
        };
        Some(Self {
            points,
            lines,
            ranges: points.iter().map(|p| p.norm()).collect(),
            lookup,
        })
    }

    /// The point at `(ring, beam)`, if any.
    pub fn at(&self, ring: i32, beam: i32) -> Option<usize> {
        let (Ok(ring), Ok(beam)) = (u16::try_from(ring), u16::try_from(beam)) else {
            return None;
        };
        let slot = match &self.lookup {
            Lookup::Dense { beams, cells } => {
                if usize::from(beam) >= *beams {
                    return None;
                }
                *cells.get(usize::from(ring) * beams + usize::from(beam))?
            }
            Lookup::Sparse(map) => *map.get(&LineBeam { ring, beam })?,
        };
        (slot > 0).then(|| slot as usize - 1)
    }

    /// `true` when the mesh edge between points `i` and `j` survives the jump-edge test: the
    /// larger range over the smaller is at most `jump_range_ratio`.
    pub fn connected(&self, i: usize, j: usize, jump_range_ratio: f64) -> bool {
        let (a, b) = (self.ranges[i], self.ranges[j]);
        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
        lo > 0.0 && hi <= jump_range_ratio * lo
    }

    /// The mean of the points connected to `i` on line `ring + ring_offset` at beams
    /// `beam + lo ..= beam + hi` (clipped to the image), relative to point `i`.
    fn side(
        &self,
        i: usize,
        ring_offset: i32,
        lo: i32,
        hi: i32,
        ratio: f64,
    ) -> Option<Vector3<f64>> {
        let l = self.lines[i];
        let ring = i32::from(l.ring) + ring_offset;
        let (first, last) = (
            (i32::from(l.beam) + lo).max(0),
            (i32::from(l.beam) + hi).min(i32::from(u16::MAX)),
        );
        if last < first {
            return None;
        }
        let (mut sum, mut n) = (Vector3::zeros(), 0u32);
        let (centre, range) = (self.points[i], self.ranges[i]);
        let (near, far) = (range / ratio, range * ratio);
        let mut take = |slot: u32| {
            if slot == 0 || slot as usize - 1 == i {
                return;
            }
            let j = slot as usize - 1;
            // `connected(i, j)`: the larger range over the smaller at most `ratio`.
            let r = self.ranges[j];
            if r >= near && r <= far && r > 0.0 {
                sum += self.points[j];
                n += 1;
            }
        };
        match &self.lookup {
            Lookup::Dense { beams, cells } => {
                let rings = cells.len() / beams;
                if ring < 0 || ring as usize >= rings || first as usize >= *beams {
                    return None;
                }
                let row = &cells[ring as usize * beams..(ring as usize + 1) * beams];
                let last = (last as usize).min(beams - 1);
                row[first as usize..=last]
                    .iter()
                    .for_each(|&slot| take(slot));
            }
            Lookup::Sparse(_) => {
                for beam in first..=last {
                    if let Some(j) = self.at(ring, beam) {
                        take(j as u32 + 1);
                    }
                }
            }
        }
        (n > 0).then(|| sum / f64::from(n) - centre)
    }

    /// The unit normal of point `i`'s mesh neighbourhood (see the module), `None` when its
    /// connected neighbours span no triangle.
    pub fn normal(&self, i: usize, config: &GicpConfig) -> Option<Vector3<f64>> {
        let k = i32::from(config.line_step_beams);
        let ratio = config.jump_range_ratio;
        // Counter-clockwise in the range image: along +, across +, along −, across −.
        let sides = [
            self.side(i, 0, 1, k, ratio),
            self.side(i, 1, -k, k, ratio),
            self.side(i, 0, -k, -1, ratio),
            self.side(i, -1, -k, k, ratio),
        ];
        let mut sum = Vector3::zeros();
        for s in 0..4 {
            if let (Some(a), Some(b)) = (sides[s], sides[(s + 1) % 4]) {
                let c = a.cross(&b);
                // A sliver (sides within ~3° of each other) says nothing about the surface.
                if c.norm() > 0.05 * a.norm() * b.norm() {
                    sum += c;
                }
            }
        }
        let norm = sum.norm();
        (norm > 0.0).then(|| sum / norm)
    }
}

/// The per-point surface normals GICP's covariances come from, and where they came from.
#[derive(Clone, Debug, PartialEq)]
pub struct PointCovariances {
    /// Per selected point: its unit normal (sensor frame), `None` without a surface; its
    /// covariance is [`plane_covariance`] of it.
    pub normals: Vec<Option<Vector3<f64>>>,
    /// Topology, or the k-NN fallback.
    pub source: Neighbourhoods,
}

impl PointCovariances {
    /// The plane-prior covariance of selected point `k`, `None` without a surface.
    pub fn covariance(&self, k: usize, epsilon: f64) -> Option<Matrix3<f64>> {
        self.normals[k].map(|n| plane_covariance(&n, epsilon))
    }
}

/// The covariances of the `selected` points of a scan (`points` in the sensor frame, `lines`
/// their topology, or `None`): from the range image when the scan has a topology (with
/// [`azimuth_columns`] when it has rings only), else from the `knn` nearest selected points.
pub fn point_covariances(
    points: &[Vector3<f64>],
    lines: Option<&[LineBeam]>,
    selected: &[usize],
    config: &GicpConfig,
) -> PointCovariances {
    let derived;
    let lines = match lines {
        Some(l) if points.len() == l.len() && rings_without_columns(l) => {
            derived = azimuth_columns(points, l);
            Some(derived.as_slice())
        }
        other => other,
    };
    if let Some(image) = lines.and_then(|l| RangeImage::new(points, l)) {
        let normals = selected.iter().map(|&i| image.normal(i, config)).collect();
        return PointCovariances {
            normals,
            source: Neighbourhoods::Topology,
        };
    }
    let subset: Vec<Vector3<f64>> = selected.iter().map(|&i| points[i]).collect();
    PointCovariances {
        normals: knn_normals(&subset, config.knn),
        source: Neighbourhoods::KnnFallback,
    }
}

/// The k-NN normal (smallest eigenvector of the `knn` nearest points' covariance) of every point
/// of `points` among `points`.
pub fn knn_normals(points: &[Vector3<f64>], knn: usize) -> Vec<Option<Vector3<f64>>> {
    let tree = KdTree::new(points);
    let mut found = Vec::new();
    points
        .iter()
        .map(|p| {
            tree.knn(p, knn, &mut found);
            if found.len() < 3 {
                return None;
            }
            let n = found.len() as f64;
            let mean = found.iter().map(|&(j, _)| points[j]).sum::<Vector3<f64>>() / n;
            let spread = found.iter().fold(Matrix3::zeros(), |acc, &(j, _)| {
                let d = points[j] - mean;
                acc + d * d.transpose()
            }) / n;
            let eigen = spread.symmetric_eigen();
            Some(
                eigen
                    .eigenvectors
                    .column(eigen.eigenvalues.imin())
                    .into_owned(),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic rotating-2D-like range image: `rings` lines of `beams` beams, line r at
    /// angle r·`line_step` about x, beam b at angle b·0.25° in the line, each ray cut by
    /// `surface` (a range along a direction).
    fn image(
        rings: u16,
        beams: u16,
        line_step_rad: f64,
        surface: impl Fn(&Vector3<f64>) -> Option<f64>,
    ) -> (Vec<Vector3<f64>>, Vec<LineBeam>) {
        let (mut points, mut lines) = (Vec::new(), Vec::new());
        for ring in 0..rings {
            let phi = f64::from(ring) * line_step_rad;
            for beam in 0..beams {
                let theta = (-45.0 + 0.25 * f64::from(beam)).to_radians();
                let in_line = Vector3::new(theta.cos(), theta.sin(), 0.0);
                let d = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), phi) * in_line;
                if let Some(range) = surface(&d) {
                    points.push(d * range);
                    lines.push(LineBeam { ring, beam });
                }
            }
        }
        (points, lines)
    }

    /// The range along `d` to the plane `nᵀx = c` (in front of the sensor only).
    fn plane(n: Vector3<f64>, c: f64) -> impl Fn(&Vector3<f64>) -> Option<f64> {
        move |d| {
            let t = c / n.dot(d);
            (t > 0.1 && t < 30.0).then_some(t)
        }
    }

    #[test]
    fn a_plane_has_its_normal_at_every_interior_point() {
        let config = GicpConfig::default();
        let n = Vector3::new(1.0, 0.3, 0.2).normalize();
        let (points, lines) = image(8, 360, 9f64.to_radians(), plane(n, 3.0));
        let image = RangeImage::new(&points, &lines).unwrap();
        let k = config.line_step_beams;
        let mut interior = 0;
        for (i, l) in lines.iter().enumerate() {
            if l.ring == 0 || l.ring == 7 || l.beam < k || l.beam >= 360 - k {
                continue;
            }
            // Interior: every mesh neighbour exists (the plane is seen by all of them).
            let normal = image
                .normal(i, &config)
                .expect("an interior point has a normal");
            assert!(normal.dot(&n).abs() > 1.0 - 1e-9, "point {i}: {normal}");
            interior += 1;
        }
        assert!(interior > 1500, "{interior} interior points");
        let cov = plane_covariance(&n, config.epsilon);
        assert!((cov * n - config.epsilon * n).norm() < 1e-12);
    }

    #[test]
    fn jump_edges_are_not_connected() {
        let config = GicpConfig::default();
        // A wall at x = 6 m with a box face at x = 2 m in front of it where y > 1.2 z: the
        // boundary runs along the lines (within each line, at its middle beam) and across them
        // (between the lines at 36° and 45°).
        let surface = |d: &Vector3<f64>| {
            let near = 2.0 / d.x;
            let far = 6.0 / d.x;
            (d.x > 0.1).then(|| if d.y > 1.2 * d.z { near } else { far })
        };
        let (points, lines) = image(8, 360, 9f64.to_radians(), surface);
        let image = RangeImage::new(&points, &lines).unwrap();
        let mut jumps = 0;
        for i in 0..points.len() {
            let l = lines[i];
            for (dr, db) in [(0, 1), (1, 0)] {
                let Some(j) = image.at(i32::from(l.ring) + dr, i32::from(l.beam) + db) else {
                    continue;
                };
                let across = (points[i].x - points[j].x).abs() > 1.0;
                assert_eq!(image.connected(i, j, config.jump_range_ratio), !across);
                jumps += usize::from(across);
            }
            // Every point's normal is its own surface's (x), never bent over the jump.
            if let Some(normal) = image.normal(i, &config) {
                assert!(normal.x.abs() > 1.0 - 1e-9, "point {i} ({l:?}): {normal}");
            }
        }
        assert!(jumps > 200, "{jumps} jump edges");
    }

    #[test]
    fn a_scan_without_topology_uses_the_fallback_and_says_so() {
        let config = GicpConfig::default();
        let n = Vector3::new(0.0, 0.0, 1.0);
        let (points, lines) = image(8, 200, 9f64.to_radians(), plane(n, -1.0));
        let selected: Vec<usize> = (0..points.len()).step_by(7).collect();
        let with = point_covariances(&points, Some(&lines), &selected, &config);
        assert_eq!(with.source, Neighbourhoods::Topology);
        let zero = vec![LineBeam::default(); points.len()];
        for lines in [None, Some(zero.as_slice())] {
            let without = point_covariances(&points, lines, &selected, &config);
            assert_eq!(without.source, Neighbourhoods::KnnFallback);
            assert_eq!(without.normals.len(), selected.len());
            assert!(without.normals.iter().all(Option::is_some));
        }
    }

    #[test]
    fn a_ring_only_scan_gets_its_columns_from_the_azimuth() {
        // A spinning lidar: 16 rings over ±15°, 1800 columns, inside a box room (walls at
        // x = ±6, y = ±4, floor and ceiling at z = ∓1.5, 2), some returns missing.
        let (mut points, mut lines) = (Vec::new(), Vec::new());
        for ring in 0..16u16 {
            let elevation = (-15.0 + 2.0 * f64::from(ring)).to_radians();
            for column in 0..1800u16 {
                if (u32::from(ring) * 7 + u32::from(column) * 13) % 29 == 0 {
                    continue;
                }
                let azimuth = -std::f64::consts::PI
                    + std::f64::consts::TAU * (f64::from(column) + 0.5) / 1800.0;
                let d = Vector3::new(
                    elevation.cos() * azimuth.cos(),
                    elevation.cos() * azimuth.sin(),
                    elevation.sin(),
                );
                let range = [(0, 6.0), (1, 4.0), (2, 2.0)]
                    .iter()
                    .flat_map(|&(axis, wall)| {
                        let z_wall = if axis == 2 && d.z < 0.0 { 1.5 } else { wall };
                        (d[axis].abs() > 1e-9).then(|| z_wall / d[axis].abs())
                    })
                    .fold(f64::INFINITY, f64::min);
                points.push(d * range);
                lines.push(LineBeam { ring, beam: column });
            }
        }
        let ring_only: Vec<LineBeam> = lines.iter().map(|l| LineBeam { beam: 0, ..*l }).collect();
        assert!(rings_without_columns(&ring_only));
        assert!(!rings_without_columns(&lines));
        // The median step finds the 1800 columns despite the missing returns.
        assert_eq!(azimuth_columns(&points, &ring_only), lines);
        let config = GicpConfig::default();
        let selected: Vec<usize> = (0..points.len()).step_by(5).collect();
        let true_normals = point_covariances(&points, Some(&lines), &selected, &config).normals;
        let found = point_covariances(&points, Some(&ring_only), &selected, &config);
        assert_eq!(found.source, Neighbourhoods::Topology);
        let (mut both, mut agree) = (0, 0);
        for (a, b) in true_normals.iter().zip(&found.normals) {
            if let (Some(a), Some(b)) = (a, b) {
                both += 1;
                agree += usize::from(a.dot(b).abs() > 10f64.to_radians().cos());
            }
        }
        let with_normal = found.normals.iter().filter(|n| n.is_some()).count();
        assert!(
            with_normal * 10 >= selected.len() * 9,
            "{with_normal} of {} with a normal",
            selected.len()
        );
        assert!(agree * 100 >= both * 98, "{agree} of {both} normals agree");
        // Without the columns every ring is one place: almost no point had a neighbourhood.
        let collapsed = RangeImage::new(&points, &ring_only).unwrap();
        let lonely = selected
            .iter()
            .filter(|&&i| collapsed.normal(i, &config).is_none())
            .count();
        assert!(
            lonely * 10 >= selected.len() * 9,
            "{lonely} without a normal"
        );
    }

    #[test]
    fn hostile_indices_neither_panic_nor_allocate_the_whole_image() {
        let points = vec![Vector3::new(1.0, 0.0, 0.0), Vector3::new(1.0, 0.1, 0.0)];
        let lines = [
            LineBeam {
                ring: u16::MAX,
                beam: u16::MAX,
            },
            LineBeam { ring: 0, beam: 0 },
        ];
        let image = RangeImage::new(&points, &lines).unwrap();
        assert!(matches!(image.lookup, Lookup::Sparse(_)));
        assert_eq!(image.at(i32::from(u16::MAX), i32::from(u16::MAX)), Some(0));
        assert_eq!(image.at(-1, 0), None);
        assert!(image.normal(0, &GicpConfig::default()).is_none());
        assert!(RangeImage::new(&points, &lines[..1]).is_none());
    }
}
