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

/// The `p2x` binary of this build, for the multi-process tests: next to
/// the test executable's `deps/` folder (where `cargo test --workspace`
/// puts it, `p2x-cli` having tests of its own), or `$P2X_BIN`.
///
/// Panics with how to build it when it is missing.
pub fn p2x_bin() -> PathBuf {
    if let Some(bin) = std::env::var_os("P2X_BIN") {
        return PathBuf::from(bin);
    }
    let exe = std::env::current_exe().unwrap_or_default();
    let profile_dir = exe.parent().and_then(|deps| deps.parent()).map(PathBuf::from).unwrap_or_default();
    let bin = profile_dir.join(format!("p2x{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.is_file(),
        "{} is missing: run the tests with `cargo test --workspace` (it builds the p2x binary), or set P2X_BIN",
        bin.display()
    );
    bin
}

/// A `p2x` command.
pub fn p2x() -> std::process::Command {
    std::process::Command::new(p2x_bin())
}

/// A dev scene of `p2explore_kth/cluttered` by name (read in place).
pub fn kth_scene(name: &str) -> PathBuf {
    let path = shared_data().join(format!("p2explore_kth/cluttered/{name}.png"));
    #[allow(clippy::expect_used)]
    path.canonicalize().expect("the dev scenes live in ../shared/data")
}

/// Child processes killed when the test ends, however it ends.
pub struct Procs(pub Vec<std::process::Child>);

impl Drop for Procs {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Wait for `child` to exit; panics after `limit`.
pub fn wait(child: &mut std::process::Child, limit: std::time::Duration) -> std::process::ExitStatus {
    let t0 = std::time::Instant::now();
    loop {
        #[allow(clippy::expect_used)]
        if let Some(s) = child.try_wait().expect("waiting for a child process") {
            return s;
        }
        assert!(t0.elapsed() < limit, "process {} still running after {limit:?}", child.id());
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// Debian's headless Chromium, or `$P2X_CHROMIUM`; panics with how to get it.
pub fn chromium() -> PathBuf {
    let exe = std::env::var_os("P2X_CHROMIUM").map(PathBuf::from).unwrap_or_else(|| "/usr/bin/chromium".into());
    assert!(
        exe.is_file(),
        "{} is missing: install Debian's chromium (`apt-get install chromium`, as scripts/test.sh does) or set P2X_CHROMIUM",
        exe.display()
    );
    exe
}

/// A headless-Chromium screenshot of `url` in a `window` (width, height)
/// after `budget_ms` of the page's (virtual) time; panics when it fails.
pub fn screenshot(url: &str, out: &std::path::Path, profile: &std::path::Path, window: (u32, u32), budget_ms: u32) {
    #[allow(clippy::expect_used)]
    let status = std::process::Command::new(chromium())
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
        ])
        .arg(format!("--window-size={},{}", window.0, window.1))
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--virtual-time-budget={budget_ms}"))
        .arg(format!("--screenshot={}", out.display()))
        .arg(url)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .expect("starting chromium");
    assert!(status.success() && out.is_file(), "chromium failed ({status}) on {url}");
}
