//! Helpers shared by the integration tests.

use std::path::PathBuf;

/// The shared real-data folder (`EGOMAP_TEST_DATA`, default `../shared/data` next to the
/// repository), or `None` with a printed notice when it is absent, so a fresh clone passes.
/// `.ci/run` sets the variable and fails when the folder is missing, so in CI these always run.
pub fn test_data(subdir: &str) -> Option<PathBuf> {
    let root = std::env::var_os("EGOMAP_TEST_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data")));
    let dir = root.join(subdir);
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "SKIPPED: test data {} not found (set EGOMAP_TEST_DATA)",
            dir.display()
        );
        None
    }
}
