//! Shared helpers for p2x's end-to-end tests.

use std::path::PathBuf;

/// The shared data folder (`../shared/data` next to the repository root).
///
/// Tests read real files in place; they are never copied into the repo.
pub fn shared_data() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data")
}

/// A fresh, empty temporary folder unique to this process and `name`.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("p2x-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    #[allow(clippy::expect_used)]
    std::fs::create_dir_all(&dir).expect("create temp dir");
    dir
}
