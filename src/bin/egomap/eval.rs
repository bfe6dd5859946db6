//! `egomap eval`: ATE, RPE and drift of a trajectory against ground truth.

use std::path::PathBuf;

use anyhow::Context;
use egomap::app::evaluate::{EvalOptions, Evaluation, evaluate};

#[derive(clap::Args)]
pub struct EvalArgs {
    /// The estimated trajectory.
    est: PathBuf,
    /// The ground truth.
    gt: PathBuf,
    /// Format of the estimate: kitti, tum or balm (default: detected from the content).
    #[arg(long, value_enum)]
    est_format: Option<crate::choices::PoseFormatArg>,
    /// Format of the ground truth: kitti, tum or balm (default: detected from the content).
    #[arg(long, value_enum)]
    gt_format: Option<crate::choices::PoseFormatArg>,
    /// A KITTI `times.txt` giving the ground-truth poses their times.
    #[arg(long)]
    gt_times: Option<PathBuf>,
    /// Turn KITTI cam0 ground truth into velodyne poses (`P_i · Tr`): a `calib.txt`, or `00`
    /// for sequence 00's calibration.
    #[arg(long)]
    kitti_calib: Option<String>,
    /// Largest time difference (s) for pairing poses by time.
    #[arg(long, default_value_t = 0.02)]
    max_dt: f64,
    /// Write the metrics as JSON (the `metrics.json` ground-truth keys).
    #[arg(long)]
    json: Option<PathBuf>,
    /// Draw `trajectory.png` here.
    #[arg(long)]
    png: Option<PathBuf>,
}

/// `egomap eval`.
pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let options = EvalOptions {
        est: (args.est.clone(), args.est_format.map(Into::into)),
        gt: (args.gt.clone(), args.gt_format.map(Into::into)),
        gt_times: args.gt_times.clone(),
        kitti_calib: args.kitti_calib.clone(),
        max_dt_secs: args.max_dt,
        png: args.png.clone(),
    };
    let evaluation = evaluate(&options)?;
    print_accuracy(&evaluation);
    if let Some(out) = &args.json {
        std::fs::write(
            out,
            serde_json::to_string_pretty(&evaluation.accuracy)? + "\n",
        )
        .with_context(|| format!("cannot write {}", out.display()))?;
    }
    Ok(())
}

fn print_accuracy(e: &Evaluation) {
    let (a, est, gt) = (&e.accuracy, e.estimated, e.ground_truth);
    let value =
        |v: Option<f64>, unit: &str| v.map_or("n/a".to_string(), |v| format!("{v:.4} {unit}"));
    println!(
        "matched poses      {} (of {est} estimated, {gt} ground truth)",
        a.matched_poses
    );
    println!("ATE RMSE           {}", value(a.ate_rmse_m, "m"));
    println!(
        "RPE per step       trans median {}, rmse {}, max {}",
        value(a.rpe_trans_median_m, "m"),
        value(a.rpe_trans_rmse_m, "m"),
        value(a.rpe_trans_max_m, "m")
    );
    println!(
        "                   rot median {}, rmse {}",
        value(a.rpe_rot_median_deg, "deg"),
        value(a.rpe_rot_rmse_deg, "deg")
    );
    match (a.drift_percent, a.drift_rot_deg_per_100m) {
        (Some(t), Some(r)) => println!("KITTI drift        {t:.3} %, {r:.4} deg/100 m"),
        _ => println!("KITTI drift        n/a (path shorter than 100 m)"),
    }
}
