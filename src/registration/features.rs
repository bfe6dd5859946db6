//! Local shape features for global registration: FPFH (Rusu, Blodow & Beetz, ICRA 2009) on a
//! voxel-subsampled cloud.
//!
//! Each keypoint is the centroid of the cloud's points in one voxel; its normal is the smallest
//! eigenvector of its neighbours within `normal_radius`, turned towards a viewpoint (the sensor);
//! its simplified point feature histogram (SPFH) bins the angles `(θ, α, φ)` of the Darboux
//! frame to every neighbour within `feature_radius`, 11 bins each, and the FPFH adds the
//! neighbours' SPFHs weighted by inverse distance. Invariant to rotation and translation, so a
//! cloud moved anywhere has the same descriptors up to the voxel grid's sampling.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use crate::math::grid::{CellKey, CellMap, cell_key};

/// Bins per angle.
pub const FPFH_BINS: usize = 11;
/// Length of a descriptor: three angle histograms.
pub const FPFH_DIM: usize = 3 * FPFH_BINS;

/// One FPFH descriptor (each third sums to 200: its own SPFH and its neighbours', 100 each).
pub type Descriptor = [f32; FPFH_DIM];

/// Keypoints with their descriptors, in the cloud's frame.
#[derive(Clone, Debug, Default)]
pub struct Keypoints {
    /// Positions (voxel centroids).
    pub points: Vec<Vector3<f64>>,
    /// One descriptor per point.
    pub descriptors: Vec<Descriptor>,
}

/// Radii of the features (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeatureRadii {
    /// Voxel edge of the subsampling.
    pub voxel_m: f64,
    /// Neighbours for the normal.
    pub normal_m: f64,
    /// Neighbours for the histograms.
    pub feature_m: f64,
}

/// Fewer neighbours than this within the normal radius: no normal, no keypoint.
const MIN_NORMAL_NEIGHBOURS: usize = 5;
/// Fewer neighbours than this within the feature radius: no descriptor, no keypoint.
const MIN_FEATURE_NEIGHBOURS: usize = 8;

/// The centroid of the points in each voxel of edge `voxel_m`, sorted by voxel key.
pub fn voxel_centroids(points: &[Vector3<f64>], voxel_m: f64) -> Vec<Vector3<f64>> {
    let mut sums: CellMap<(Vector3<f64>, u32)> = CellMap::default();
    for p in points {
        let e = sums
            .entry(cell_key(p, voxel_m))
            .or_insert((Vector3::zeros(), 0));
        e.0 += p;
        e.1 += 1;
    }
    let mut cells: Vec<(CellKey, Vector3<f64>)> = sums
        .into_iter()
        .map(|(k, (s, n))| (k, s / f64::from(n)))
        .collect();
    cells.sort_unstable_by_key(|c| c.0);
    cells.into_iter().map(|c| c.1).collect()
}

/// A hash grid of point indices for radius searches (cell edge = the largest radius asked).
struct NeighbourGrid<'p> {
    points: &'p [Vector3<f64>],
    cell_m: f64,
    cells: CellMap<Vec<u32>>,
}

impl<'p> NeighbourGrid<'p> {
    fn new(points: &'p [Vector3<f64>], cell_m: f64) -> Self {
        let mut cells: CellMap<Vec<u32>> = CellMap::default();
        for (i, p) in points.iter().enumerate() {
            cells.entry(cell_key(p, cell_m)).or_default().push(i as u32);
        }
        Self {
            points,
            cell_m,
            cells,
        }
    }

    /// Indices of the points within `radius_m` (≤ the cell edge) of point `i`, `i` excluded.
    fn within(&self, i: usize, radius_m: f64, out: &mut Vec<u32>) {
        out.clear();
        let p = self.points[i];
        let [x, y, z] = cell_key(&p, self.cell_m);
        let r_sq = radius_m * radius_m;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = self.cells.get(&[x + dx, y + dy, z + dz]) else {
                        continue;
                    };
                    out.extend(list.iter().copied().filter(|&j| {
                        j as usize != i && (self.points[j as usize] - p).norm_squared() <= r_sq
                    }));
                }
            }
        }
    }
}

/// The keypoints and FPFH descriptors of `points`, normals turned towards `viewpoint`.
pub fn fpfh(points: &[Vector3<f64>], radii: &FeatureRadii, viewpoint: &Vector3<f64>) -> Keypoints {
    let centroids = voxel_centroids(points, radii.voxel_m);
    let grid = NeighbourGrid::new(&centroids, radii.feature_m.max(radii.normal_m));
    let mut neighbours = Vec::new();
    let normals: Vec<Option<Vector3<f64>>> = (0..centroids.len())
        .map(|i| {
            grid.within(i, radii.normal_m, &mut neighbours);
            normal_of(&centroids, i, &neighbours, viewpoint)
        })
        .collect();
    // Keypoints: the points with a normal; their feature neighbourhoods among them.
    let kept: Vec<usize> = (0..centroids.len())
        .filter(|&i| normals[i].is_some())
        .collect();
    let points_kept: Vec<Vector3<f64>> = kept.iter().map(|&i| centroids[i]).collect();
    let normals_kept: Vec<Vector3<f64>> = kept.iter().filter_map(|&i| normals[i]).collect();
    let grid = NeighbourGrid::new(&points_kept, radii.feature_m);
    let lists: Vec<Vec<u32>> = (0..points_kept.len())
        .map(|i| {
            grid.within(i, radii.feature_m, &mut neighbours);
            neighbours.clone()
        })
        .collect();
    let spfh: Vec<Descriptor> = (0..points_kept.len())
        .map(|i| spfh_of(&points_kept, &normals_kept, i, &lists[i]))
        .collect();
    let mut out = Keypoints::default();
    for (i, list) in lists.iter().enumerate() {
        if list.len() < MIN_FEATURE_NEIGHBOURS {
            continue;
        }
        out.points.push(points_kept[i]);
        out.descriptors.push(fpfh_of(&points_kept, &spfh, i, list));
    }
    out
}

/// The normal at point `i` from its neighbours, towards `viewpoint`; `None` when too few.
fn normal_of(
    points: &[Vector3<f64>],
    i: usize,
    neighbours: &[u32],
    viewpoint: &Vector3<f64>,
) -> Option<Vector3<f64>> {
    if neighbours.len() + 1 < MIN_NORMAL_NEIGHBOURS {
        return None;
    }
    let all = || std::iter::once(points[i]).chain(neighbours.iter().map(|&j| points[j as usize]));
    let n = (neighbours.len() + 1) as f64;
    let mean = all().sum::<Vector3<f64>>() / n;
    let cov = all().fold(Matrix3::zeros(), |c, p| {
        let d = p - mean;
        c + d * d.transpose()
    }) / n;
    let eig = SymmetricEigen::new(cov);
    let k = eig.eigenvalues.imin();
    let normal: Vector3<f64> = eig.eigenvectors.column(k).into_owned();
    if !normal.iter().all(|v| v.is_finite()) {
        return None;
    }
    Some(if normal.dot(&(viewpoint - points[i])) < 0.0 {
        -normal
    } else {
        normal
    })
}

/// The angles `(θ, α, φ)` of the Darboux frame between two oriented points (PCL's
/// `computePairFeatures`), `None` for coincident points.
fn pair_features(
    p1: &Vector3<f64>,
    n1: &Vector3<f64>,
    p2: &Vector3<f64>,
    n2: &Vector3<f64>,
) -> Option<(f64, f64, f64)> {
    let mut d = p2 - p1;
    let dist = d.norm();
    if dist <= 0.0 {
        return None;
    }
    let (a1, a2) = (n1.dot(&d) / dist, n2.dot(&d) / dist);
    let (u, other, phi) = if a1.abs() < a2.abs() {
        d = -d;
        (n2, n1, -a2)
    } else {
        (n1, n2, a1)
    };
    let v = d.cross(u);
    let v_norm = v.norm();
    if v_norm <= 0.0 {
        return Some((0.0, 0.0, phi));
    }
    let v = v / v_norm;
    let w = u.cross(&v);
    let alpha = v.dot(other);
    let theta = w.dot(other).atan2(u.dot(other));
    Some((theta, alpha, phi))
}

fn bin(value: f64, lo: f64, hi: f64) -> usize {
    let b = ((value - lo) / (hi - lo) * FPFH_BINS as f64) as isize;
    b.clamp(0, FPFH_BINS as isize - 1) as usize
}

/// The SPFH of point `i` over its neighbours (each third sums to 100, or 0 without pairs).
fn spfh_of(
    points: &[Vector3<f64>],
    normals: &[Vector3<f64>],
    i: usize,
    neighbours: &[u32],
) -> Descriptor {
    let mut h = [0f32; FPFH_DIM];
    let features: Vec<(f64, f64, f64)> = neighbours
        .iter()
        .filter_map(|&j| {
            let j = j as usize;
            pair_features(&points[i], &normals[i], &points[j], &normals[j])
        })
        .collect();
    if features.is_empty() {
        return h;
    }
    let step = 100.0 / features.len() as f32;
    let pi = std::f64::consts::PI;
    for (theta, alpha, phi) in features {
        h[bin(theta, -pi, pi)] += step;
        h[FPFH_BINS + bin(alpha, -1.0, 1.0)] += step;
        h[2 * FPFH_BINS + bin(phi, -1.0, 1.0)] += step;
    }
    h
}

/// The FPFH of point `i`: its SPFH plus its neighbours' weighted by inverse distance, the sum
/// normalised to 100 per angle.
fn fpfh_of(
    points: &[Vector3<f64>],
    spfh: &[Descriptor],
    i: usize,
    neighbours: &[u32],
) -> Descriptor {
    let mut sum = [0f64; FPFH_DIM];
    for &j in neighbours {
        let j = j as usize;
        let w = 1.0 / (points[j] - points[i]).norm().max(1e-9);
        for (s, v) in sum.iter_mut().zip(&spfh[j]) {
            *s += w * f64::from(*v);
        }
    }
    let mut out = spfh[i];
    for third in 0..3 {
        let range = third * FPFH_BINS..(third + 1) * FPFH_BINS;
        let total: f64 = sum[range.clone()].iter().sum();
        if total > 0.0 {
            for k in range {
                out[k] += (sum[k] * 100.0 / total) as f32;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Pose, Twist, se3};
    use rand::{Rng, SeedableRng};

    /// A box corner with a cylinder: enough shape for distinct descriptors.
    fn scene(seed: u64) -> Vec<Vector3<f64>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut out = Vec::new();
        for _ in 0..20_000 {
            let (a, b) = (rng.random_range(0.0..4.0), rng.random_range(0.0..3.0));
            out.push(Vector3::new(a, b, 0.0));
            out.push(Vector3::new(a, 0.0, b));
            out.push(Vector3::new(0.0, a, b));
            let t = rng.random_range(0.0..std::f64::consts::TAU);
            out.push(Vector3::new(2.0 + 0.3 * t.cos(), 1.5 + 0.3 * t.sin(), b));
        }
        out
    }

    #[test]
    fn pair_features_are_invariant_to_rigid_motion() {
        let (p1, n1) = (Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.0, 0.6, 0.8));
        let (p2, n2) = (Vector3::new(0.5, -0.2, 0.1), Vector3::new(1.0, 0.0, 0.0));
        let pose = se3::exp(&Twist::new(1.0, -2.0, 0.5, 0.3, -0.7, 1.9));
        let r = pose.rotation;
        let a = pair_features(&p1, &n1, &p2, &n2).unwrap();
        let b = pair_features(
            &(pose * nalgebra::Point3::from(p1)).coords,
            &(r * n1),
            &(pose * nalgebra::Point3::from(p2)).coords,
            &(r * n2),
        )
        .unwrap();
        assert!((a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9 && (a.2 - b.2).abs() < 1e-9);
    }

    #[test]
    fn descriptors_of_a_moved_cloud_match_their_own_keypoints() {
        let cloud = scene(3);
        let radii = FeatureRadii {
            voxel_m: 0.1,
            normal_m: 0.25,
            feature_m: 0.5,
        };
        let a = fpfh(&cloud, &radii, &Vector3::new(2.0, 2.0, 2.0));
        let pose: Pose = se3::exp(&Twist::new(3.0, -1.0, 0.2, 0.1, 0.05, 2.5));
        let moved: Vec<Vector3<f64>> = cloud
            .iter()
            .map(|p| (pose * nalgebra::Point3::from(*p)).coords)
            .collect();
        let b = fpfh(
            &moved,
            &radii,
            &(pose * nalgebra::Point3::new(2.0, 2.0, 2.0)).coords,
        );
        assert!(a.points.len() > 200, "{}", a.points.len());
        // Each of a's keypoints: b's descriptor nearest to it lies within 2 voxels of its pose.
        let mut right = 0;
        for (p, d) in a.points.iter().zip(&a.descriptors) {
            let nearest = (0..b.descriptors.len())
                .min_by(|&i, &j| {
                    distance(d, &b.descriptors[i]).total_cmp(&distance(d, &b.descriptors[j]))
                })
                .unwrap();
            let q = (pose * nalgebra::Point3::from(*p)).coords;
            if (b.points[nearest] - q).norm() < 0.2 {
                right += 1;
            }
        }
        let share = right as f64 / a.points.len() as f64;
        println!(
            "{right} of {} nearest descriptors at the right place",
            a.points.len()
        );
        // Measured 0.116 (planar faces give many alike descriptors); by chance ≈ 0.003.
        assert!(share > 0.05, "{share}");
    }

    fn distance(a: &Descriptor, b: &Descriptor) -> f32 {
        a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
    }
}
