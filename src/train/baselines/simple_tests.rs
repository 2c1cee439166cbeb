//! Constant velocity, random sampling and GPR on hand-made walks: CV on
//! features is the runtime's fallback, random sampling stays inside the
//! observed range, GPR learns curves that constant velocity cannot.
//! (Moved from tests/simple_baselines.rs: the baselines are the trainer's internals.)

use crate::model::random::SplitMix;
use crate::predict::{ModelInput, Path, Predictor};
use crate::train::baselines::simple::{ConstantVelocity, Gpr, RandomSampling};
use crate::train::baselines::{Baseline, FitOptions, score};
use crate::train::features::Features;

/// Walks on circles of random curvature and speed, heading along the path.
fn arcs(n: usize, seed: u64) -> Features {
    let mut rng = SplitMix(seed);
    let (t_obs, t_pred) = (3, 7);
    let mut f = Features {
        n,
        t_obs,
        t_pred,
        y: vec![],
        mods: vec![],
        dims: vec![],
        target: vec![],
    };
    for _ in 0..n {
        let (speed, turn) = (0.6 + 0.2 * rng.unit(), 0.15 * rng.unit());
        let (mut x, mut z, mut h) = (0f32, 0f32, 0f32);
        for t in 0..t_obs + t_pred {
            let pose = [
                x,
                0.02 * (t % 2) as f32,
                z,
                0.0,
                (h / 2.0).sin(),
                0.0,
                (h / 2.0).cos(),
            ];
            if t < t_obs {
                f.y.extend_from_slice(&pose)
            } else {
                f.target.extend_from_slice(&pose)
            }
            h += turn;
            x += speed * h.sin();
            z += speed * h.cos();
        }
    }
    f
}

#[test]
fn constant_velocity_on_features_is_the_runtime_fallback() {
    let f = arcs(20, 1);
    let pred = ConstantVelocity.predict(&f);
    for i in 0..f.n {
        let mut input = ModelInput::zeroed(3, 7, 0.5);
        for t in 0..3 {
            input.y[t] = f.y[(i * 3 + t) * 7..(i * 3 + t + 1) * 7]
                .try_into()
                .unwrap();
        }
        let mut out = Path::default();
        crate::predict::cv::ConstantVelocity
            .predict(&input, &mut out)
            .unwrap();
        for (k, p) in out.poses().iter().enumerate() {
            for j in 0..7 {
                assert!(
                    (p[j] - pred[(i * 7 + k) * 7 + j]).abs() < 1e-5,
                    "sample {i} step {k}"
                );
            }
        }
    }
}

#[test]
fn random_sampling_stays_in_the_observed_range_and_depends_on_the_seed() {
    let f = arcs(50, 2);
    let a = RandomSampling { seed: 1 }.predict(&f);
    let b = RandomSampling { seed: 2 }.predict(&f);
    assert_ne!(a, b);
    assert_eq!(a, RandomSampling { seed: 1 }.predict(&f));
    for i in 0..f.n {
        let y = |t: usize, j: usize| f.y[(i * 3 + t) * 7 + j];
        let last = |j: usize| y(2, j);
        for j in 0..7 {
            let (d1, d2) = (y(1, j) - y(0, j), y(2, j) - y(1, j));
            let (lo, hi) = (d1.min(d2), d1.max(d2));
            for k in 1..=7 {
                let v = a[(i * 7 + k - 1) * 7 + j] - last(j);
                assert!(
                    v >= k as f32 * lo - 1e-3 && v <= k as f32 * hi + 1e-3,
                    "sample {i} step {k} value {j}"
                );
            }
        }
    }
}

#[test]
fn gpr_learns_curved_walks_that_constant_velocity_misses() {
    let (train, test) = (arcs(400, 3), arcs(100, 4));
    let mut gpr = Gpr::new(300);
    gpr.fit(&train, &FitOptions::default(), &mut |_| {})
        .unwrap();
    let g = score(&gpr.predict(&test), &test);
    let cv = score(&ConstantVelocity.predict(&test), &test);
    assert!(
        g.e_mse < 0.2 * cv.e_mse,
        "GPR E-MSE {} vs constant velocity {}",
        g.e_mse,
        cv.e_mse
    );
    // Too few samples is an error, not a panic.
    assert!(
        Gpr::new(10)
            .fit(&arcs(3, 5), &FitOptions::default(), &mut |_| {})
            .is_err()
    );
}

/// A predictor that always says the same path (or fails).
struct Fixed(Option<Path>);

impl Predictor for Fixed {
    fn name(&self) -> &'static str {
        "fixed"
    }
    fn predict(
        &mut self,
        _: &ModelInput,
        out: &mut Path,
    ) -> Result<(), crate::predict::PredictError> {
        *out = self
            .0
            .ok_or(crate::predict::PredictError::BadInput("no path"))?;
        Ok(())
    }
}

#[test]
fn an_ensemble_averages_positions_and_orientations_and_fails_with_any_member() {
    use crate::train::eval::Mean;
    let (h, q) = (std::f32::consts::FRAC_1_SQRT_2, 0.5f32.sqrt());
    let mut a = Path {
        len: 2,
        ..Path::default()
    };
    a.poses[0] = [1.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0];
    a.poses[1] = [2.0, 0.0, 4.0, 0.0, h, 0.0, h];
    let mut b = a;
    b.poses[0][..3].copy_from_slice(&[3.0, 0.2, 0.0]);
    // The same rotation as a's second pose, written on the other hemisphere.
    b.poses[1] = [0.0, 0.0, 0.0, 0.0, -q, 0.0, -q];
    let input = ModelInput::zeroed(3, 2, 0.5);
    let mut out = Path::default();
    Mean(vec![Fixed(Some(a)), Fixed(Some(b))])
        .predict(&input, &mut out)
        .unwrap();
    assert_eq!(out.len, 2);
    let near = |x: &[f32], y: &[f32]| x.iter().zip(y).all(|(p, q)| (p - q).abs() < 1e-6);
    assert!(
        near(&out.poses[0], &[2.0, 0.1, 1.0, 0.0, 0.0, 0.0, 1.0]),
        "{:?}",
        out.poses[0]
    );
    assert!(
        near(&out.poses[1], &[1.0, 0.0, 2.0, 0.0, h, 0.0, h]),
        "{:?}",
        out.poses[1]
    );
    assert!(
        Mean(vec![Fixed(Some(a)), Fixed(None)])
            .predict(&input, &mut out)
            .is_err()
    );
    assert!(Mean(Vec::<Fixed>::new()).predict(&input, &mut out).is_err());
}
