//! Early stop on a certain divergence (`[run.stop_on_divergence]`).
//!
//! ```toml
//! [run.stop_on_divergence]
//! channel = "/wing/sensors:modal_q[0]"   # a numeric field of a recorded channel
//! window_s = 40.0          # identification window (the latest window_s of the run)
//! every_s = 10.0           # identify every every_s of simulated time (default window_s / 4)
//! damping_below = 0.0      # a mode with a damping ratio below this diverges (default 0)
//! growth_factor = 2.0      # ... once its amplitude grew by more than this over the window (default 2)
//! ```
//!
//! The recorder watches: it holds every step's boundary value in step order, so the
//! decision is a function of the recorded values alone and falls at the same step on
//! every run, distributed or in-process. Every `every_s` (once a whole window is
//! recorded) the window's samples (decimated to at most [`MAX_SAMPLES`]) are fitted
//! with the matrix pencil of the `ident` crate (automatic model order), and the
//! dominant mode taken: the one with the largest amplitude at the window's end. The run
//! is diverging when that mode's damping ratio is below `damping_below`, the mode's
//! amplitude grows by more than `growth_factor` over the window (`exp(Re(s) window_s)`),
//! and the signal itself agrees: its largest magnitude in the last quarter of the
//! window is more than `growth_factor^(1/2)` times that of the first quarter (a
//! fit's artefact on a decaying signal cannot stop a run).
//!
//! On divergence at step k the recording keeps steps `0..=k` whole (nothing after),
//! `asesim.end` says `status = "diverged"` with the mode, and the log says why; the
//! coordinator ends the other processes (see `zbus`).

use lockstep::scenario::StopOnDivergence;

/// At most this many samples enter one fit (the window is decimated evenly).
pub const MAX_SAMPLES: usize = 400;

/// A divergence found.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    /// The last step of the window (the last step recorded).
    pub step: u64,
    pub t_s: f64,
    pub freq_hz: f64,
    pub damping_ratio: f64,
    /// Growth of the mode's amplitude over the window.
    pub growth: f64,
    /// One line for the log and the metadata.
    pub text: String,
}

/// Watches one field of one recorded channel.
#[derive(Debug, Clone)]
pub struct Watcher {
    cfg: StopOnDivergence,
    /// Recorder channel index and field name.
    pub channel: usize,
    pub field: String,
    t0_s: f64,
    dt_s: f64,
    window: usize,
    every: u64,
    samples: std::collections::VecDeque<f64>,
    since: u64,
}

impl Watcher {
    /// A watcher of `cfg.channel` among the recorded `topics` (channel order).
    pub fn new(
        cfg: &StopOnDivergence,
        topics: &[String],
        t0_s: f64,
        dt_s: f64,
    ) -> Result<Self, String> {
        let (topic, field) = cfg.channel.split_once(':').ok_or_else(|| {
            format!(
                "run.stop_on_divergence.channel: '{}' is not /node/port:field",
                cfg.channel
            )
        })?;
        let topic = if topic.starts_with('/') {
            topic.to_owned()
        } else {
            format!("/{topic}")
        };
        let channel = topics.iter().position(|t| *t == topic).ok_or_else(|| {
            format!(
                "run.stop_on_divergence.channel: no recorded channel {topic}; channels: {}",
                topics.join(", ")
            )
        })?;
        let window = (cfg.window_s / dt_s).round().max(1.0) as usize + 1;
        let every = (cfg.every_s.unwrap_or(0.25 * cfg.window_s) / dt_s)
            .round()
            .max(1.0) as u64;
        Ok(Self {
            cfg: cfg.clone(),
            channel,
            field: field.to_owned(),
            t0_s,
            dt_s,
            window,
            every,
            samples: std::collections::VecDeque::with_capacity(window + 1),
            since: 0,
        })
    }

    /// Takes the boundary value of step `step` (the channel's JSON); returns a
    /// verdict when the run is certainly diverging. An error when the field is not
    /// in the message.
    pub fn push(&mut self, step: u64, json: &[u8]) -> Result<Option<Verdict>, String> {
        let v: serde_json::Value = serde_json::from_slice(json)
            .map_err(|e| format!("run.stop_on_divergence: step {step}: {e}"))?;
        let mut flat = Vec::new();
        msgs::flatten_numbers("", &v, &mut flat);
        let Some(&(_, x)) = flat.iter().find(|(k, _)| *k == self.field) else {
            let names: Vec<_> = flat.iter().map(|(k, _)| k.as_str()).collect();
            return Err(format!(
                "run.stop_on_divergence.channel: the channel has no numeric field '{}'; fields: {}",
                self.field,
                names.join(", ")
            ));
        };
        self.samples.push_back(x);
        if self.samples.len() > self.window {
            self.samples.pop_front();
        }
        self.since += 1;
        let t_s = lockstep::scenario::stage_time(self.t0_s, self.dt_s, step, 0.0);
        // A non-finite value is a divergence beyond doubt.
        if !x.is_finite() {
            return Ok(Some(Verdict {
                step,
                t_s,
                freq_hz: f64::NAN,
                damping_ratio: f64::NAN,
                growth: f64::INFINITY,
                text: format!(
                    "{} became non-finite at t = {t_s} s (step {step})",
                    self.cfg.channel
                ),
            }));
        }
        if self.samples.len() < self.window || self.since < self.every {
            return Ok(None);
        }
        self.since = 0;
        Ok(self.check(step, t_s))
    }

    fn check(&self, step: u64, t_s: f64) -> Option<Verdict> {
        let n = self.samples.len();
        let stride = n.div_ceil(MAX_SAMPLES).max(1);
        let y: Vec<f64> = self.samples.iter().step_by(stride).copied().collect();
        let dt = self.dt_s * stride as f64;
        let span = dt * (y.len() - 1) as f64;
        let modes = ident::identify(&y, dt, &ident::Options::default()).ok()?;
        let end_amplitude = |m: &ident::Mode| m.amplitude * (m.growth_rate_1_s * span).exp();
        let m = modes
            .iter()
            .max_by(|a, b| end_amplitude(a).total_cmp(&end_amplitude(b)))?;
        let growth = (m.growth_rate_1_s * span).exp();
        let q = y.len() / 4;
        let peak = |s: &[f64]| s.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        let (first, last) = (peak(&y[..q.max(1)]), peak(&y[y.len() - q.max(1)..]));
        let signal_grew = last > self.cfg.growth_factor.sqrt() * first;
        if m.damping_ratio < self.cfg.damping_below
            && growth > self.cfg.growth_factor
            && signal_grew
        {
            Some(Verdict {
                step,
                t_s,
                freq_hz: m.damped_freq_hz,
                damping_ratio: m.damping_ratio,
                growth,
                text: format!(
                    "{} diverges at t = {t_s} s (step {step}): mode {:.6} Hz, damping ratio {:.5} (below {}), amplitude x{:.3} over the last {} s (more than {})",
                    self.cfg.channel,
                    m.damped_freq_hz,
                    m.damping_ratio,
                    self.cfg.damping_below,
                    growth,
                    span,
                    self.cfg.growth_factor
                ),
            })
        } else {
            None
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;

    fn cfg() -> StopOnDivergence {
        StopOnDivergence {
            channel: "/s/out:y".into(),
            window_s: 10.0,
            every_s: Some(1.0),
            damping_below: 0.0,
            growth_factor: 2.0,
        }
    }

    /// Feeds y(t) = exp(sigma t) cos(2 pi f t) and returns the verdict, if any.
    fn run(sigma: f64, t_end: f64) -> Option<Verdict> {
        let dt = 0.01;
        let mut w = Watcher::new(&cfg(), &["/s/out".into()], 0.0, dt).unwrap();
        let mut k = 0u64;
        while (k as f64) * dt <= t_end {
            let t = k as f64 * dt;
            let y = (sigma * t).exp() * (2.0 * std::f64::consts::PI * 1.5 * t).cos();
            if let Some(v) = w.push(k, format!("{{\"y\": {y}}}").as_bytes()).unwrap() {
                return Some(v);
            }
            k += 1;
        }
        None
    }

    #[test]
    fn a_growing_oscillation_stops_a_decaying_one_does_not() {
        // sigma = 0.1 1/s: growth exp(0.1 * 10) = 2.72 > 2 over one 10 s window; the
        // first full window ends at t = 10 s. The fitted frequency is the signal's
        // 1.5 Hz (noise-free: the matrix pencil's error is round-off; 1e-6 allowed).
        let v = run(0.1, 30.0).expect("diverging");
        assert_eq!(v.step, 1000);
        assert!((v.freq_hz - 1.5).abs() < 1e-6, "{v:?}");
        // The window decimated by 3 spans 333 x 0.03 = 9.99 s: growth exp(0.999).
        assert!((v.growth - 0.999_f64.exp()).abs() < 1e-6, "{v:?}");
        assert!(v.damping_ratio < 0.0);
        // sigma = 0.05: growth exp(0.5) = 1.65 < 2: never stops; decaying: never.
        assert!(run(0.05, 30.0).is_none());
        assert!(run(-0.1, 30.0).is_none());
    }

    #[test]
    fn a_bad_channel_or_field_is_named() {
        let e = Watcher::new(&cfg(), &["/a/b".into()], 0.0, 0.01).unwrap_err();
        assert!(
            e.contains("no recorded channel /s/out; channels: /a/b"),
            "{e}"
        );
        let mut w = Watcher::new(&cfg(), &["/s/out".into()], 0.0, 0.01).unwrap();
        let e = w.push(0, br#"{"z": 1.0}"#).unwrap_err();
        assert!(e.contains("no numeric field 'y'; fields: z"), "{e}");
    }
}
