//! The allocentric layer (DESIGN.md §10): keyframes of the local map become nodes of a pose
//! graph on SE(3); edges come from the egocentric odometry between consecutive keyframes and
//! from loop closures registered keyframe-to-keyframe with the same surfel metric as
//! scan-to-map registration, verified and robustified; the graph is optimised on demand with
//! Levenberg–Marquardt over a sparse Cholesky factorisation (`faer`), and the egocentric
//! trajectory is corrected by it.
//!
//! - [`Keyframe`]: the finer levels' recent points around a pose, f32 in the keyframe frame;
//!   memory bounded by `slam.max_points_total` (the fullest keyframe is thinned, one thinned
//!   too far keeps only its pose).
//! - [`edge`]: error, Jacobians and covariance algebra of a relative-pose edge.
//! - [`PoseGraph`]: nodes, edges, the optimiser.
//! - [`loops`]: keyframe-to-keyframe registration and the checks of a loop closure.
//! - [`quality`]: mean map entropy and mean plane variance of the fused global map.
//! - [`Slam`]: the object a runner (or a thread of the server) feeds keyframes and asks to
//!   close loops and optimise.
//!
//! The egocentric map is left as it is when a loop closes: its frame (and every query answer)
//! stays the odometry frame, continuous; the optimised trajectory is an extra output.

mod allocentric;
mod config;
pub mod edge;
mod graph;
mod keyframe;
pub mod loops;
pub mod quality;

pub use allocentric::{LoopAttempt, Slam, SlamError, SlamStats};
pub use config::SlamConfig;
pub use edge::{Edge, EdgeKind};
pub use graph::{GraphError, OptimiseReport, OptimiseSettings, PoseGraph};
pub use keyframe::{Keyframe, KeyframeCopy, KeyframeError};
pub use quality::{MapQuality, map_quality};
