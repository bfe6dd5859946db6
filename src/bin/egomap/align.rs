//! `egomap align`: registers one cloud against another (surfel registration from a guess, or
//! global alignment with `--global`) and prints the transform.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

use crate::common::load_config;
use egomap::Config;
use egomap::io::frames::read_frame;
use egomap::math::Pose;
use nalgebra::{Matrix4, Rotation3, Translation3, Vector3};

/// Arguments of `egomap align`.
#[derive(clap::Args)]
pub struct AlignArgs {
    /// The cloud to move (.pcd / .bin).
    source: PathBuf,
    /// The cloud to align to.
    target: PathBuf,
    /// Initial T_target_source: 16 (or 12, row-major 3×4) numbers.
    #[arg(long)]
    init: Option<PathBuf>,
    /// No initial guess: FPFH features, RANSAC, then the normal refinement, verified
    /// (`[registration.global]`).
    #[arg(long, conflicts_with = "init")]
    global: bool,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Configuration file.
    #[arg(long)]
    config: Option<PathBuf>,
}

fn read_points(path: &Path) -> anyhow::Result<Vec<Vector3<f64>>> {
    let cloud = read_frame(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(cloud
        .positions
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .map(|p| p.cast())
        .collect())
}

fn read_matrix(path: &Path) -> anyhow::Result<Pose> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: Vec<f64> = text
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|s| !s.is_empty())
        .map(str::parse)
        .collect::<Result<_, _>>()
        .with_context(|| format!("{}: not a list of numbers", path.display()))?;
    if v.len() != 16 && v.len() != 12 {
        bail!(
            "{}: expected 16 or 12 numbers, found {}",
            path.display(),
            v.len()
        );
    }
    let mut m = Matrix4::identity();
    for (k, x) in v.iter().take(12).enumerate() {
        m[(k / 4, k % 4)] = *x;
    }
    let r = Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
    Ok(Pose::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        r.into(),
    ))
}

/// `egomap align`.
pub fn align(args: AlignArgs) -> anyhow::Result<()> {
    let config = load_config(args.config.as_deref())?;
    let source = read_points(&args.source)?;
    let target = read_points(&args.target)?;
    if args.global {
        return align_global(&source, &target, &config, args.json);
    }
    let init = match &args.init {
        Some(p) => read_matrix(p)?,
        None => Pose::identity(),
    };
    let a = egomap::registration::align(&source, &target, &init, &config.map, &config.registration);
    let rows = matrix_rows(&a.target_from_source);
    let time_ms = (a.target_secs + a.register_secs) * 1e3;
    if args.json {
        let doc = serde_json::json!({
            "T_target_source": rows,
            "termination": a.result.termination.name(),
            "iterations": a.result.iterations,
            "time_ms": time_ms,
            "target_ms": a.target_secs * 1e3,
            "register_ms": a.register_secs * 1e3,
            "inliers": a.result.inliers,
            "candidates": a.result.candidates,
            "residual": a.result.residual,
            "condition": a.result.condition,
            "neighbourhoods": a.result.neighbourhoods.name(),
        });
        println!("{doc}");
    } else {
        print_matrix(&rows);
        println!(
            "termination {}  iterations {}  time {time_ms:.1} ms (target {:.1} ms, register {:.1} ms)  \
             neighbourhoods {}",
            a.result.termination.name(),
            a.result.iterations,
            a.target_secs * 1e3,
            a.register_secs * 1e3,
            a.result.neighbourhoods.name()
        );
    }
    Ok(())
}

fn matrix_rows(pose: &Pose) -> Vec<[f64; 4]> {
    let m = pose.to_homogeneous();
    (0..4)
        .map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)], m[(i, 3)]])
        .collect()
}

fn print_matrix(rows: &[[f64; 4]]) {
    println!("T_target_source (p_target = T · p_source):");
    for r in rows {
        println!(
            "  {:>12.6} {:>12.6} {:>12.6} {:>12.6}",
            r[0], r[1], r[2], r[3]
        );
    }
}

/// `egomap align --global`.
fn align_global(
    source: &[Vector3<f64>],
    target: &[Vector3<f64>],
    config: &Config,
    json: bool,
) -> anyhow::Result<()> {
    let Some(a) =
        egomap::registration::align_pair_global(source, target, &config.map, &config.registration)
    else {
        bail!("global registration found no hypothesis (too few keypoints or correspondences)");
    };
    let rows = matrix_rows(&a.target_from_source);
    let time_ms = a.secs * 1e3;
    let inlier_fraction = a.verification.inlier_fraction();
    if json {
        let doc = serde_json::json!({
            "T_target_source": rows,
            "termination": a.result.termination.name(),
            "iterations": a.result.iterations,
            "time_ms": time_ms,
            "inlier_fraction": inlier_fraction,
            "ransac_inliers": a.ransac_inliers,
            "correspondences": a.correspondences,
            "keypoints": [a.keypoints.0, a.keypoints.1],
            "voxel_m": a.voxel_m,
            "residual": a.result.residual,
        });
        println!("{doc}");
    } else {
        print_matrix(&rows);
        println!(
            "termination {}  iterations {}  time {time_ms:.1} ms  verified {:.2} of the points on \
             the target's surfels  RANSAC {} of {} correspondences  keypoints {} / {} ({:.2} m voxel)",
            a.result.termination.name(),
            a.result.iterations,
            inlier_fraction,
            a.ransac_inliers,
            a.correspondences,
            a.keypoints.0,
            a.keypoints.1,
            a.voxel_m
        );
    }
    Ok(())
}
