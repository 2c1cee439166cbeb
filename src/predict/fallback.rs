//! The learned model with constant velocity behind it: a failed prediction is
//! replaced by constant velocity at once, and a model that keeps missing its
//! compute budget is benched for a while, so the wearer always gets a path.

use std::time::{Duration, Instant};

use super::cv::ConstantVelocity;
use super::{ModelInput, Path, PredictError, Predictor};

/// Consecutive late predictions that bench the model.
const LATE_LIMIT: u32 = 3;
/// Predictions the model sits out once benched (10 s at 2 Hz), then it is retried.
const BENCHED_FOR: u32 = 20;

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FallbackStats {
    pub by_model: u64,
    pub model_failed: u64,
    pub model_late: u64,
    pub by_backup: u64,
}

pub struct Fallback {
    primary: Box<dyn Predictor + Send>,
    backup: ConstantVelocity,
    budget: Duration,
    late_run: u32,
    benched: u32,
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
            stats: FallbackStats::default(),
        }
    }
}

impl Predictor for Fallback {
    fn name(&self) -> &'static str {
        self.primary.name()
    }

    fn take_scene_encoders(&mut self) -> Vec<crate::model::SceneEncoder> {
        self.primary.take_scene_encoders()
    }

    fn predict(&mut self, input: &ModelInput, out: &mut Path) -> Result<(), PredictError> {
        if self.benched > 0 {
            self.benched -= 1;
        } else {
            let start = Instant::now();
            let r = self.primary.predict(input, out);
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
            match r {
                Ok(()) => {
                    self.stats.by_model += 1;
                    return Ok(());
                }
                Err(_) => self.stats.model_failed += 1,
            }
        }
        self.stats.by_backup += 1;
        self.backup.predict(input, out)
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
        )
    }
}
