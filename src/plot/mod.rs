//! Pictures of a run: `trajectory.png` (estimate against ground truth, top view, height and
//! error over time), `map.png` (occupied cells from above, height-coloured, with the path) and
//! `map_global.png` (the global map of `--slam` the same way, optimised and egocentric paths);
//! small multiples of curves ([`panels_png`]) for experiments.
//!
//! Text needs a TrueType font, found at run time (`EGOMAP_FONT`, else DejaVu, Liberation or
//! Noto in the usual system folders; `EGOMAP_FONT=none` for none). Without one the pictures
//! are drawn without any text.

mod axes;
mod colour;
mod curves;
mod font;
mod map;
mod trajectory;

pub use colour::turbo;
pub use curves::{Curve, Panel, SharedAxes, panels_png};
pub use font::labels_available;
pub use map::{
    EGOCENTRIC_PATH, MapCell, global_map_png, global_map_png_with, map_png, map_png_with,
};
pub use trajectory::{trajectory_png, trajectory_png_with};

use std::path::{Path, PathBuf};

/// Why a picture could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Nothing to draw (no poses, or no cells and no trajectory).
    #[error("{path}: nothing to draw ({what})")]
    Empty {
        /// The picture's path.
        path: PathBuf,
        /// What was missing.
        what: &'static str,
    },
    /// The drawing backend failed (file not writable, font problem, ...).
    #[error("cannot draw {path}: {reason}")]
    Draw {
        /// The picture's path.
        path: PathBuf,
        /// The backend's message.
        reason: String,
    },
}

/// How a picture is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlotOptions {
    /// Draw titles, axis labels and numbers (only when a font was found).
    pub labels: bool,
    /// Picture size in pixels (width, height).
    pub size: (u32, u32),
}

impl PlotOptions {
    /// Labels when a font is available, at the given size.
    pub fn sized(width: u32, height: u32) -> Self {
        Self {
            labels: labels_available(),
            size: (width, height),
        }
    }

    /// The font family to use: the registered one, or a name never registered, so that any
    /// text drawn by mistake in label-less mode fails loudly instead of silently.
    fn family(&self) -> &'static str {
        if self.labels && labels_available() {
            font::FAMILY
        } else {
            font::NO_FONT
        }
    }

    fn text(&self) -> bool {
        self.labels && labels_available()
    }
}

fn draw_error<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

/// A range `[lo, hi]` of `values` widened by `pad` of its span (at least `min_span`).
fn padded_range(values: impl Iterator<Item = f64>, pad: f64, min_span: f64) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        return (0.0, 1.0);
    }
    let mid = 0.5 * (lo + hi);
    let half = (0.5 * (hi - lo) * (1.0 + 2.0 * pad)).max(0.5 * min_span);
    (mid - half, mid + half)
}

/// Ranges for x and y with equal metres per pixel on a `w × h` pixel plot.
fn equal_aspect(x: (f64, f64), y: (f64, f64), w: u32, h: u32) -> ((f64, f64), (f64, f64)) {
    let scale = ((x.1 - x.0) / w as f64).max((y.1 - y.0) / h as f64);
    let grow = |(lo, hi): (f64, f64), px: u32| {
        let mid = 0.5 * (lo + hi);
        let half = 0.5 * scale * px as f64;
        (mid - half, mid + half)
    };
    (grow(x, w), grow(y, h))
}
