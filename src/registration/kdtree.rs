//! A static 3D kd-tree for nearest-neighbour and k-nearest-neighbour queries (the GICP target's
//! correspondences and the k-NN fallback of scans without topology).
//!
//! Built once over a slice of points (median split on the widest axis, leaves of up to
//! [`LEAF_SIZE`] points); queries return indices into that slice, nearest first.

use nalgebra::Vector3;

/// Points a leaf holds at most.
const LEAF_SIZE: usize = 8;

/// A kd-tree over borrowed points.
#[derive(Debug)]
pub struct KdTree<'p> {
    points: &'p [Vector3<f64>],
    /// Point indices, permuted so every node's points are a contiguous range.
    order: Vec<u32>,
    nodes: Vec<Node>,
}

#[derive(Clone, Copy, Debug)]
enum Node {
    /// Points `order[start..end]`.
    Leaf { start: u32, end: u32 },
    /// Points with `p[axis] < split` under node `left`, the others under node `right`.
    Split {
        axis: u8,
        split: f64,
        left: u32,
        right: u32,
    },
}

impl<'p> KdTree<'p> {
    /// The tree of `points`.
    pub fn new(points: &'p [Vector3<f64>]) -> Self {
        let mut tree = Self {
            points,
            order: (0..points.len() as u32).collect(),
            nodes: Vec::with_capacity(2 * points.len() / LEAF_SIZE + 1),
        };
        if !points.is_empty() {
            tree.build(0, points.len());
        }
        tree
    }

    /// Builds the node of `order[start..end]` and returns its index.
    fn build(&mut self, start: usize, end: usize) -> u32 {
        let id = self.nodes.len() as u32;
        if end - start <= LEAF_SIZE {
            self.nodes.push(Node::Leaf {
                start: start as u32,
                end: end as u32,
            });
            return id;
        }
        let (mut lo, mut hi) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        );
        for &i in &self.order[start..end] {
            lo = lo.inf(&self.points[i as usize]);
            hi = hi.sup(&self.points[i as usize]);
        }
        let axis = (hi - lo).imax();
        let mid = start + (end - start) / 2;
        let points = self.points;
        self.order[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
            points[a as usize][axis].total_cmp(&points[b as usize][axis])
        });
        let split = points[self.order[mid] as usize][axis];
        self.nodes.push(Node::Leaf { start: 0, end: 0 });
        let left = self.build(start, mid);
        let right = self.build(mid, end);
        self.nodes[id as usize] = Node::Split {
            axis: axis as u8,
            split,
            left,
            right,
        };
        id
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// `true` without points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The nearest point to `q` within `max_dist_sq` (squared metres): `(index, distance²)`.
    pub fn nearest(&self, q: &Vector3<f64>, max_dist_sq: f64) -> Option<(usize, f64)> {
        let mut best = Neighbours::new(1, max_dist_sq);
        if !self.nodes.is_empty() {
            self.search(0, q, &mut best);
        }
        best.found.first().map(|&(d, i)| (i as usize, d))
    }

    /// The `k` nearest points to `q` (`q` itself included when it is one of the points), nearest
    /// first, as `(index, distance²)` into `out` (cleared first).
    pub fn knn(&self, q: &Vector3<f64>, k: usize, out: &mut Vec<(usize, f64)>) {
        out.clear();
        let mut best = Neighbours::new(k, f64::INFINITY);
        if !self.nodes.is_empty() && k > 0 {
            self.search(0, q, &mut best);
        }
        out.extend(best.found.iter().map(|&(d, i)| (i as usize, d)));
    }

    fn search(&self, node: u32, q: &Vector3<f64>, best: &mut Neighbours) {
        match self.nodes[node as usize] {
            Node::Leaf { start, end } => {
                for &i in &self.order[start as usize..end as usize] {
                    best.offer((self.points[i as usize] - q).norm_squared(), i);
                }
            }
            Node::Split {
                axis,
                split,
                left,
                right,
            } => {
                let d = q[axis as usize] - split;
                let (near, far) = if d < 0.0 {
                    (left, right)
                } else {
                    (right, left)
                };
                self.search(near, q, best);
                if d * d <= best.bound() {
                    self.search(far, q, best);
                }
            }
        }
    }
}

/// The best `k` candidates so far, sorted by distance².
struct Neighbours {
    k: usize,
    max_dist_sq: f64,
    found: Vec<(f64, u32)>,
}

impl Neighbours {
    fn new(k: usize, max_dist_sq: f64) -> Self {
        Self {
            k,
            max_dist_sq,
            found: Vec::with_capacity(k + 1),
        }
    }

    /// The distance² a candidate must beat.
    fn bound(&self) -> f64 {
        if self.found.len() < self.k {
            self.max_dist_sq
        } else {
            self.found.last().map_or(self.max_dist_sq, |f| f.0)
        }
    }

    fn offer(&mut self, dist_sq: f64, i: u32) {
        if dist_sq > self.bound() || (self.found.len() == self.k && dist_sq == self.bound()) {
            return;
        }
        let at = self.found.partition_point(|f| f.0 <= dist_sq);
        self.found.insert(at, (dist_sq, i));
        self.found.truncate(self.k);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn cloud(n: usize, seed: u64) -> Vec<Vector3<f64>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-1.0..1.0),
                )
            })
            .collect()
    }

    #[test]
    fn knn_equals_brute_force() {
        for n in [0, 1, 7, 8, 9, 500] {
            let points = cloud(n, n as u64);
            let tree = KdTree::new(&points);
            let mut out = Vec::new();
            for q in cloud(50, 99) {
                tree.knn(&q, 5, &mut out);
                let mut brute: Vec<f64> = points.iter().map(|p| (p - q).norm_squared()).collect();
                brute.sort_by(f64::total_cmp);
                brute.truncate(5);
                let got: Vec<f64> = out.iter().map(|o| o.1).collect();
                assert_eq!(got, brute, "n = {n}");
                let nearest = tree.nearest(&q, 4.0);
                let expected = brute.first().filter(|&&d| d <= 4.0);
                assert_eq!(nearest.map(|n| n.1), expected.copied(), "n = {n}");
            }
        }
    }

    #[test]
    fn duplicate_points_are_all_found() {
        let points = vec![Vector3::new(1.0, 2.0, 3.0); 20];
        let tree = KdTree::new(&points);
        let mut out = Vec::new();
        tree.knn(&points[0], 12, &mut out);
        assert_eq!(out.len(), 12);
        assert!(out.iter().all(|o| o.1 == 0.0));
    }
}
