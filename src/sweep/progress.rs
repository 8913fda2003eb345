//! Progress of a sweep: an indicatif bar with runs done, runs/s, trials/s and ETA on a
//! terminal; one summary line at the end otherwise.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};

pub(crate) struct Progress {
    bar: Option<ProgressBar>,
    enabled: bool,
    runs: AtomicU64,
    trials: AtomicU64,
    start: std::time::Instant,
}

impl Progress {
    pub(crate) fn new(total_runs: u64, enabled: bool) -> Self {
        let bar = (enabled && std::io::stderr().is_terminal()).then(|| {
            let b = ProgressBar::with_draw_target(Some(total_runs), ProgressDrawTarget::stderr());
            b.set_style(
                ProgressStyle::with_template("{bar:30} {pos}/{len} runs  {per_sec}  {msg}  ETA {eta}")
                    .expect("valid template")
                    .progress_chars("=> "),
            );
            b
        });
        Self { bar, enabled, runs: AtomicU64::new(0), trials: AtomicU64::new(0), start: std::time::Instant::now() }
    }

    pub(crate) fn run_done(&self, trials: u64) {
        let n = self.runs.fetch_add(1, Ordering::Relaxed) + 1;
        let t = self.trials.fetch_add(trials, Ordering::Relaxed) + trials;
        if let Some(b) = &self.bar {
            b.inc(1);
            if n.is_multiple_of(16) {
                let s = self.start.elapsed().as_secs_f64().max(1e-9);
                b.set_message(format!("{:.3e} trials/s", t as f64 / s));
            }
        }
    }

    pub(crate) fn finish(&self, seconds: f64) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
        if self.enabled {
            let (n, t) = (self.runs.load(Ordering::Relaxed), self.trials.load(Ordering::Relaxed));
            let s = seconds.max(1e-9);
            eprintln!(
                "{n} runs, {t} trials in {seconds:.3} s ({:.1} runs/s, {:.3e} trials/s)",
                n as f64 / s,
                t as f64 / s
            );
        }
    }
}
