//! A terminal progress bar on stderr (plain lines when stderr is not a terminal).

use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::time::Instant;

/// Counts finished items of a known total and redraws a bar.
pub struct ProgressBar {
    total: usize,
    label: String,
    state: Mutex<(usize, Instant)>,
    started: Instant,
    tty: bool,
}

impl ProgressBar {
    /// A bar for `total` items.
    pub fn new(label: &str, total: usize) -> Self {
        let now = Instant::now();
        Self {
            total,
            label: label.to_string(),
            state: Mutex::new((0, now)),
            started: now,
            tty: std::io::stderr().is_terminal(),
        }
    }

    /// Mark one item done, with a short note (e.g. what finished).
    pub fn inc(&self, note: &str) {
        let Ok(mut st) = self.state.lock() else { return };
        st.0 += 1;
        let done = st.0;
        let elapsed = self.started.elapsed().as_secs_f64();
        let eta = if done > 0 { elapsed / done as f64 * (self.total - done.min(self.total)) as f64 } else { 0.0 };
        let width = 30;
        let filled = (done * width).checked_div(self.total).unwrap_or(width);
        let bar: String = (0..width).map(|i| if i < filled { '#' } else { '.' }).collect();
        let line = format!(
            "{} [{bar}] {done}/{} elapsed {} eta {}  {note}",
            self.label,
            self.total,
            fmt_duration(elapsed),
            fmt_duration(eta)
        );
        let mut err = std::io::stderr().lock();
        if self.tty {
            let _ = write!(err, "\r\x1b[2K{line}");
            if done >= self.total {
                let _ = writeln!(err);
            }
        } else if done >= self.total || st.1.elapsed().as_secs_f64() > 5.0 || done == 1 {
            st.1 = Instant::now();
            let _ = writeln!(err, "{line}");
        }
    }
}

/// `1h02m03s` / `4m05s` / `6s`.
pub fn fmt_duration(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match (s / 3600, (s / 60) % 60, s % 60) {
        (0, 0, sec) => format!("{sec}s"),
        (0, m, sec) => format!("{m}m{sec:02}s"),
        (h, m, sec) => format!("{h}h{m:02}m{sec:02}s"),
    }
}
