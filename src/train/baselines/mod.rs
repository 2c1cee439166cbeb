//! The paper's baselines (Table I, Section IV-C) behind one small trait, so
//! `ablate` fits and scores every one of them on the same samples as the
//! CXA-Transformer. Each works on [`Features`] (raw units, the targets'
//! frame) and returns poses the metrics can score directly. They see only
//! `Features`: no `data`, no runtime.

pub(crate) mod conv;
pub(crate) mod learned;
pub(crate) mod lstm;
pub(crate) mod simple;

use super::features::Features;
use super::metrics::{Metrics, Summary};
use crate::predict::Pose7;

/// How long and how hard a learned baseline trains.
#[derive(Clone, Copy, Debug)]
pub(crate) struct FitOptions {
    pub epochs: usize,
    pub batch: usize,
    pub lr: f64,
    pub seed: u64,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            epochs: 20,
            batch: 256,
            lr: 1e-3,
            seed: 1,
        }
    }
}

/// A method of the results tables. Not the runtime's `Predictor`, on
/// purpose: a baseline learns from a training set and forecasts a whole
/// evaluation set at once, while a `Predictor` forecasts one window at a
/// time without allocating. A runtime predictor enters the tables through a
/// baseline that runs it per sample (`simple::ConstantVelocity`).
pub(crate) trait Baseline {
    /// Row name in the results tables.
    fn name(&self) -> String;
    /// Learns from the training set (a no-op for the rule-based baselines).
    /// `progress` gets one line per epoch or stage.
    fn fit(
        &mut self,
        train: &Features,
        opts: &FitOptions,
        progress: &mut dyn FnMut(&str),
    ) -> Result<(), String>;
    /// Future poses for every sample of `f`: `[n][t_pred][7]` flat, raw units.
    fn predict(&self, f: &Features) -> Vec<f32>;
}

/// Makes a predicted pose scoreable: unit quaternion with `w ≥ 0` (the
/// targets' convention); a degenerate quaternion becomes the identity.
pub(crate) fn canonical(p: &mut Pose7) {
    let n = (p[3] * p[3] + p[4] * p[4] + p[5] * p[5] + p[6] * p[6]).sqrt();
    if !(n.is_finite() && n > 1e-6) {
        p[3..].copy_from_slice(&[0.0, 0.0, 0.0, 1.0]);
        return;
    }
    let s = if p[6] < 0.0 { -1.0 / n } else { 1.0 / n };
    for q in &mut p[3..] {
        *q *= s;
    }
}

/// Scores flat predictions `[n][t_pred][7]` against `f`'s targets.
pub(crate) fn score(pred: &[f32], f: &Features) -> Summary {
    let mut m = Metrics::default();
    let per = f.t_pred * 7;
    for (p, t) in pred
        .chunks_exact(per)
        .zip(f.target.chunks_exact(per))
        .take(f.n)
    {
        let mut poses: Vec<Pose7> = p
            .chunks_exact(7)
            .map(|c| c.try_into().expect("7 values"))
            .collect();
        poses.iter_mut().for_each(canonical);
        let truth: Vec<Pose7> = t
            .chunks_exact(7)
            .map(|c| c.try_into().expect("7 values"))
            .collect();
        m.add(&poses, &truth);
    }
    m.summary()
}

#[cfg(test)]
mod simple_tests;
#[cfg(test)]
mod tests;
