//! The learned model with constant velocity behind it: a failed prediction is
//! replaced by constant velocity at once, a model that keeps missing its
//! compute budget is benched for a while, so the wearer always gets a path,
//! and while the model predicts worse than constant velocity on the walk so
//! far, constant velocity is used (`arbiter`).

use std::time::{Duration, Instant};

use super::arbiter::{Arbiter, ArbiterConfig, Score, Source};
use super::cv::ConstantVelocity;
use super::{ModelInput, Path, PredictError, Predictor};

/// Consecutive late predictions that bench the model.
const LATE_LIMIT: u32 = 3;
/// Predictions the model sits out once benched (10 s at 2 Hz), then it is retried.
const BENCHED_FOR: u32 = 20;

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FallbackStats {
    pub by_model: u64,
    pub(crate) model_failed: u64,
    pub(crate) model_late: u64,
    pub(crate) by_backup: u64,
    /// Of `by_backup`: the model had a path, the arbiter chose constant velocity.
    pub(crate) by_arbiter: u64,
}

pub struct Fallback {
    primary: Box<dyn Predictor + Send>,
    backup: ConstantVelocity,
    budget: Duration,
    late_run: u32,
    benched: u32,
    arbiter: Arbiter,
    model_path: Path,
    cv_path: Path,
    last: Source,
    pub stats: FallbackStats,
}

impl Fallback {
    /// `budget`: compute time a prediction of the model may take.
    pub fn new(primary: Box<dyn Predictor + Send>, budget: Duration) -> Self {
        Fallback {
            primary,
            backup: ConstantVelocity,
            budget,
            late_run: 0,
            benched: 0,
            arbiter: Arbiter::new(&ArbiterConfig::default()),
            model_path: Path::default(),
            cv_path: Path::default(),
            last: Source::Model,
            stats: FallbackStats::default(),
        }
    }

    /// Arbitration as the config's `[model]` section sets it.
    pub fn with_arbiter(mut self, cfg: &ArbiterConfig) -> Self {
        self.arbiter = Arbiter::new(cfg);
        self
    }
}

impl Predictor for Fallback {
    fn name(&self) -> &'static str {
        self.primary.name()
    }

    fn predict(&mut self, input: &ModelInput, out: &mut Path) -> Result<(), PredictError> {
        let mut model_ok = false;
        if self.benched > 0 {
            self.benched -= 1;
        } else {
            let start = Instant::now();
            let r = self.primary.predict(input, &mut self.model_path);
            if start.elapsed() > self.budget {
                self.stats.model_late += 1;
                self.late_run += 1;
                if self.late_run >= LATE_LIMIT {
                    self.benched = BENCHED_FOR;
                    self.late_run = 0;
                }
            } else {
                self.late_run = 0;
            }
            model_ok = r.is_ok();
            if !model_ok {
                self.stats.model_failed += 1;
            }
        }
        let cv = self.backup.predict(input, &mut self.cv_path);
        let source = if model_ok && (cv.is_err() || self.arbiter.preferred() == Source::Model) {
            Source::Model
        } else {
            Source::ConstantVelocity
        };
        self.arbiter.on_prediction(
            input,
            source,
            model_ok.then_some(&self.model_path),
            cv.is_ok().then_some(&self.cv_path),
        );
        self.last = source;
        match source {
            Source::Model => {
                self.stats.by_model += 1;
                *out = self.model_path;
                Ok(())
            }
            Source::ConstantVelocity => {
                self.stats.by_backup += 1;
                self.stats.by_arbiter += model_ok as u64;
                cv?;
                *out = self.cv_path;
                Ok(())
            }
        }
    }

    fn source(&self) -> &'static str {
        match self.last {
            Source::Model => self.primary.name(),
            Source::ConstantVelocity => self.backup.name(),
        }
    }

    fn score(&self) -> Option<Score> {
        Some(self.arbiter.score)
    }

    fn describe(&self) -> String {
        let s = self.stats;
        format!(
            "{}: {} predictions by the model, {} by constant velocity ({} model failures, {} over the {:.1} ms budget)",
            self.primary.name(),
            s.by_model,
            s.by_backup,
            s.model_failed,
            s.model_late,
            self.budget.as_secs_f64() * 1e3
        ) + &format!(
            "; arbitration: {} chosen over the model {} times, {} switches, model in use {:.1} s, constant velocity {:.1} s{}",
            self.backup.name(),
            s.by_arbiter,
            self.arbiter.switches,
            self.arbiter.in_use_us[Source::Model as usize] as f64 / 1e6,
            self.arbiter.in_use_us[Source::ConstantVelocity as usize] as f64 / 1e6,
            self.arbiter.ratio().map_or(String::new(), |r| format!(
                ", error ratio model/CV at the end {r:.2}"
            ))
        )
    }
}
