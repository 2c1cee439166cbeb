//! Evaluation through the runtime's own predictors (the engine in f32 or
//! int8, constant velocity), on the samples exactly as the window builds them.

use crate::data::{Sample, SceneSeq};
use crate::frame::MAX_CODE;
use crate::predict::{MAX_OBS, MAX_PRED, ModelInput, Path, PredictError, Predictor};

use super::metrics::{Metrics, Summary};

/// The model input the runtime window would have built for this sample.
pub fn input_of(s: &Sample) -> ModelInput {
    let t_obs = s.t_obs().min(MAX_OBS);
    let mut m = ModelInput::zeroed(t_obs, s.t_pred(), s.dt);
    for t in 0..t_obs {
        m.y[t] = s.observed()[t];
        m.centers[t] = s.c_row(t);
        m.boxes[t] = s.b_row(t);
        m.keypoints[t] = s.p_row(t);
    }
    m.people = s.people.len();
    m.degraded_ticks = s.degraded_ticks as usize;
    m.goal = s.goal;
    let codes = |seq: &SceneSeq| -> Option<([[f32; MAX_CODE]; MAX_OBS], usize)> {
        let SceneSeq::Codes(c) = seq else { return None };
        let k = c.first()?.len();
        if k > MAX_CODE || c.len() < t_obs || c.iter().any(|r| r.len() != k) {
            return None;
        }
        let mut out = [[0f32; MAX_CODE]; MAX_OBS];
        for t in 0..t_obs {
            out[t][..k].copy_from_slice(&c[t]);
        }
        Some((out, k))
    };
    if let Some((c, k)) = codes(&s.semantics) {
        m.semantics = Some(c);
        m.code_dim = k;
    }
    if let Some((c, k)) = codes(&s.depth) {
        m.depth = Some(c);
        m.code_dim = k;
    }
    m
}

/// Errors of a predictor over samples; samples it cannot predict are counted
/// apart (for a predictor that may refuse; a table row uses [`evaluate_all`]).
pub fn evaluate(p: &mut dyn Predictor, samples: &[Sample]) -> (Summary, usize) {
    let (s, failed) = score_each(samples, |i, out| p.predict(&input_of(&samples[i]), out));
    (s, failed.map_or(0, |f| f.count))
}

/// The samples a predictor could not predict: how many, and the first.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Failure {
    pub count: usize,
    /// Index of the first sample that failed, and why.
    pub first: usize,
    pub error: PredictError,
}

impl Failure {
    /// One line naming the predictor (`who`) and the first failed sample.
    pub(crate) fn describe(&self, who: &str, samples: &[Sample]) -> String {
        let id = samples.get(self.first).map_or("?", |s| s.meta.id.as_str());
        format!(
            "{who}: {} of {} samples could not be predicted, the first sample {id} ({}); every row must be scored on the same samples",
            self.count,
            samples.len(),
            self.error
        )
    }
}

/// Errors of a predictor over every sample, or the failures when it could
/// not predict them all: rows of one table are scored on the same samples.
pub(crate) fn evaluate_all(p: &mut dyn Predictor, samples: &[Sample]) -> Result<Summary, Failure> {
    match score_each(samples, |i, out| p.predict(&input_of(&samples[i]), out)) {
        (s, None) => Ok(s),
        (_, Some(f)) => Err(f),
    }
}

/// Errors of `forecast(i, ..)` against sample i's future, and the failures.
fn score_each(
    samples: &[Sample],
    mut forecast: impl FnMut(usize, &mut Path) -> Result<(), PredictError>,
) -> (Summary, Option<Failure>) {
    let mut m = Metrics::default();
    let mut out = Path::default();
    let mut failed: Option<Failure> = None;
    for (i, s) in samples.iter().enumerate() {
        match forecast(i, &mut out) {
            Ok(()) => m.add(out.poses(), s.future()),
            Err(error) => match &mut failed {
                Some(f) => f.count += 1,
                None => {
                    failed = Some(Failure {
                        count: 1,
                        first: i,
                        error,
                    })
                }
            },
        }
    }
    (m.summary(), failed)
}

/// The mean forecast of several predictors (an ensemble of seeds): positions
/// averaged, quaternions summed on one hemisphere and normalised. Fails
/// when any member fails (or there is none), so it never predicts from fewer
/// than all.
pub(crate) struct Mean<P>(pub Vec<P>);

impl<P: Predictor> Predictor for Mean<P> {
    fn name(&self) -> &'static str {
        "mean"
    }

    fn predict(&mut self, input: &ModelInput, out: &mut Path) -> Result<(), PredictError> {
        if self.0.is_empty() {
            return Err(PredictError::BadInput("an ensemble of no predictors"));
        }
        let mut sum = PoseSum::default();
        let mut one = Path::default();
        for p in &mut self.0 {
            p.predict(input, &mut one)?;
            sum.add(one.poses());
        }
        sum.mean_into(out);
        Ok(())
    }
}

/// Running sum of forecasts pose by pose: positions averaged, quaternions
/// summed on one hemisphere and normalised.
#[derive(Default)]
struct PoseSum {
    sum: [[f32; 7]; MAX_PRED],
    len: usize,
    n: usize,
}

impl PoseSum {
    fn add(&mut self, poses: &[[f32; 7]]) {
        for (acc, q) in self.sum.iter_mut().zip(poses) {
            let sign = if acc[3..]
                .iter()
                .zip(&q[3..])
                .map(|(a, b)| a * b)
                .sum::<f32>()
                < 0.0
            {
                -1.0
            } else {
                1.0
            };
            for i in 0..7 {
                acc[i] += if i < 3 { q[i] } else { sign * q[i] };
            }
        }
        self.len = poses.len();
        self.n += 1;
    }

    fn mean_into(&self, out: &mut Path) {
        let k = self.len;
        out.poses[..k].copy_from_slice(&self.sum[..k]);
        for p in &mut out.poses[..k] {
            p[..3].iter_mut().for_each(|v| *v /= self.n as f32);
            super::baselines::canonical(p);
        }
        out.len = k;
    }
}

/// Test-time mirroring: the mean of `p`'s forecast for sample `s` and the
/// mirror image of its forecast for `m`, the mirror of `s`
/// ([`crate::data::mirror::mirrored`], encoded like `s`). A model trained on
/// mirrored data should be left-right symmetric; the average makes it so.
pub(crate) fn predict_mirrored(
    p: &mut dyn Predictor,
    s: &Sample,
    m: &Sample,
    out: &mut Path,
) -> Result<(), PredictError> {
    let mut sum = PoseSum::default();
    p.predict(&input_of(s), out)?;
    sum.add(out.poses());
    p.predict(&input_of(m), out)?;
    out.poses[..out.len]
        .iter_mut()
        .for_each(crate::data::mirror::mirror_pose);
    sum.add(out.poses());
    sum.mean_into(out);
    Ok(())
}

/// [`evaluate`] with test-time mirroring; `mirrors[i]` is the mirror of `samples[i]`.
pub fn evaluate_mirrored(
    p: &mut dyn Predictor,
    samples: &[Sample],
    mirrors: &[Sample],
) -> (Summary, usize) {
    let (s, failed) = mirrored_scores(p, samples, mirrors);
    (s, failed.map_or(0, |f| f.count))
}

/// [`evaluate_all`] with test-time mirroring.
pub(crate) fn evaluate_mirrored_all(
    p: &mut dyn Predictor,
    samples: &[Sample],
    mirrors: &[Sample],
) -> Result<Summary, Failure> {
    match mirrored_scores(p, samples, mirrors) {
        (s, None) => Ok(s),
        (_, Some(f)) => Err(f),
    }
}

fn mirrored_scores(
    p: &mut dyn Predictor,
    samples: &[Sample],
    mirrors: &[Sample],
) -> (Summary, Option<Failure>) {
    assert_eq!(samples.len(), mirrors.len(), "one mirror per sample");
    score_each(samples, |i, out| {
        predict_mirrored(p, &samples[i], &mirrors[i], out)
    })
}

#[cfg(test)]
mod tests {
    //! Test-time mirroring (moved from tests/mirror.rs).

    use super::{evaluate, evaluate_mirrored, predict_mirrored};
    use crate::data::mirror::mirrored;
    use crate::data::mirror::tests::{cv, samples};
    use crate::predict::cv::ConstantVelocity;
    use crate::predict::{ModelInput, Path, Predictor};

    /// Constant velocity plus a fixed step to the right: a predictor with a
    /// left-right bias for test-time mirroring to cancel.
    struct RightBiased;

    impl Predictor for RightBiased {
        fn name(&self) -> &'static str {
            "right-biased"
        }
        fn predict(
            &mut self,
            input: &ModelInput,
            out: &mut Path,
        ) -> Result<(), crate::predict::PredictError> {
            ConstantVelocity.predict(input, out)?;
            out.poses[..out.len].iter_mut().for_each(|p| p[0] += 0.3);
            Ok(())
        }
    }

    #[test]
    fn test_time_mirroring_cancels_a_left_right_bias_and_keeps_symmetric_forecasts() {
        let cx = 240.0;
        let all = samples();
        let mirrors: Vec<_> = all.iter().map(|s| mirrored(s, cx).unwrap()).collect();
        let mut out = Path::default();
        for (s, m) in all.iter().zip(&mirrors) {
            let want = cv(s);
            for p in [
                &mut ConstantVelocity as &mut dyn Predictor,
                &mut RightBiased,
            ] {
                predict_mirrored(p, s, m, &mut out).unwrap();
                assert_eq!(out.len, want.len());
                for (a, b) in out.poses().iter().zip(&want) {
                    assert!(
                        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5),
                        "{} {}: {a:?} vs {b:?}",
                        p.name(),
                        s.meta.id
                    );
                }
            }
        }
        let (plain, _) = evaluate(&mut RightBiased, &all);
        let (cv_plain, _) = evaluate(&mut ConstantVelocity, &all);
        let (tta, failed) = evaluate_mirrored(&mut RightBiased, &all, &mirrors);
        assert_eq!(failed, 0);
        assert!(
            plain.ade_m > cv_plain.ade_m + 0.05,
            "the bias costs: {} vs {}",
            plain.ade_m,
            cv_plain.ade_m
        );
        assert!(
            (tta.ade_m - cv_plain.ade_m).abs() < 1e-5,
            "{} vs {}",
            tta.ade_m,
            cv_plain.ade_m
        );
    }
}
