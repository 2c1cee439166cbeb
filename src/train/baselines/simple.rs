//! The rule-based and kernel baselines: constant velocity (the runtime's
//! fallback itself, run on features), the paper's random sampling of past differences,
//! and Gaussian process regression from the past path to the future one.

use nalgebra::{DMatrix, DVector};

use super::{Baseline, FitOptions};
use crate::model::random::SplitMix;
use crate::predict::{self, MAX_OBS, MAX_PRED, ModelInput, Path, Predictor};
use crate::train::features::Features;

/// The runtime's fallback (`predict::cv::ConstantVelocity`) on every
/// sample: one implementation, so the tables' constant-velocity row is what
/// the device does.
pub(crate) struct ConstantVelocity;

impl Baseline for ConstantVelocity {
    fn name(&self) -> String {
        "constant velocity".into()
    }
    fn fit(&mut self, _: &Features, _: &FitOptions, _: &mut dyn FnMut(&str)) -> Result<(), String> {
        Ok(())
    }
    /// A sample the runtime cannot take (more ticks than its window holds,
    /// non-finite poses) comes out as NaN poses.
    fn predict(&self, f: &Features) -> Vec<f32> {
        let mut out = Vec::with_capacity(f.n * f.t_pred * 7);
        let mut path = Path::default();
        let ok = f.t_obs <= MAX_OBS && f.t_pred <= MAX_PRED;
        for i in 0..f.n {
            let mut input = ModelInput::zeroed(f.t_obs, f.t_pred, 0.5);
            if ok {
                for t in 0..f.t_obs {
                    input.y[t] = pose(f, i, t).try_into().expect("7 values");
                }
            }
            match (ok, predict::cv::ConstantVelocity.predict(&input, &mut path)) {
                (true, Ok(())) => path.poses().iter().for_each(|p| out.extend_from_slice(p)),
                _ => out.resize(out.len() + f.t_pred * 7, f32::NAN),
            }
        }
        out
    }
}

fn pose(f: &Features, i: usize, t: usize) -> &[f32] {
    let o = (i * f.t_obs + t) * 7;
    &f.y[o..o + 7]
}

/// The paper's Section IV-C: each future step adds a difference drawn
/// uniformly, per pose value, between the smallest and largest observed
/// step-to-step differences. Run with ten seeds for the mean ± std.
pub(crate) struct RandomSampling {
    pub seed: u64,
}

impl Baseline for RandomSampling {
    fn name(&self) -> String {
        "random sampling".into()
    }
    fn fit(&mut self, _: &Features, _: &FitOptions, _: &mut dyn FnMut(&str)) -> Result<(), String> {
        Ok(())
    }
    fn predict(&self, f: &Features) -> Vec<f32> {
        let mut rng = SplitMix(self.seed);
        let mut out = Vec::with_capacity(f.n * f.t_pred * 7);
        for i in 0..f.n {
            let (mut lo, mut hi) = ([f32::INFINITY; 7], [f32::NEG_INFINITY; 7]);
            for t in 1..f.t_obs {
                let (a, b) = (pose(f, i, t - 1), pose(f, i, t));
                for j in 0..7 {
                    lo[j] = lo[j].min(b[j] - a[j]);
                    hi[j] = hi[j].max(b[j] - a[j]);
                }
            }
            let mut p: [f32; 7] = pose(f, i, f.t_obs - 1).try_into().expect("7 values");
            for _ in 0..f.t_pred {
                for j in 0..7 {
                    p[j] += lo[j] + 0.5 * (rng.unit() + 1.0) * (hi[j] - lo[j]);
                }
                out.extend_from_slice(&p);
            }
        }
        out
    }
}

/// Gaussian process regression from the observed path (relative to the last
/// observed pose) to the future path (likewise), one GP per output value
/// sharing a squared-exponential kernel on standardised inputs. Exact GPs
/// cost O(m³): it learns from a random subset of `m` training samples, with
/// the length scale and noise picked on a held-out part of the training set.
pub(crate) struct Gpr {
    pub m: usize,
    x_mean: Vec<f64>,
    x_std: Vec<f64>,
    y_mean: Vec<f64>,
    xs: DMatrix<f64>,
    alpha: DMatrix<f64>,
    length: f64,
}

impl Gpr {
    pub(crate) fn new(m: usize) -> Self {
        Gpr {
            m,
            x_mean: vec![],
            x_std: vec![],
            y_mean: vec![],
            xs: DMatrix::zeros(0, 0),
            alpha: DMatrix::zeros(0, 0),
            length: 1.0,
        }
    }

    fn input(f: &Features, i: usize) -> Vec<f64> {
        let last = pose(f, i, f.t_obs - 1);
        (0..f.t_obs - 1)
            .flat_map(|t| {
                pose(f, i, t)
                    .iter()
                    .zip(last)
                    .map(|(a, b)| (a - b) as f64)
                    .collect::<Vec<_>>()
            })
            .collect()
    }

    fn output(f: &Features, i: usize) -> Vec<f64> {
        let last = pose(f, i, f.t_obs - 1);
        let per = f.t_pred * 7;
        f.target[i * per..(i + 1) * per]
            .iter()
            .enumerate()
            .map(|(j, v)| (v - last[j % 7]) as f64)
            .collect()
    }

    fn standard(&self, x: &[f64]) -> DVector<f64> {
        DVector::from_iterator(
            x.len(),
            x.iter()
                .enumerate()
                .map(|(j, v)| (v - self.x_mean[j]) / self.x_std[j]),
        )
    }

    fn kernel(a: &DVector<f64>, b: &DVector<f64>, length: f64) -> f64 {
        (-(a - b).norm_squared() / (2.0 * length * length)).exp()
    }

    /// Solves for the weights on `rows` with `length` and `noise`; None if not positive definite.
    fn solve(
        xs: &[DVector<f64>],
        ys: &DMatrix<f64>,
        length: f64,
        noise: f64,
    ) -> Option<DMatrix<f64>> {
        let m = xs.len();
        let k = DMatrix::from_fn(m, m, |r, c| {
            Self::kernel(&xs[r], &xs[c], length) + if r == c { noise } else { 0.0 }
        });
        Some(k.cholesky()?.solve(ys))
    }

    fn mean_at(
        &self,
        x: &DVector<f64>,
        xs: &DMatrix<f64>,
        alpha: &DMatrix<f64>,
        length: f64,
    ) -> DVector<f64> {
        let k = DVector::from_iterator(
            xs.ncols(),
            xs.column_iter()
                .map(|c| Self::kernel(x, &c.into_owned(), length)),
        );
        alpha.tr_mul(&k)
    }
}

impl Baseline for Gpr {
    fn name(&self) -> String {
        "Gaussian process regression".into()
    }

    fn fit(
        &mut self,
        train: &Features,
        opts: &FitOptions,
        progress: &mut dyn FnMut(&str),
    ) -> Result<(), String> {
        if train.n < 4 {
            return Err(format!(
                "GPR needs at least 4 training samples, got {}",
                train.n
            ));
        }
        let order = crate::train::fit::shuffled(train.n, opts.seed, 0);
        // Held-out quarter (at most 500) for the hyper-parameters; m fit points.
        let n_val = (train.n / 4).min(500);
        let (val, rest) = order.split_at(n_val);
        let fit_idx = &rest[..rest.len().min(self.m)];
        let dim_x = (train.t_obs - 1) * 7;
        let xs_raw: Vec<Vec<f64>> = fit_idx.iter().map(|&i| Self::input(train, i)).collect();
        self.x_mean = (0..dim_x)
            .map(|j| xs_raw.iter().map(|x| x[j]).sum::<f64>() / xs_raw.len() as f64)
            .collect();
        self.x_std = (0..dim_x)
            .map(|j| {
                let v = xs_raw
                    .iter()
                    .map(|x| (x[j] - self.x_mean[j]).powi(2))
                    .sum::<f64>()
                    / xs_raw.len() as f64;
                v.sqrt().max(1e-6)
            })
            .collect();
        let per = train.t_pred * 7;
        let ys_raw: Vec<Vec<f64>> = fit_idx.iter().map(|&i| Self::output(train, i)).collect();
        self.y_mean = (0..per)
            .map(|j| ys_raw.iter().map(|y| y[j]).sum::<f64>() / ys_raw.len() as f64)
            .collect();
        let ys = DMatrix::from_fn(ys_raw.len(), per, |r, c| ys_raw[r][c] - self.y_mean[c]);
        let xs: Vec<DVector<f64>> = xs_raw.iter().map(|x| self.standard(x)).collect();
        let y_var = ys.iter().map(|v| v * v).sum::<f64>() / ys.len().max(1) as f64;
        let mut best: Option<(f64, f64, DMatrix<f64>)> = None;
        for length in [0.5, 1.0, 2.0, 4.0] {
            for rel_noise in [1e-3, 1e-2, 1e-1] {
                // Only noise / signal variance matters for the posterior mean.
                let Some(alpha) = Self::solve(&xs, &ys, length, rel_noise) else {
                    continue;
                };
                let xs_m = DMatrix::from_columns(&xs);
                let err: f64 = val
                    .iter()
                    .map(|&i| {
                        let mu = self.mean_at(
                            &self.standard(&Self::input(train, i)),
                            &xs_m,
                            &alpha,
                            length,
                        );
                        let truth = Self::output(train, i);
                        (0..per)
                            .map(|j| (mu[j] + self.y_mean[j] - truth[j]).powi(2))
                            .sum::<f64>()
                    })
                    .sum();
                progress(&format!(
                    "GPR length {length} noise {rel_noise}: held-out squared error {:.4e} (output variance {y_var:.3e})",
                    err / (val.len() * per).max(1) as f64
                ));
                if best.as_ref().is_none_or(|b| err < b.0) {
                    best = Some((err, length, alpha));
                }
            }
        }
        let (_, length, alpha) =
            best.ok_or("GPR: the kernel matrix was never positive definite")?;
        self.length = length;
        self.alpha = alpha;
        self.xs = DMatrix::from_columns(&xs);
        Ok(())
    }

    fn predict(&self, f: &Features) -> Vec<f32> {
        let per = f.t_pred * 7;
        let mut out = Vec::with_capacity(f.n * per);
        for i in 0..f.n {
            let last = pose(f, i, f.t_obs - 1);
            if self.alpha.nrows() == 0 {
                out.extend((0..per).map(|j| last[j % 7]));
                continue;
            }
            let mu = self.mean_at(
                &self.standard(&Self::input(f, i)),
                &self.xs,
                &self.alpha,
                self.length,
            );
            out.extend((0..per).map(|j| (mu[j] + self.y_mean[j]) as f32 + last[j % 7]));
        }
        out
    }
}
