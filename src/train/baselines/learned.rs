//! What the learned baselines share: training-set statistics, batches, the
//! Adam loop on the L2 loss and batched prediction.
//!
//! Every network maps normalised inputs (Y first, then each modality,
//! `[batch, t_obs, dim]`) to the normalised *displacement* of each future
//! pose from the last observed one, `[batch, t_pred, 7]`. Predicting the
//! offset rather than the pose leaves the network only the motion to learn,
//! and one target space makes the baselines' losses comparable.

use burn::module::AutodiffModule;
use burn::optim::{AdamConfig, GradientsParams, Optimizer};
use burn::tensor::backend::Backend as BackendT;
use burn::tensor::{ElementConversion, Tensor, TensorData};

use super::FitOptions;
use crate::model::Norm;
use crate::train::features::Features;
use crate::train::fit::shuffled;
use crate::train::{AutodiffBackend, Backend};

/// A network from normalised inputs to normalised displacements.
pub(crate) trait Net<B: BackendT> {
    fn forward(&self, inputs: &[Tensor<B, 3>]) -> Tensor<B, 3>;
}

/// Input widths of the streams: Y, then each modality.
pub(crate) fn stream_dims(f: &Features) -> Vec<usize> {
    let mut d = vec![7];
    d.extend_from_slice(&f.dims);
    d
}

/// Training-set normalisation, kept for prediction.
#[derive(Clone, Debug)]
pub(crate) struct Stats {
    pub y: Norm,
    pub mods: Vec<Norm>,
    /// Of the displacements `target[k] - y[t_obs - 1]`.
    pub(crate) disp: Norm,
    pub t_obs: usize,
    pub t_pred: usize,
}

impl Stats {
    pub(crate) fn of(f: &Features) -> Stats {
        let (y, mods) = f.norms();
        let disp = Features::norm_of(&displacements(f, &(0..f.n).collect::<Vec<_>>()), 7);
        Stats {
            y,
            mods,
            disp,
            t_obs: f.t_obs,
            t_pred: f.t_pred,
        }
    }

    /// Whether `f` has the streams these statistics were taken on.
    pub(crate) fn fits(&self, f: &Features) -> bool {
        (f.t_obs, f.t_pred) == (self.t_obs, self.t_pred)
            && f.dims.len() == self.mods.len()
            && f.dims
                .iter()
                .zip(&self.mods)
                .all(|(&d, n)| n.mean.len() == d)
    }
}

/// Last observed pose of sample `i`.
fn last(f: &Features, i: usize) -> &[f32] {
    let o = (i * f.t_obs + f.t_obs - 1) * 7;
    &f.y[o..o + 7]
}

/// Raw displacements of samples `idx`: `[idx.len()][t_pred][7]` flat.
fn displacements(f: &Features, idx: &[usize]) -> Vec<f32> {
    let per = f.t_pred * 7;
    let mut out = Vec::with_capacity(idx.len() * per);
    for &i in idx {
        let l = last(f, i);
        for (j, v) in f.target[i * per..(i + 1) * per].iter().enumerate() {
            out.push(v - l[j % 7]);
        }
    }
    out
}

fn inputs<B: BackendT>(
    f: &Features,
    idx: &[usize],
    s: &Stats,
    dev: &B::Device,
) -> Vec<Tensor<B, 3>> {
    let b = idx.len();
    let t = |v: Vec<f32>, dim: usize| {
        Tensor::<B, 3>::from_data(TensorData::new(v, [b, f.t_obs, dim]), dev)
    };
    let mut x = vec![t(Features::gather(&f.y, f.t_obs, 7, idx, &s.y), 7)];
    for ((data, &dim), n) in f.mods.iter().zip(&f.dims).zip(&s.mods) {
        x.push(t(Features::gather(data, f.t_obs, dim, idx, n), dim));
    }
    x
}

fn targets<B: BackendT>(f: &Features, idx: &[usize], s: &Stats, dev: &B::Device) -> Tensor<B, 3> {
    let d: Vec<f32> = displacements(f, idx)
        .chunks_exact(7)
        .flat_map(|r| (0..7).map(|k| (r[k] - s.disp.mean[k]) / s.disp.std[k]))
        .collect();
    Tensor::from_data(TensorData::new(d, [idx.len(), f.t_pred, 7]), dev)
}

/// Adam on the mean squared error of the normalised displacements, seeded
/// shuffled mini-batches, one `progress` line per epoch. Returns the
/// inference copy of the trained network.
pub(crate) fn train<M>(
    mut model: M,
    f: &Features,
    s: &Stats,
    opts: &FitOptions,
    name: &str,
    progress: &mut dyn FnMut(&str),
) -> Result<M::InnerModule, String>
where
    M: AutodiffModule<AutodiffBackend> + Net<AutodiffBackend>,
{
    if f.n == 0 {
        return Err(format!("{name}: no training samples"));
    }
    let dev = Default::default();
    let mut optim = AdamConfig::new().init::<AutodiffBackend, M>();
    for epoch in 0..opts.epochs {
        let (mut sum, mut seen) = (0f64, 0usize);
        for idx in shuffled(f.n, opts.seed, epoch).chunks(opts.batch.max(1)) {
            let x = inputs::<AutodiffBackend>(f, idx, s, &dev);
            let loss = (model.forward(&x) - targets::<AutodiffBackend>(f, idx, s, &dev))
                .powf_scalar(2.0)
                .mean();
            let l: f64 = loss.clone().into_scalar().elem();
            if !l.is_finite() {
                return Err(format!("{name}: loss diverged in epoch {}", epoch + 1));
            }
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optim.step(opts.lr, model, grads);
            sum += l * idx.len() as f64;
            seen += idx.len();
        }
        progress(&format!(
            "{name}: epoch {}/{}, loss {:.5}",
            epoch + 1,
            opts.epochs,
            sum / seen as f64
        ));
    }
    Ok(model.valid())
}

/// Raw future poses `[n][t_pred][7]` flat: the network's displacements added
/// to the last observed pose; not fitted, every future pose is the last
/// observed one. Panics on features of other streams than fitted on.
pub(crate) fn predict<N: Net<Backend>>(net: Option<&(N, Stats)>, f: &Features) -> Vec<f32> {
    let mut out = Vec::with_capacity(f.n * f.t_pred * 7);
    let all: Vec<usize> = (0..f.n).collect();
    let dev = Default::default();
    if let Some((_, s)) = net {
        assert!(
            s.fits(f),
            "predicting on other streams (or horizons) than the baseline was fitted on"
        );
    }
    for idx in all.chunks(512) {
        let disp = match net {
            Some((net, s)) => {
                let d = net
                    .forward(&inputs::<Backend>(f, idx, s, &dev))
                    .into_data()
                    .convert::<f32>();
                d.into_vec::<f32>()
                    .expect("f32 data")
                    .chunks_exact(7)
                    .flat_map(|r| (0..7).map(|k| r[k] * s.disp.std[k] + s.disp.mean[k]))
                    .collect()
            }
            None => vec![0.0; idx.len() * f.t_pred * 7],
        };
        for (&i, d) in idx.iter().zip(disp.chunks_exact(f.t_pred * 7)) {
            let l = last(f, i);
            out.extend(d.iter().enumerate().map(|(j, v)| v + l[j % 7]));
        }
    }
    out
}
