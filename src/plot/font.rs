//! Finding and registering one TrueType font for plotters' `ab_glyph` backend.

use plotters::style::{FontStyle, register_font};
use std::sync::OnceLock;

/// The family name the font is registered under.
pub(super) const FAMILY: &str = "egomap-sans";
/// A family never registered: text drawn with it fails.
pub(super) const NO_FONT: &str = "egomap-no-font";

/// Where fonts are looked for, in order, after `EGOMAP_FONT`.
const CANDIDATES: [&str; 6] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/noto/NotoSans-Regular.ttf",
    "/System/Library/Fonts/Supplemental/Arial.ttf",
];

/// `true` when a font was found and registered (looked for once per process;
/// `EGOMAP_FONT=none` turns text off).
pub fn labels_available() -> bool {
    static FOUND: OnceLock<bool> = OnceLock::new();
    *FOUND.get_or_init(register_first_font)
}

fn register_first_font() -> bool {
    let from_env = std::env::var_os("EGOMAP_FONT").map(std::path::PathBuf::from);
    if from_env.as_deref() == Some(std::path::Path::new("none")) {
        return false;
    }
    let paths = from_env
        .into_iter()
        .chain(CANDIDATES.iter().map(std::path::PathBuf::from));
    for path in paths {
        let Ok(bytes) = std::fs::read(&path) else {
            continue;
        };
        // Registered once per process, so leaking the bytes is bounded (one font file).
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        if register_font(FAMILY, FontStyle::Normal, bytes).is_ok() {
            return true;
        }
    }
    false
}
