//! The progress of a sweep: a bar with the ETA on a terminal, and on a batch system (stderr
//! not a terminal: a Slurm log, a pipe) a line every tenth of the runs or every minute, so a
//! shard's log shows how far it is and when it will end.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Longest gap between two progress lines in a log.
const LOG_EVERY: Duration = Duration::from_secs(60);

/// Progress of `len` runs, of which some were done before this process started.
pub struct SweepProgress {
    bar: ProgressBar,
    /// Without a terminal: (start, runs done at the start, last line's time and count).
    log: Option<Mutex<(Instant, u64, Instant, u64)>>,
    label: String,
}

impl SweepProgress {
    /// Progress of `len` runs of which `done` are finished; `label` (the shard, or empty) in its
    /// lines.
    pub fn new(len: usize, done: usize, label: String) -> Self {
        let bar = ProgressBar::new(len as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:40}] {pos}/{len} runs ({eta} left) {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        bar.set_message(label.clone());
        bar.set_position(done as u64);
        bar.reset_eta();
        let now = Instant::now();
        let log = (!std::io::stderr().is_terminal())
            .then(|| Mutex::new((now, done as u64, now, done as u64)));
        Self { bar, log, label }
    }

    /// One more run finished.
    pub fn inc(&self) {
        self.bar.inc(1);
        let Some(log) = &self.log else { return };
        let mut state = log.lock().expect("no worker panicked");
        let (start, first, last_time, last_count) = *state;
        let (pos, len) = (self.bar.position(), self.bar.length().unwrap_or(0));
        let tenth = (len / 10).max(1);
        if pos < len && pos - last_count < tenth && last_time.elapsed() < LOG_EVERY {
            return;
        }
        let elapsed = start.elapsed();
        let rate = (pos - first) as f64 / elapsed.as_secs_f64().max(1e-9);
        let eta = (len - pos) as f64 / rate.max(1e-9);
        eprintln!(
            "sweep{}{}: {pos}/{len} runs ({:.0}%), {} elapsed, about {} left",
            if self.label.is_empty() { "" } else { " " },
            self.label,
            100.0 * pos as f64 / len.max(1) as f64,
            minutes(elapsed.as_secs_f64()),
            minutes(eta),
        );
        *state = (start, first, Instant::now(), pos);
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// `1h02m`, `3m05s` or `12s`.
fn minutes(seconds: f64) -> String {
    let s = seconds.round() as u64;
    match s {
        0..60 => format!("{s}s"),
        60..3600 => format!("{}m{:02}s", s / 60, s % 60),
        _ => format!("{}h{:02}m", s / 3600, s / 60 % 60),
    }
}
