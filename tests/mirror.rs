//! Mirror augmentation (`data::mirror`): an involution, consistent with
//! constant velocity (the mirror of a forecast is the forecast of the
//! mirror), pixels about the principal point with left and right swapped,
//! maps reversed, and codes refused.

use egonav::data::mirror::{LEFT_RIGHT, mirrored};
use egonav::data::synth::{GenConfig, generate};
use egonav::data::{SceneSeq, Split, format::Manifest};
use egonav::predict::cv::ConstantVelocity;
use egonav::predict::{ModelInput, Path, Predictor};

fn samples() -> Vec<egonav::data::Sample> {
    let dir = tempfile::tempdir().unwrap();
    generate(
        &GenConfig {
            seed: 3,
            train: 60,
            test: 10,
            ..GenConfig::default()
        },
        dir.path(),
        &mut |_, _, _| {},
    )
    .unwrap();
    let m = Manifest::load(dir.path()).unwrap();
    let (r, _) = m.open_split(dir.path(), Split::Train).unwrap();
    r.map(|s| s.unwrap()).collect()
}

fn cv(s: &egonav::data::Sample) -> Vec<[f32; 7]> {
    let mut m = ModelInput::zeroed(s.t_obs(), s.t_pred(), s.dt);
    for t in 0..s.t_obs() {
        m.y[t] = s.observed()[t];
    }
    let mut out = Path::default();
    ConstantVelocity.predict(&m, &mut out).unwrap();
    out.poses().to_vec()
}

#[test]
fn mirror_is_an_involution_and_commutes_with_constant_velocity() {
    let cx = 240.0;
    let all = samples();
    assert!(all.len() >= 60);
    let mut people_seen = 0;
    for s in &all {
        let m = mirrored(s, cx).unwrap();
        // Mirroring twice: exact but for pixel rounding (2cx − (2cx − u)).
        let back = mirrored(&m, cx).unwrap();
        assert_eq!(back.meta.id, format!("{}/mirror/mirror", s.meta.id));
        assert!(back.poses == s.poses && back.semantics == s.semantics && back.depth == s.depth);
        assert!(back.truth == s.truth, "{}: truth", s.meta.id);
        let px = |t: &egonav::data::Track| -> Vec<f32> {
            t.obs
                .iter()
                .flatten()
                .flat_map(|o| {
                    o.center
                        .iter()
                        .chain(&o.bbox)
                        .chain(o.keypoints.iter().flatten())
                        .copied()
                        .collect::<Vec<_>>()
                })
                .collect()
        };
        for (a, b) in back.people.iter().zip(&s.people) {
            assert!(
                px(a).iter().zip(px(b)).all(|(x, y)| (x - y).abs() < 1e-3),
                "{}: people",
                s.meta.id
            );
        }

        // The mirrored walk's forecast is the mirror of the forecast.
        for (a, b) in cv(&m).iter().zip(cv(s)) {
            let want = [-b[0], b[1], b[2], b[3], -b[4], -b[5], b[6]];
            for j in 0..7 {
                assert!(
                    (a[j] - want[j]).abs() < 1e-5,
                    "{}: {a:?} vs {want:?}",
                    s.meta.id
                );
            }
        }
        for (tm, ts) in m.people.iter().zip(&s.people) {
            for (om, os) in tm.obs.iter().zip(&ts.obs) {
                let (Some(om), Some(os)) = (om, os) else {
                    assert_eq!(om.is_some(), os.is_some());
                    continue;
                };
                people_seen += 1;
                assert_eq!(om.center[0], 2.0 * cx - os.center[0]);
                assert!(om.bbox[0] <= om.bbox[2] && om.bbox[0] == 2.0 * cx - os.bbox[2]);
                for (l, r) in LEFT_RIGHT {
                    if os.keypoints[r] != [0.0, 0.0] {
                        assert_eq!(
                            om.keypoints[l],
                            [2.0 * cx - os.keypoints[r][0], os.keypoints[r][1]]
                        );
                    }
                }
            }
        }
        if let (SceneSeq::Maps(a), SceneSeq::Maps(b)) = (&m.semantics, &s.semantics) {
            let w = b[0].width as usize;
            assert_eq!(a[0].cells[w - 1], b[0].cells[0]);
            assert_eq!(a[0].cells[w], b[0].cells[2 * w - 1]);
        } else {
            panic!("synthetic samples carry maps");
        }
    }
    assert!(people_seen > 50, "{people_seen} people observed");

    let mut coded = all[0].clone();
    coded.semantics = SceneSeq::Codes(vec![vec![0.0; 4]; 3]);
    assert!(
        mirrored(&coded, cx)
            .unwrap_err()
            .contains("cannot be mirrored")
    );
}

/// Constant velocity plus a fixed step to the right: a predictor with a
/// left-right bias for test-time mirroring to cancel.
#[cfg(feature = "train")]
struct RightBiased;

#[cfg(feature = "train")]
impl Predictor for RightBiased {
    fn name(&self) -> &'static str {
        "right-biased"
    }
    fn predict(
        &mut self,
        input: &ModelInput,
        out: &mut Path,
    ) -> Result<(), egonav::predict::PredictError> {
        ConstantVelocity.predict(input, out)?;
        out.poses[..out.len].iter_mut().for_each(|p| p[0] += 0.3);
        Ok(())
    }
}

#[cfg(feature = "train")]
#[test]
fn test_time_mirroring_cancels_a_left_right_bias_and_keeps_symmetric_forecasts() {
    use egonav::train::eval::{evaluate, evaluate_mirrored, predict_mirrored};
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
