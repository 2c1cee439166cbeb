//! Online scoring and arbitration: the wearer's real future arrives 0.5-3.5 s
//! after each prediction, so every prediction is scored against it, the
//! model's and constant velocity's alike, and the runtime uses the model only
//! while its recent error is not worse than constant velocity's.
//!
//! Why this way:
//! - Each prediction is kept (fixed ring, no allocation) in a world frame
//!   chained from the inputs themselves: consecutive inputs overlap by all
//!   but one tick, so the second observed pose of one input is where the next
//!   input's frame starts. A window restart breaks the chain and forgets the
//!   kept predictions (they cannot be scored).
//! - Every new tick scores each kept prediction's step that lands on it, so
//!   the first steps' errors count 0.5-1 s after the prediction, not 3.5 s
//!   (a switch on the full-horizon error alone, measured offline, gave back
//!   most of a good model's gain). An error is divided by its step's horizon,
//!   so near and far steps weigh alike, and the two predictors are compared
//!   on the same (prediction, step) pairs.
//! - The decision follows the ratio of the two running (exponentially
//!   weighted, time constant `tau_s`) errors, each error clipped to
//!   `clip_mps` so a model that was very bad for a while is forgiven within
//!   a few `tau_s` once it predicts well, and each mean raised by
//!   `FLOOR_MPS` so near-zero errors on a straight walk decide nothing. A
//!   ratio, not a difference, because the same 4 cm matter on a slow walk
//!   and not on a fast one: on validation walks it bounded a bad model
//!   better for the same gain. Hysteresis: to constant velocity when the
//!   model's error is `to_cv` above constant velocity's (0.05: 5 %), back
//!   when it is `to_model` above it (0: once it is lower).
//! - The running means are divided by their total weight (as Adam corrects
//!   its moments), so after a few pairs they are the mean of what was seen,
//!   not a value shrunk towards 0 that would keep a bad model in use for
//!   its first `tau_s`. A walk starts on constant velocity (`start_on_cv`)
//!   and the model takes over once it has done better on this walk: on
//!   validation walks this held a model 60-106 % worse than constant
//!   velocity to 1-3 % worse, where starting on the model cost 8-25 %
//!   (`examples/arbiter_walks.rs`, docs/arbitration.md).
//! - The full-horizon ADE/FDE and final heading error of the prediction used,
//!   of the model alone and of constant velocity are summed as well
//!   (`replay --score`).

use std::fmt;

use nalgebra::Isometry3;
use serde::Deserialize;

use super::{MAX_PRED, ModelInput, Path};
use crate::check::Invalid;
use crate::geom;

/// `[arbiter]`: online arbitration between the model and constant velocity.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArbiterConfig {
    /// Use constant velocity while the model is predicting worse than it.
    pub enabled: bool,
    /// Time constant of the running errors, seconds.
    pub tau_s: f32,
    /// To constant velocity when the model's running error is this fraction
    /// above constant velocity's...
    pub to_cv: f32,
    /// ...and back to the model when it is less than this fraction above.
    pub to_model: f32,
    /// Each error (metres per second of horizon) is clipped to this, so one
    /// bad stretch is forgotten within a few `tau_s` however bad it was.
    pub clip_mps: f32,
    /// Scored step pairs before the first switch.
    pub min_pairs: u32,
    /// Begin on constant velocity, until the model has shown it predicts
    /// better on this walk.
    pub start_on_cv: bool,
}

impl Default for ArbiterConfig {
    fn default() -> Self {
        ArbiterConfig {
            enabled: true,
            tau_s: 8.0,
            to_cv: 0.05,
            to_model: 0.0,
            clip_mps: 0.3,
            min_pairs: 3,
            start_on_cv: true,
        }
    }
}

impl ArbiterConfig {
    pub(crate) fn validate(&self) -> Result<(), Invalid> {
        crate::check::in_range("tau_s", self.tau_s, 0.5, 600.0)?;
        crate::check::in_range("clip_mps", self.clip_mps, 0.01, 10.0)?;
        crate::check::in_range("to_cv", self.to_cv, 0.0, 10.0)?;
        crate::check::in_range("to_model", self.to_model, -0.9, self.to_cv)?;
        crate::check::in_range("min_pairs", self.min_pairs, 0, 10_000)?;
        Ok(())
    }
}

/// Which predictor made a path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    Model = 0,
    ConstantVelocity = 1,
}

/// Rows of a `Score`.
pub const USED: usize = 0;
pub const MODEL: usize = 1;
pub const CV: usize = 2;
const ROWS: usize = 3;

/// Summed full-horizon errors of the predictions scored, per row (`USED`,
/// `MODEL`, `CV`); only predictions all three rows made are counted.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Score {
    pub n: u64,
    pub ade_m: [f64; ROWS],
    pub fde_m: [f64; ROWS],
    pub heading_deg: [f64; ROWS],
}

impl Score {
    pub fn mean(&self, sums: &[f64; ROWS], row: usize) -> Option<f64> {
        (self.n > 0).then(|| sums[row] / self.n as f64)
    }

    /// `replay --score-json`: one object, the three rows with their means.
    pub fn json(&self, recording: &str) -> String {
        let row = |r: usize| {
            let v = |sums: &[f64; ROWS]| {
                self.mean(sums, r)
                    .map_or("null".to_string(), |m| format!("{m:.6}"))
            };
            format!(
                "{{\"ade_m\":{},\"fde_m\":{},\"final_heading_deg\":{}}}",
                v(&self.ade_m),
                v(&self.fde_m),
                v(&self.heading_deg)
            )
        };
        format!(
            "{{\"recording\":\"{}\",\"predictions\":{},\"used\":{},\"model\":{},\"constant_velocity\":{}}}\n",
            recording.replace('\\', "\\\\").replace('"', "\\\""),
            self.n,
            row(USED),
            row(MODEL),
            row(CV)
        )
    }
}

impl fmt::Display for Score {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "score against the recorded future ({} predictions):",
            self.n
        )?;
        for (row, name) in [
            (USED, "used"),
            (MODEL, "model alone"),
            (CV, "constant velocity"),
        ] {
            match (
                self.mean(&self.ade_m, row),
                self.mean(&self.fde_m, row),
                self.mean(&self.heading_deg, row),
            ) {
                (Some(a), Some(d), Some(h)) => writeln!(
                    f,
                    "  {name:<18} ADE {a:.3} m  FDE {d:.3} m  final heading {h:.1}°"
                )?,
                _ => writeln!(f, "  {name:<18} no prediction scored")?,
            }
        }
        Ok(())
    }
}

/// A kept prediction: ground-plane positions per step and the final yaw, in
/// the world frame, for each row.
#[derive(Clone, Copy)]
struct Kept {
    t0_us: u64,
    steps: usize,
    xz: [[[f32; 2]; MAX_PRED]; ROWS],
    yaw: [f32; ROWS],
    made: [bool; ROWS],
    /// Error sums over the steps scored so far, per row.
    sum: [f32; ROWS],
}

const KEEP: usize = MAX_PRED + 1;

/// Added to both running errors before their ratio (m per s of horizon):
/// below it, a difference is noise.
const FLOOR_MPS: f32 = 0.02;

pub struct Arbiter {
    cfg: ArbiterConfig,
    /// The newest input's time, frame in the world, and its second observed pose.
    chain: Option<(u64, Isometry3<f32>, Isometry3<f32>)>,
    kept: heapless::Deque<Kept, KEEP>,
    /// Running error per step-second, model and CV (times `weight`).
    err: [f32; 2],
    /// Total weight of the running means (1 - (1-a)^n), so early means are
    /// the mean of what was seen, not shrunk towards 0.
    weight: f32,
    pairs: u32,
    using_cv: bool,
    pub switches: u32,
    /// Time each source was in use, µs.
    pub in_use_us: [u64; 2],
    pub score: Score,
}

impl Arbiter {
    pub fn new(cfg: &ArbiterConfig) -> Self {
        Arbiter {
            cfg: cfg.clone(),
            chain: None,
            kept: heapless::Deque::new(),
            err: [0.0; 2],
            weight: 0.0,
            pairs: 0,
            using_cv: cfg.start_on_cv,
            switches: 0,
            in_use_us: [0; 2],
            score: Score::default(),
        }
    }

    /// The source the next prediction should come from.
    pub fn preferred(&self) -> Source {
        if self.cfg.enabled && self.using_cv {
            Source::ConstantVelocity
        } else {
            Source::Model
        }
    }

    /// Running error ratio model / constant velocity (None before any pair).
    pub(crate) fn ratio(&self) -> Option<f32> {
        (self.pairs > 0 && self.err[1] > 1e-6).then(|| self.err[0] / self.err[1])
    }

    /// A new input: its newest tick scores the kept predictions, then this
    /// input's paths are kept (`used` by `source`; `model` and `cv` may be
    /// missing when that predictor failed).
    pub fn on_prediction(
        &mut self,
        input: &ModelInput,
        source: Source,
        model: Option<&Path>,
        cv: Option<&Path>,
    ) {
        let n = input.t_obs;
        if n < 2 || !input.dt.is_finite() || input.dt <= 0.0 {
            return;
        }
        let dt_us = (f64::from(input.dt) * 1e6).round() as u64;
        let world = match self.chain {
            Some((t, w, second)) if input.t0_us == t + dt_us => w * second,
            _ => {
                self.kept.clear();
                Isometry3::identity()
            }
        };
        self.chain = Some((input.t0_us, world, geom::iso_of7(&input.y[1])));
        let now = world * geom::iso_of7(&input.y[n - 1]);
        let actual = [now.translation.vector.x, now.translation.vector.z];
        let actual_yaw = geom::yaw_of(&now.rotation);
        self.score_tick(input.t0_us, dt_us, actual, actual_yaw, input.dt);
        let mut k = Kept {
            t0_us: input.t0_us,
            steps: input.t_pred.min(MAX_PRED),
            xz: [[[0.0; 2]; MAX_PRED]; ROWS],
            yaw: [0.0; ROWS],
            made: [false; ROWS],
            sum: [0.0; ROWS],
        };
        let used = match source {
            Source::Model => model,
            Source::ConstantVelocity => cv,
        };
        for (row, path) in [(USED, used), (MODEL, model), (CV, cv)] {
            let Some(p) = path.filter(|p| p.len >= k.steps) else {
                continue;
            };
            for (s, pose) in p.poses().iter().take(k.steps).enumerate() {
                let w = world * geom::iso_of7(pose);
                k.xz[row][s] = [w.translation.vector.x, w.translation.vector.z];
                if s + 1 == k.steps {
                    k.yaw[row] = geom::yaw_of(&w.rotation);
                }
            }
            k.made[row] = true;
        }
        if self.kept.is_full() {
            self.kept.pop_front();
        }
        let _ = self.kept.push_back(k);
        self.in_use_us[source as usize] += dt_us;
        self.decide();
    }

    fn score_tick(&mut self, t0_us: u64, dt_us: u64, actual: [f32; 2], actual_yaw: f32, dt: f32) {
        let alpha = 1.0 - (-dt / self.cfg.tau_s).exp();
        for k in self.kept.iter_mut() {
            let elapsed = t0_us.saturating_sub(k.t0_us);
            if elapsed % dt_us != 0 {
                continue;
            }
            let step = (elapsed / dt_us) as usize;
            if step == 0 || step > k.steps {
                continue;
            }
            let e: [f32; ROWS] = std::array::from_fn(|row| {
                let p = k.xz[row][step - 1];
                (p[0] - actual[0]).hypot(p[1] - actual[1])
            });
            for (sum, e) in k.sum.iter_mut().zip(e) {
                *sum += e;
            }
            if k.made[MODEL] && k.made[CV] {
                // Per step-second, so near and far steps weigh alike; the
                // weight spreads one tick's alpha over the steps scored on it.
                let h = step as f32 * dt;
                let a = alpha / k.steps as f32;
                for (i, row) in [MODEL, CV].into_iter().enumerate() {
                    self.err[i] += a * ((e[row] / h).min(self.cfg.clip_mps) - self.err[i]);
                }
                self.weight += a * (1.0 - self.weight);
                self.pairs += 1;
            }
            if step == k.steps && k.made.iter().all(|&m| m) {
                let s = &mut self.score;
                s.n += 1;
                for (row, &e) in e.iter().enumerate() {
                    s.ade_m[row] += f64::from(k.sum[row] / k.steps as f32);
                    s.fde_m[row] += f64::from(e);
                    s.heading_deg[row] +=
                        f64::from(geom::wrap_pi(k.yaw[row] - actual_yaw).abs().to_degrees());
                }
            }
        }
        while self
            .kept
            .front()
            .is_some_and(|k| t0_us.saturating_sub(k.t0_us) >= k.steps as u64 * dt_us)
        {
            self.kept.pop_front();
        }
    }

    fn decide(&mut self) {
        if self.pairs < self.cfg.min_pairs {
            return;
        }
        // (mean model + floor) / (mean CV + floor) − 1; the means are the
        // running sums over their total weight.
        let f = FLOOR_MPS * self.weight;
        let above = (self.err[0] + f) / (self.err[1] + f) - 1.0;
        let next = if self.using_cv {
            above >= self.cfg.to_model
        } else {
            above > self.cfg.to_cv
        };
        if next != self.using_cv {
            self.using_cv = next;
            self.switches += 1;
        }
    }
}
