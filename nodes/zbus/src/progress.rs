//! A progress bar for runs: simulated time, steps per second and the multiple of real
//! time. Drawn on stderr only when it is a terminal (indicatif hides it otherwise), so
//! logs and CI output stay clean.

use indicatif::{ProgressBar, ProgressStyle};
use std::time::Instant;

/// The progress of one run of `last_step` steps of `dt_s`.
#[derive(Debug)]
pub struct RunProgress {
    bar: ProgressBar,
    dt_s: f64,
    t0: Instant,
}

impl RunProgress {
    pub fn new(last_step: u64, dt_s: f64) -> Self {
        let bar = ProgressBar::new(last_step);
        let style = ProgressStyle::with_template("{bar:30} {pos}/{len} steps  {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar());
        bar.set_style(style);
        Self {
            bar,
            dt_s,
            t0: Instant::now(),
        }
    }

    /// Every participant has reached `step`.
    pub fn set(&self, step: u64) {
        if self.bar.is_hidden() {
            return;
        }
        let wall = self.t0.elapsed().as_secs_f64().max(1e-9);
        let sim = step as f64 * self.dt_s;
        self.bar.set_position(step);
        self.bar.set_message(format!(
            "t = {sim:.3} s  {:.0} steps/s  {:.2}x real time",
            step as f64 / wall,
            sim / wall
        ));
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
