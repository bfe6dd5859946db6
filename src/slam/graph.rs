//! The pose graph and its optimisation: Levenberg–Marquardt on SE(3) (left updates, see
//! [`super::edge`]), each step a sparse Cholesky solve of the block-sparse normal equations with
//! `faer`; loop edges robustified by a Cauchy kernel (iteratively reweighted). Node 0 is held
//! fixed (it defines the world frame).

use std::collections::BTreeMap;
use std::time::Instant;

use faer::Side;
use faer::prelude::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, Triplet};
use nalgebra::{DVector, Matrix6, Vector6};

use super::edge::{Edge, EdgeKind};
use crate::math::{Pose, Twist, se3};

/// Why the graph refused an input or could not be optimised. The graph is unchanged by it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GraphError {
    /// A pose or a measurement holds NaN or infinity.
    #[error("non-finite pose or measurement")]
    NonFinite,
    /// An edge names a node the graph does not have, or the same node twice.
    #[error("edge {from} → {to} with {nodes} nodes")]
    BadNodes {
        /// From node.
        from: usize,
        /// To node.
        to: usize,
        /// Nodes in the graph.
        nodes: usize,
    },
    /// An information matrix is not finite, symmetric and positive definite.
    #[error("information matrix not finite, symmetric and positive definite")]
    BadInformation,
    /// The normal equations could not be factorised (a node without any constraint).
    #[error("normal equations not positive definite (an unconstrained node?)")]
    Singular,
}

/// How optimisation ended.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OptimiseReport {
    /// Linearisations.
    pub iterations: usize,
    /// Robust cost before and after.
    pub initial_cost: f64,
    /// Robust cost after.
    pub final_cost: f64,
    /// The last step was below the threshold (else the iteration budget ran out).
    pub converged: bool,
    /// Wall-clock time (s).
    pub secs: f64,
}

/// The settings of one optimisation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OptimiseSettings {
    /// Linearisations at most.
    pub max_iterations: usize,
    /// Cauchy scale of loop edges (σ units).
    pub loop_kernel_scale: f64,
}

/// Nodes (`world_from_keyframe`) and edges.
#[derive(Clone, Debug, Default)]
pub struct PoseGraph {
    poses: Vec<Pose>,
    edges: Vec<Edge>,
}

fn finite_pose(p: &Pose) -> bool {
    p.translation.vector.iter().all(|v| v.is_finite())
        && p.rotation.coords.iter().all(|v| v.is_finite())
}

/// The upper blocks `(row, column)` of the normal matrix, over nodes 1..
type Blocks = BTreeMap<(usize, usize), Matrix6<f64>>;

/// A step below these (m, rad) on every node ends the optimisation.
const STEP_TRANSLATION_M: f64 = 1e-6;
const STEP_ROTATION_RAD: f64 = 1e-7;

impl PoseGraph {
    /// An empty graph.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a node at `world_from_node`; its index.
    pub fn add_node(&mut self, world_from_node: Pose) -> Result<usize, GraphError> {
        if !finite_pose(&world_from_node) {
            return Err(GraphError::NonFinite);
        }
        self.poses.push(world_from_node);
        Ok(self.poses.len() - 1)
    }

    /// Adds a node and (when given) an edge to it, both checked first: on an error neither is
    /// added. The node's index.
    pub fn add_node_with_edge(
        &mut self,
        world_from_node: Pose,
        edge: Option<Edge>,
    ) -> Result<usize, GraphError> {
        if !finite_pose(&world_from_node) {
            return Err(GraphError::NonFinite);
        }
        if let Some(edge) = &edge {
            Self::check_edge(edge, self.poses.len() + 1)?;
        }
        self.poses.push(world_from_node);
        self.edges.extend(edge);
        Ok(self.poses.len() - 1)
    }

    /// Adds an edge after checking it; its index.
    pub fn add_edge(&mut self, edge: Edge) -> Result<usize, GraphError> {
        Self::check_edge(&edge, self.poses.len())?;
        self.edges.push(edge);
        Ok(self.edges.len() - 1)
    }

    fn check_edge(edge: &Edge, nodes: usize) -> Result<(), GraphError> {
        if edge.from >= nodes || edge.to >= nodes || edge.from == edge.to {
            return Err(GraphError::BadNodes {
                from: edge.from,
                to: edge.to,
                nodes,
            });
        }
        if !finite_pose(&edge.from_from_to) {
            return Err(GraphError::NonFinite);
        }
        let info = &edge.information;
        let symmetric = (info - info.transpose()).abs().max() <= 1e-9 * info.abs().max();
        if !info.iter().all(|v| v.is_finite()) || !symmetric || info.cholesky().is_none() {
            return Err(GraphError::BadInformation);
        }
        Ok(())
    }

    /// The nodes' poses, by index.
    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    /// The edges, in the order added.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// Replaces edge `index`'s measurement and information after checking them (on an error,
    /// or for an index out of range, the edge is unchanged).
    pub fn remeasure(
        &mut self,
        index: usize,
        from_from_to: Pose,
        information: Matrix6<f64>,
    ) -> Result<(), GraphError> {
        let nodes = self.poses.len();
        let Some(edge) = self.edges.get_mut(index) else {
            return Err(GraphError::BadNodes {
                from: index,
                to: index,
                nodes,
            });
        };
        let replaced = Edge {
            from_from_to,
            information,
            ..*edge
        };
        Self::check_edge(&replaced, nodes)?;
        *edge = replaced;
        Ok(())
    }

    /// Switches edge `index` off (it stays listed, inactive).
    pub fn deactivate(&mut self, index: usize) {
        if let Some(e) = self.edges.get_mut(index) {
            e.active = false;
        }
    }

    /// `χ²` of an edge at the current estimate.
    pub fn chi2(&self, index: usize) -> f64 {
        let e = &self.edges[index];
        e.chi2(&self.poses[e.from], &self.poses[e.to])
    }

    /// Checks the invariants: finite poses, edges between distinct existing nodes.
    pub fn assert_well_formed(&self) {
        assert!(self.poses.iter().all(finite_pose), "non-finite pose");
        for e in &self.edges {
            assert!(e.from < self.poses.len() && e.to < self.poses.len() && e.from != e.to);
            assert!(e.information.iter().all(|v| v.is_finite()));
        }
    }

    fn robust(&self, edge: &Edge, chi2: f64, scale: f64) -> (f64, f64) {
        match edge.kind {
            EdgeKind::Odometry => (chi2, 1.0),
            EdgeKind::Loop => {
                let c2 = scale * scale;
                (c2 * (chi2 / c2).ln_1p(), 1.0 / (1.0 + chi2 / c2))
            }
        }
    }

    /// The robust cost at `poses`.
    fn cost(&self, poses: &[Pose], scale: f64) -> f64 {
        (self.edges.iter().filter(|e| e.active))
            .map(|e| {
                let chi2 = e.chi2(&poses[e.from], &poses[e.to]);
                self.robust(e, chi2, scale).0
            })
            .sum()
    }

    /// The normal equations `H δ = −b` (upper blocks of H) over nodes 1.., weights at `poses`.
    fn normal_equations(&self, scale: f64) -> (Blocks, DVector<f64>) {
        let n = self.poses.len() - 1;
        let mut blocks = Blocks::new();
        let mut b = DVector::zeros(6 * n);
        for i in 1..self.poses.len() {
            blocks.insert((i - 1, i - 1), Matrix6::zeros());
        }
        for edge in self.edges.iter().filter(|e| e.active) {
            let (ta, tb) = (&self.poses[edge.from], &self.poses[edge.to]);
            let (e, ja, jb) = edge.linearize(ta, tb);
            let chi2 = e.dot(&(edge.information * e));
            let w = self.robust(edge, chi2, scale).1;
            let omega = edge.information * w;
            let parts = [(edge.from, ja), (edge.to, jb)];
            for &(i, ji) in &parts {
                let Some(vi) = i.checked_sub(1) else { continue };
                let g: Vector6<f64> = ji.transpose() * omega * e;
                let mut rows = b.fixed_rows_mut::<6>(6 * vi);
                rows += g;
                for &(j, jj) in &parts {
                    let Some(vj) = j.checked_sub(1) else { continue };
                    if vi <= vj {
                        let h = ji.transpose() * omega * jj;
                        *blocks.entry((vi, vj)).or_insert_with(Matrix6::zeros) += h;
                    }
                }
            }
        }
        (blocks, b)
    }

    /// Optimises the nodes (node 0 fixed); the graph keeps the best estimate found.
    pub fn optimise(&mut self, settings: &OptimiseSettings) -> Result<OptimiseReport, GraphError> {
        let start = Instant::now();
        let scale = settings.loop_kernel_scale;
        let initial_cost = self.cost(&self.poses, scale);
        let mut report = OptimiseReport {
            initial_cost,
            final_cost: initial_cost,
            ..OptimiseReport::default()
        };
        if self.poses.len() < 2 {
            report.converged = true;
            report.secs = start.elapsed().as_secs_f64();
            return Ok(report);
        }
        let mut lambda = 1e-4;
        let mut symbolic: Option<SymbolicLlt<usize>> = None;
        let mut cost = initial_cost;
        while report.iterations < settings.max_iterations {
            report.iterations += 1;
            let (blocks, b) = self.normal_equations(scale);
            let mut improved = false;
            for _ in 0..10 {
                let Some(step) = solve(&blocks, &b, lambda, &mut symbolic)? else {
                    lambda *= 10.0;
                    continue;
                };
                let candidate = self.stepped(&step);
                let new_cost = self.cost(&candidate, scale);
                if new_cost.is_finite() && new_cost <= cost {
                    let small = small_step(&step);
                    self.poses = candidate;
                    let relative = (cost - new_cost) / cost.max(1e-300);
                    cost = new_cost;
                    lambda = (lambda / 3.0).max(1e-9);
                    improved = true;
                    if small || relative < 1e-12 {
                        report.converged = true;
                    }
                    break;
                }
                lambda *= 4.0;
            }
            if !improved || report.converged {
                report.converged = true;
                break;
            }
        }
        report.final_cost = cost;
        report.secs = start.elapsed().as_secs_f64();
        Ok(report)
    }

    /// [`PoseGraph::optimise`]; then, while a loop edge's χ² exceeds `reject_chi2`, switches
    /// the worst one off and optimises again. Returns the last report, the total time and
    /// iterations in it, and the edges switched off.
    pub fn optimise_switching(
        &mut self,
        settings: &OptimiseSettings,
        reject_chi2: f64,
    ) -> Result<(OptimiseReport, Vec<usize>), GraphError> {
        let mut switched = Vec::new();
        let (mut iterations, mut secs, mut initial) = (0, 0.0, None);
        loop {
            let report = self.optimise(settings)?;
            iterations += report.iterations;
            secs += report.secs;
            let initial_cost = *initial.get_or_insert(report.initial_cost);
            let worst = (0..self.edges.len())
                .filter(|&i| self.edges[i].active && self.edges[i].kind == EdgeKind::Loop)
                .map(|i| (self.chi2(i), i))
                .max_by(|a, b| a.0.total_cmp(&b.0));
            match worst {
                Some((chi2, i)) if chi2 > reject_chi2 => {
                    tracing::debug!("pose graph: loop edge {i} switched off (χ² {chi2:.1})");
                    self.deactivate(i);
                    switched.push(i);
                }
                _ => {
                    let total = OptimiseReport {
                        iterations,
                        secs,
                        initial_cost,
                        ..report
                    };
                    return Ok((total, switched));
                }
            }
        }
    }

    fn stepped(&self, step: &DVector<f64>) -> Vec<Pose> {
        let mut out = self.poses.clone();
        for (i, pose) in out.iter_mut().enumerate().skip(1) {
            let d: Twist = step.fixed_rows::<6>(6 * (i - 1)).into_owned();
            *pose = se3::left_update(&d, pose);
        }
        out
    }
}

fn small_step(step: &DVector<f64>) -> bool {
    step.as_slice().chunks(6).all(|d| {
        d[..3].iter().all(|v| v.abs() < STEP_TRANSLATION_M)
            && d[3..].iter().all(|v| v.abs() < STEP_ROTATION_RAD)
    })
}

/// Solves `(H + λ·diag(H)) δ = −b` with a sparse Cholesky factorisation (the symbolic part is
/// computed once per optimisation: the structure does not change). `Ok(None)` when the damped
/// matrix is not positive definite (more damping may help).
fn solve(
    blocks: &Blocks,
    b: &DVector<f64>,
    lambda: f64,
    symbolic: &mut Option<SymbolicLlt<usize>>,
) -> Result<Option<DVector<f64>>, GraphError> {
    let dim = b.len();
    let mut triplets = Vec::with_capacity(blocks.len() * 36);
    for (&(bi, bj), h) in blocks {
        for c in 0..6 {
            for r in 0..6 {
                let (row, col) = (6 * bi + r, 6 * bj + c);
                if row > col {
                    continue;
                }
                let mut v = h[(r, c)];
                if row == col {
                    v += lambda * v.abs().max(1e-9);
                }
                triplets.push(Triplet::new(row, col, v));
            }
        }
    }
    let matrix = SparseColMat::<usize, f64>::try_new_from_triplets(dim, dim, &triplets)
        .map_err(|_| GraphError::Singular)?;
    if symbolic.is_none() {
        *symbolic = Some(
            SymbolicLlt::try_new(matrix.symbolic(), Side::Upper)
                .map_err(|_| GraphError::Singular)?,
        );
    }
    let Some(sym) = symbolic.clone() else {
        return Err(GraphError::Singular);
    };
    let Ok(llt) = Llt::try_new_with_symbolic(sym, matrix.as_ref(), Side::Upper) else {
        return Ok(None);
    };
    let mut rhs = faer::Mat::<f64>::from_fn(dim, 1, |i, _| -b[i]);
    llt.solve_in_place(rhs.as_mut());
    let step = DVector::from_fn(dim, |i, _| rhs[(i, 0)]);
    Ok(step.iter().all(|v| v.is_finite()).then_some(step))
}

#[cfg(test)]
mod tests {
    use super::super::edge::{information_of, isotropic_covariance};
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    const SIGMA_M: f64 = 0.02;
    const SIGMA_RAD: f64 = 0.01;

    /// A closed loop: `n` poses on a circle of 8 m, facing along it, with a gentle climb.
    fn truth(n: usize) -> Vec<Pose> {
        (0..n)
            .map(|k| {
                let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
                se3::exp(&Twist::new(
                    8.0 * a.sin(),
                    8.0 * (1.0 - a.cos()),
                    0.3 * a.sin(),
                    0.0,
                    0.0,
                    a,
                ))
            })
            .collect()
    }

    fn noisy(z: &Pose, rng: &mut ChaCha8Rng, scale: f64) -> Pose {
        let (t, r) = (
            Normal::new(0.0, SIGMA_M * scale).unwrap(),
            Normal::new(0.0, SIGMA_RAD * scale).unwrap(),
        );
        let d = Twist::new(
            t.sample(rng),
            t.sample(rng),
            t.sample(rng),
            r.sample(rng),
            r.sample(rng),
            r.sample(rng),
        );
        z * se3::exp(&d)
    }

    fn edge(from: usize, to: usize, z: Pose, kind: EdgeKind) -> Edge {
        Edge {
            from,
            to,
            from_from_to: z,
            information: information_of(&isotropic_covariance(SIGMA_M, SIGMA_RAD)).unwrap(),
            kind,
            active: true,
        }
    }

    /// The odometry-only graph of `truth` (the estimate integrated from noisy odometry), and
    /// loop edges between the last few and the first few nodes.
    fn loop_graph(truth: &[Pose], seed: u64, noise: f64) -> PoseGraph {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut graph = PoseGraph::new();
        graph.add_node(truth[0]).unwrap();
        // The initial estimate integrates the measurements with a yaw bias of 0.6° a step
        // (35° round the loop): the optimiser starts far from the truth.
        let bias = se3::exp(&Twist::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.01));
        for k in 1..truth.len() {
            let z = noisy(&(truth[k - 1].inverse() * truth[k]), &mut rng, noise);
            let guess = graph.poses()[k - 1] * z * bias;
            graph
                .add_node_with_edge(guess, Some(edge(k - 1, k, z, EdgeKind::Odometry)))
                .unwrap();
        }
        let n = truth.len();
        for (a, b) in [(0, n - 1), (1, n - 2), (0, n - 3)] {
            let z = noisy(&(truth[a].inverse() * truth[b]), &mut rng, noise);
            graph.add_edge(edge(a, b, z, EdgeKind::Loop)).unwrap();
        }
        graph
    }

    fn max_error_m(graph: &PoseGraph, truth: &[Pose]) -> f64 {
        (graph.poses().iter().zip(truth))
            .map(|(p, t)| (p.translation.vector - t.translation.vector).norm())
            .fold(0.0, f64::max)
    }

    fn settings() -> OptimiseSettings {
        OptimiseSettings {
            max_iterations: 50,
            loop_kernel_scale: 3.0,
        }
    }

    #[test]
    fn exact_loop_graph_optimises_to_the_truth_from_a_drifted_start() {
        let truth = truth(60);
        let mut graph = loop_graph(&truth, 0, 0.0);
        let before = max_error_m(&graph, &truth);
        let report = graph.optimise(&settings()).unwrap();
        let after = max_error_m(&graph, &truth);
        assert!(before > 2.0, "the start is only {before:.3} m off");
        assert!(
            report.converged && after < 1e-6,
            "{before:.3} → {after:.2e} m, {report:?}"
        );
    }

    #[test]
    fn noisy_loop_graph_optimises_to_the_truth() {
        // σ 5 mm and 0.14° a step: the maximum-likelihood estimate itself is off by about a
        // decimetre half way round (rotation noise on an 8 m lever), and its cost is about the
        // degrees of freedom (6 × (edges − nodes + 1)) scaled by the noise it was drawn with.
        let truth = truth(60);
        for seed in 0..3 {
            let mut graph = loop_graph(&truth, seed, 0.25);
            let before = max_error_m(&graph, &truth);
            let report = graph.optimise(&settings()).unwrap();
            let after = max_error_m(&graph, &truth);
            graph.assert_well_formed();
            assert!(report.converged, "seed {seed}: {report:?}");
            assert!(
                after < 0.25 && after < 0.1 * before,
                "seed {seed}: {before:.3} → {after:.3} m"
            );
            let dof = 6.0 * (graph.edges().len() + 1 - graph.poses().len()) as f64;
            let per_dof = report.final_cost / dof;
            // The information is that of σ, the noise drawn with σ/4: χ²/dof ≈ 1/16.
            assert!(
                (0.02..0.2).contains(&per_dof),
                "seed {seed}: cost {:.3} for {dof} dof",
                report.final_cost
            );
        }
    }

    #[test]
    fn false_loop_between_identical_rooms_is_switched_off() {
        // Rooms 8 m apart look the same: a registration claims node 30 (half way round,
        // 16 m away) is where node 0 is. The true loops stay; the false one must not bend the
        // graph.
        let truth = truth(60);
        let mut reference = loop_graph(&truth, 7, 0.25);
        reference.optimise(&settings()).unwrap();
        let mut graph = loop_graph(&truth, 7, 0.25);
        let false_loop = graph
            .add_edge(edge(0, 30, Pose::identity(), EdgeKind::Loop))
            .unwrap();
        let (_, switched) = graph.optimise_switching(&settings(), 100.0).unwrap();
        let chi2: Vec<f64> = (0..graph.edges().len()).map(|i| graph.chi2(i)).collect();
        assert_eq!(switched, vec![false_loop], "χ² {chi2:?}");
        assert!(!graph.edges()[false_loop].active);
        let after = max_error_m(&graph, &truth);
        assert!(after < 0.25, "{after:.3} m");
        let moved = (graph.poses().iter().zip(reference.poses()))
            .map(|(a, b)| (a.translation.vector - b.translation.vector).norm())
            .fold(0.0, f64::max);
        assert!(
            moved < 1e-6,
            "the switched-off loop still moves the graph by {moved:.2e} m"
        );
    }

    #[test]
    fn cauchy_kernel_alone_keeps_a_false_loop_small() {
        let truth = truth(60);
        let mut graph = loop_graph(&truth, 3, 0.25);
        graph
            .add_edge(edge(0, 30, Pose::identity(), EdgeKind::Loop))
            .unwrap();
        graph.optimise(&settings()).unwrap();
        let after = max_error_m(&graph, &truth);
        // Unweighted, the false loop would pull the two nodes 16 m together.
        assert!(after < 1.0, "{after:.3} m");
    }

    #[test]
    fn bad_input_is_refused_and_leaves_the_graph_unchanged() {
        let truth = truth(10);
        let mut graph = loop_graph(&truth, 1, 0.25);
        let (nodes, edges) = (graph.poses().len(), graph.edges().len());
        let good = edge(0, 5, truth[5], EdgeKind::Loop);
        let mut nan_info = good;
        nan_info.information[(0, 0)] = f64::NAN;
        let mut indefinite = good;
        indefinite.information = -Matrix6::identity();
        let mut asymmetric = good;
        asymmetric.information[(0, 1)] = 5.0;
        let mut nan_pose = good;
        nan_pose.from_from_to.translation.vector.x = f64::NAN;
        for (bad, want) in [
            (nan_info, GraphError::BadInformation),
            (indefinite, GraphError::BadInformation),
            (asymmetric, GraphError::BadInformation),
            (nan_pose, GraphError::NonFinite),
            (
                edge(3, 3, truth[0], EdgeKind::Loop),
                GraphError::BadNodes {
                    from: 3,
                    to: 3,
                    nodes,
                },
            ),
            (
                edge(0, 99, truth[0], EdgeKind::Loop),
                GraphError::BadNodes {
                    from: 0,
                    to: 99,
                    nodes,
                },
            ),
        ] {
            assert_eq!(graph.add_edge(bad), Err(want));
        }
        let mut bad_node = truth[1];
        bad_node.rotation = nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
            f64::NAN,
            0.0,
            0.0,
            0.0,
        ));
        assert_eq!(graph.add_node(bad_node), Err(GraphError::NonFinite));
        assert_eq!(
            graph.add_node_with_edge(truth[1], Some(nan_info)),
            Err(GraphError::BadInformation)
        );
        assert_eq!((graph.poses().len(), graph.edges().len()), (nodes, edges));
        graph.assert_well_formed();
        assert!(graph.optimise(&settings()).unwrap().converged);
    }

    #[test]
    fn an_unconstrained_node_is_an_error_not_a_panic() {
        let mut graph = PoseGraph::new();
        graph.add_node(Pose::identity()).unwrap();
        // Node 1 has no edge: the damped system is still solvable (damping), but the step is
        // zero; the optimiser must neither panic nor move it.
        graph.add_node(Pose::translation(1.0, 0.0, 0.0)).unwrap();
        let before = graph.poses().to_vec();
        let result = graph.optimise(&settings());
        assert!(
            result.is_ok() || result == Err(GraphError::Singular),
            "{result:?}"
        );
        assert_eq!(
            graph.poses(),
            &before[..],
            "an unconstrained node must not move"
        );
    }
}
