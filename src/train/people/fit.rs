//! The people forecaster's MLP in burn and its training: Adam on the mean
//! distance per forecast step, samples drawn afresh every epoch (new noise,
//! new history cut), exported as `model::people::PeopleFile`. Runs take a
//! minute or two, so a stopped run starts again rather than resuming.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::{AutodiffModule, Module, Param};
use burn::nn::{Linear, LinearConfig};
use burn::optim::{AdamConfig, GradientsParams, Optimizer};
use burn::tensor::activation::relu;
use burn::tensor::backend::{AutodiffBackend as AutodiffBackendT, Backend as BackendT};
use burn::tensor::{Tensor, TensorData};

use super::harvest::{Fixed, Harvested};
use super::samples::{Draw, Raw, draw};
use crate::forecast::FORECAST_STEPS;
use crate::model::people::{INPUTS, OUTPUTS, PeopleFile, PeopleSpec, bias_name, weight_name};
use crate::model::{Norm, Tensor as FileTensor};
use crate::sim::world::rng::Rng;

/// The loss: mean Euclidean distance per step (ADE-like), or mean squared error.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PeopleLoss {
    Distance,
    Mse,
}

impl PeopleLoss {
    pub fn parse(name: &str) -> Result<PeopleLoss, String> {
        match name {
            "distance" | "ade" => Ok(PeopleLoss::Distance),
            "mse" => Ok(PeopleLoss::Mse),
            other => Err(format!("unknown --loss `{other}` (distance, mse)")),
        }
    }
}

/// What a training run is.
#[derive(Clone, Debug)]
pub struct PeopleConfig {
    pub hidden: Vec<u32>,
    pub epochs: usize,
    pub batch: usize,
    pub lr: f64,
    pub lr_final: Option<f64>,
    pub noise: f32,
    pub mirror: bool,
    pub loss: PeopleLoss,
    pub seed: u64,
    /// Export the epoch with the lowest validation loss (else the last).
    pub select: bool,
}

#[derive(Module, Debug)]
pub struct Mlp<B: BackendT> {
    pub hidden: Vec<Linear<B>>,
    pub head: Linear<B>,
}

impl<B: BackendT> Mlp<B> {
    /// burn's default initialisation for the hidden layers, a zero head
    /// (constant velocity).
    pub fn new(hidden: &[u32], dev: &burn::tensor::Device<B>) -> Mlp<B> {
        let mut cols = INPUTS;
        let mut layers = Vec::new();
        for &h in hidden {
            layers.push(LinearConfig::new(cols, h as usize).init(dev));
            cols = h as usize;
        }
        let mut head = LinearConfig::new(cols, OUTPUTS).init(dev);
        head.weight = Param::from_tensor(Tensor::zeros([cols, OUTPUTS], dev));
        head.bias = Some(Param::from_tensor(Tensor::zeros([OUTPUTS], dev)));
        Mlp {
            hidden: layers,
            head,
        }
    }

    /// Normalised inputs `[b, INPUTS]` to the head's raw outputs `[b, OUTPUTS]`.
    pub fn forward(&self, x: Tensor<B, 2>) -> Tensor<B, 2> {
        let mut h = x;
        for l in &self.hidden {
            h = relu(l.forward(h));
        }
        self.head.forward(h)
    }
}

fn values<B: BackendT, const D: usize>(t: Tensor<B, D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .to_vec::<f32>()
        .unwrap_or_default()
}

/// The model as a `PeopleFile` (f32): burn's `[in][out]` weights are
/// `[out][in]` in the file.
pub fn export<B: BackendT>(
    m: &Mlp<B>,
    hidden: &[u32],
    norm_in: &Norm,
    out_scale: &[f32],
    provenance: String,
) -> PeopleFile {
    let mut tensors = std::collections::BTreeMap::new();
    for (i, l) in m.hidden.iter().chain(std::iter::once(&m.head)).enumerate() {
        let [cols, rows] = l.weight.val().dims();
        let w = values(l.weight.val());
        let mut t = vec![0.0; rows * cols];
        for c in 0..cols {
            for r in 0..rows {
                t[r * cols + c] = w[c * rows + r];
            }
        }
        tensors.insert(
            weight_name(i),
            FileTensor::F32 {
                shape: vec![rows as u32, cols as u32],
                data: t,
            },
        );
        let b = l.bias.as_ref().map_or(vec![0.0; rows], |b| values(b.val()));
        tensors.insert(
            bias_name(i),
            FileTensor::F32 {
                shape: vec![rows as u32],
                data: b,
            },
        );
    }
    PeopleFile {
        spec: PeopleSpec {
            hidden: hidden.to_vec(),
        },
        norm_in: norm_in.clone(),
        out_scale: out_scale.to_vec(),
        tensors,
        provenance,
    }
}

/// Draws every sample of `raw` once: inputs `[n][INPUTS]`, targets `[n][OUTPUTS]`.
pub fn draw_all(raw: &[Raw], how: Draw, seed: u64) -> (Vec<f32>, Vec<f32>) {
    let mut rng = Rng::new(seed);
    let mut x = Vec::with_capacity(raw.len() * INPUTS);
    let mut y = Vec::with_capacity(raw.len() * OUTPUTS);
    for r in raw {
        let d = draw(r, how, &mut rng);
        x.extend_from_slice(&d.x);
        y.extend_from_slice(&d.y);
    }
    (x, y)
}

/// Per-column mean and std of `[n][dim]` rows (std at least `floor`).
pub fn column_stats(v: &[f32], dim: usize, floor: f32) -> Norm {
    let n = (v.len() / dim).max(1) as f64;
    let mut mean = vec![0.0f64; dim];
    let mut sq = vec![0.0f64; dim];
    for row in v.chunks_exact(dim) {
        for (j, &a) in row.iter().enumerate() {
            mean[j] += a as f64;
            sq[j] += a as f64 * a as f64;
        }
    }
    let mean: Vec<f64> = mean.iter().map(|m| m / n).collect();
    let std = sq
        .iter()
        .zip(&mean)
        .map(|(s, m)| ((s / n - m * m).max(0.0).sqrt() as f32).max(floor))
        .collect();
    Norm {
        mean: mean.iter().map(|&m| m as f32).collect(),
        std,
    }
}

/// The loss of a batch: `head` raw `[b, OUTPUTS]`, `y` metres.
fn batch_loss<B: BackendT>(
    head: Tensor<B, 2>,
    y: Tensor<B, 2>,
    scale: Tensor<B, 2>,
    loss: PeopleLoss,
) -> Tensor<B, 1> {
    let [b, _] = head.dims();
    let d = head * scale - y;
    match loss {
        PeopleLoss::Mse => d.powf_scalar(2.0).mean(),
        PeopleLoss::Distance => {
            let sq = d
                .powf_scalar(2.0)
                .reshape([b, FORECAST_STEPS, 2])
                .sum_dim(2);
            // The ε keeps the gradient finite at a perfect prediction.
            (sq + 1e-6).sqrt().mean()
        }
    }
}

struct Batcher<'a> {
    x: &'a [f32],
    y: &'a [f32],
    norm: &'a Norm,
}

impl Batcher<'_> {
    fn tensors<B: BackendT>(
        &self,
        idx: &[usize],
        dev: &burn::tensor::Device<B>,
    ) -> (Tensor<B, 2>, Tensor<B, 2>) {
        let mut x = Vec::with_capacity(idx.len() * INPUTS);
        let mut y = Vec::with_capacity(idx.len() * OUTPUTS);
        for &i in idx {
            let row = &self.x[i * INPUTS..(i + 1) * INPUTS];
            x.extend(
                row.iter()
                    .zip(self.norm.mean.iter().zip(&self.norm.std))
                    .map(|(v, (m, s))| (v - m) / s),
            );
            y.extend_from_slice(&self.y[i * OUTPUTS..(i + 1) * OUTPUTS]);
        }
        let b = idx.len();
        (
            Tensor::from_data(TensorData::new(x, [b, INPUTS]), dev),
            Tensor::from_data(TensorData::new(y, [b, OUTPUTS]), dev),
        )
    }
}

fn mean_loss<B: BackendT>(
    m: &Mlp<B>,
    data: &Batcher,
    scale: &Tensor<B, 2>,
    loss: PeopleLoss,
    dev: &burn::tensor::Device<B>,
) -> f64 {
    let n = data.y.len() / OUTPUTS;
    let (mut sum, mut count) = (0.0, 0usize);
    let idx: Vec<usize> = (0..n).collect();
    for c in idx.chunks(2048) {
        let (x, y) = data.tensors::<B>(c, dev);
        let l: f32 = burn::tensor::ElementConversion::elem(
            batch_loss(m.forward(x), y, scale.clone(), loss).into_scalar(),
        );
        sum += l as f64 * c.len() as f64;
        count += c.len();
    }
    if count == 0 {
        f64::NAN
    } else {
        sum / count as f64
    }
}

/// One epoch's figures.
#[derive(Clone, Copy, Debug)]
pub struct PeopleEpoch {
    pub epoch: usize,
    pub train_loss: f64,
    pub val_loss: f64,
    pub seconds: f64,
}

/// The result of a run: the f32 file, and every epoch's figures.
pub struct Trained {
    pub file: PeopleFile,
    pub log: Vec<PeopleEpoch>,
    pub chosen_epoch: usize,
}

/// Trains on `train` (drawn afresh each epoch), scoring `val` (drawn once,
/// the same noise) after each epoch; on the backend `super::super::selected_backend`
/// names. `describe` is the provenance's account of the data.
pub fn train(
    cfg: &PeopleConfig,
    train: &[Raw],
    val: &[Raw],
    extra: &Harvested,
    describe: &str,
    on_epoch: &mut dyn FnMut(&PeopleEpoch),
) -> Result<Trained, String> {
    match super::super::selected_backend()? {
        super::super::BackendKind::NdArray => {
            train_on::<super::super::AutodiffBackend>(cfg, train, val, extra, describe, on_epoch)
        }
        #[cfg(feature = "train-tch")]
        super::super::BackendKind::Tch => {
            train_on::<super::super::TchAutodiff>(cfg, train, val, extra, describe, on_epoch)
        }
    }
}

/// `draw_all` of `raw` followed by the fixed samples of `extra`, each
/// mirrored at random when `mirror` (seeded by `seed`).
fn with_fixed(raw: &[Raw], how: Draw, seed: u64, extra: &Fixed) -> (Vec<f32>, Vec<f32>) {
    let (mut x, mut y) = draw_all(raw, how, seed);
    let (x0, y0) = (x.len(), y.len());
    x.extend_from_slice(&extra.x);
    y.extend_from_slice(&extra.y);
    if how.mirror {
        let mut rng = Rng::new(seed ^ 0x4841_5256);
        for (xi, yi) in x[x0..]
            .chunks_exact_mut(INPUTS)
            .zip(y[y0..].chunks_exact_mut(OUTPUTS))
        {
            if rng.chance(0.5) {
                super::harvest::mirror(xi, yi);
            }
        }
    }
    (x, y)
}

fn train_on<B: AutodiffBackendT>(
    cfg: &PeopleConfig,
    train: &[Raw],
    val: &[Raw],
    extra: &Harvested,
    describe: &str,
    on_epoch: &mut dyn FnMut(&PeopleEpoch),
) -> Result<Trained, String> {
    if train.is_empty() && extra.train.is_empty() {
        return Err("no training samples".into());
    }
    if cfg.epochs == 0 || cfg.batch == 0 {
        return Err("--epochs and the batch must be at least 1".into());
    }
    let how = Draw {
        noise: cfg.noise,
        mirror: cfg.mirror,
    };
    let epoch_seed = |e: usize| cfg.seed ^ (e as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    // Normalisation from the first epoch's draw.
    let (x0, y0) = with_fixed(train, how, epoch_seed(0), &extra.train);
    let norm_in = column_stats(&x0, INPUTS, 1e-2);
    let out_scale = column_stats(&y0, OUTPUTS, 1e-3).std;
    let (vx, vy) = with_fixed(
        val,
        Draw {
            noise: cfg.noise,
            mirror: false,
        },
        cfg.seed ^ 0x005E_ED0F_7A11,
        &extra.val,
    );
    let dev = burn::tensor::Device::<B>::default();
    B::seed(&dev, cfg.seed);
    let mut model = Mlp::<B>::new(&cfg.hidden, &dev);
    let mut optim = AdamConfig::new().init::<B, Mlp<B>>();
    let scale_of = |d: &burn::tensor::Device<B::InnerBackend>| {
        Tensor::<B::InnerBackend, 2>::from_data(TensorData::new(out_scale.clone(), [1, OUTPUTS]), d)
    };
    let scale = Tensor::<B, 2>::from_data(TensorData::new(out_scale.clone(), [1, OUTPUTS]), &dev);
    let n = train.len() + extra.train.len();
    let batches = n.div_ceil(cfg.batch);
    let total = cfg.epochs * batches;
    let mut log = Vec::new();
    let mut best: Option<(f64, usize, PeopleFile)> = None;
    let provenance = |epoch: usize| {
        format!(
            "egonav-train people-train: MLP {INPUTS}-{}-{OUTPUTS}, {} train samples ({}), epoch {epoch} of {}{}, batch {}, Adam lr {}{}, {:?} loss, noise {}, mirror {}, seed {}",
            cfg.hidden
                .iter()
                .map(|h| h.to_string())
                .collect::<Vec<_>>()
                .join("-"),
            n,
            describe,
            cfg.epochs,
            if cfg.select {
                " (lowest validation loss)"
            } else {
                ""
            },
            cfg.batch,
            cfg.lr,
            cfg.lr_final
                .map_or(String::new(), |e| format!(" (cosine to {e})")),
            cfg.loss,
            cfg.noise,
            cfg.mirror,
            cfg.seed
        )
    };
    for epoch in 0..cfg.epochs {
        let t0 = Instant::now();
        let (x, y) = if epoch == 0 {
            (x0.clone(), y0.clone())
        } else {
            with_fixed(train, how, epoch_seed(epoch), &extra.train)
        };
        let data = Batcher {
            x: &x,
            y: &y,
            norm: &norm_in,
        };
        let order = crate::train::fit::shuffled(n, cfg.seed, epoch);
        let mut sum = 0.0;
        for (bi, idx) in order.chunks(cfg.batch).enumerate() {
            let (bx, by) = data.tensors::<B>(idx, &dev);
            let l = batch_loss(model.forward(bx), by, scale.clone(), cfg.loss);
            let v: f32 = burn::tensor::ElementConversion::elem(l.clone().into_scalar());
            if !v.is_finite() {
                return Err(format!("epoch {epoch}: the loss is {v}"));
            }
            sum += v as f64 * idx.len() as f64;
            let grads = GradientsParams::from_grads(l.backward(), &model);
            let lr =
                crate::train::fit::cosine_lr(cfg.lr, cfg.lr_final, epoch * batches + bi, total);
            model = optim.step(lr, model, grads);
        }
        let valid = model.valid();
        let idev = burn::tensor::Device::<B::InnerBackend>::default();
        let vdata = Batcher {
            x: &vx,
            y: &vy,
            norm: &norm_in,
        };
        let val_loss = mean_loss(&valid, &vdata, &scale_of(&idev), cfg.loss, &idev);
        let e = PeopleEpoch {
            epoch: epoch + 1,
            train_loss: sum / n as f64,
            val_loss,
            seconds: t0.elapsed().as_secs_f64(),
        };
        on_epoch(&e);
        log.push(e);
        let better = best.as_ref().is_none_or(|b| val_loss < b.0);
        if (cfg.select && better) || (!cfg.select && epoch + 1 == cfg.epochs) {
            let f = export(
                &valid,
                &cfg.hidden,
                &norm_in,
                &out_scale,
                provenance(epoch + 1),
            );
            best = Some((val_loss, epoch + 1, f));
        }
    }
    let (_, chosen_epoch, file) = best.ok_or("no epoch trained")?;
    file.validate()?;
    Ok(Trained {
        file,
        log,
        chosen_epoch,
    })
}

/// Writes a run's outputs: `model.egm` (f32), `model-int8.egm`, `log.csv`.
pub fn save_run(dir: &Path, t: &Trained) -> Result<(PathBuf, PathBuf), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut csv = String::from("epoch,train_loss,val_loss,seconds\n");
    for e in &t.log {
        csv += &format!(
            "{},{:.5},{:.5},{:.2}\n",
            e.epoch, e.train_loss, e.val_loss, e.seconds
        );
    }
    let log = dir.join("log.csv");
    std::fs::File::create(&log)
        .and_then(|mut f| f.write_all(csv.as_bytes()))
        .map_err(|e| format!("{}: {e}", log.display()))?;
    let (f32p, i8p) = (dir.join("model.egm"), dir.join("model-int8.egm"));
    t.file.save(&f32p).map_err(|e| e.to_string())?;
    // The int8 file last: its presence means the run is done.
    t.file.quantized().save(&i8p).map_err(|e| e.to_string())?;
    Ok((f32p, i8p))
}
