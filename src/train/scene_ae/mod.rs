//! The scene autoencoders (paper §IV-A: one per map kind, trained on the
//! maps alone, before and apart from the trajectory model), in burn. It must
//! not import the engine, the runtime or the trajectory model.
//!
//! The encoder is, operation for operation, `model::scene::SceneEncoder`:
//! the same input channels (`Input::write_cell`) in the same HWC layout, each
//! 3×3 stride-2 convolution as a gather of its patches (`[ky][kx][in]`)
//! times a `[9·in][out]` matrix (the runtime's weight layout as it is), then
//! dense to k; so [`SceneAe::export`] hands the runtime exactly what was
//! trained. (burn-ndarray's own conv2d trains ~10× slower than this.) The
//! decoder, training only, is two dense layers, code → 512 → every cell:
//! semantics → class logits under cross-entropy; depth → scaled metres under
//! L1 over the cells with a return, plus a no-return logit under binary
//! cross-entropy.
//!
//! [`encode_samples`] turns a dataset's maps into codes with the *runtime*
//! encoder, so the trajectory model trains on the codes the board computes.

use std::collections::HashSet;
use std::hash::{Hash, Hasher};
use std::time::Instant;

use burn::module::{AutodiffModule, Module};
use burn::nn::{Linear, LinearConfig};
use burn::optim::adaptor::OptimizerAdaptor;
use burn::optim::{Adam, AdamConfig, GradientsParams, Optimizer};
use burn::tensor::activation::{log_softmax, relu, softplus};
use burn::tensor::backend::Backend as BackendT;
use burn::tensor::{Tensor, TensorData};

use super::{AutodiffBackend, Backend};
use crate::data::{Sample, SceneSeq};
use crate::frame::{DEPTH_NONE, DEPTH_UNIT_M, SceneMap, SemanticClass};
use crate::model::random::SplitMix;
use crate::model::scene::{
    DEFAULT_CHANNELS, DEFAULT_CODE_DIM, DEFAULT_DEPTH_SCALE, EncoderScratch, Input, Layer, MapKind,
    NoReturn, SceneEncoder, conv_out,
};

mod codes;
pub use codes::*;

/// One autoencoder's shape and training settings.
#[derive(Clone, Debug, PartialEq)]
pub struct AeConfig {
    pub input: Input,
    pub width: u8,
    pub height: u8,
    /// Output channels of the encoder's 3×3 stride-2 convolutions.
    pub channels: Vec<u16>,
    pub code_dim: usize,
    /// Width of the decoder's hidden layer.
    pub hidden: usize,
    pub batch: usize,
    pub lr: f64,
    pub seed: u64,
}

impl AeConfig {
    pub fn new(kind: MapKind, width: u8, height: u8) -> AeConfig {
        let input = match kind {
            MapKind::Semantics => Input::OneHot {
                classes: SemanticClass::COUNT,
            },
            MapKind::Depth => Input::Depth {
                scale: DEFAULT_DEPTH_SCALE,
                no_return: NoReturn::Channel,
            },
        };
        AeConfig {
            input,
            width,
            height,
            channels: DEFAULT_CHANNELS.to_vec(),
            code_dim: DEFAULT_CODE_DIM,
            hidden: 512,
            batch: 64,
            lr: 2e-3,
            seed: 1,
        }
    }

    pub(crate) fn kind(&self) -> MapKind {
        self.input.kind()
    }

    /// Spatial size after each convolution, the input first.
    fn sizes(&self) -> Vec<[usize; 2]> {
        let mut v = vec![[self.height as usize, self.width as usize]];
        for _ in &self.channels {
            let [h, w] = *v.last().unwrap();
            v.push([conv_out(h, 3, 2, 1), conv_out(w, 3, 2, 1)]);
        }
        v
    }

    /// Decoder output channels: class logits, or depth value + no-return logit.
    fn out_channels(&self) -> usize {
        match self.input {
            Input::OneHot { classes } => classes as usize,
            Input::Depth { .. } => 2,
        }
    }
}

/// The network; `cfg` carries what is not a parameter.
#[derive(Module, Debug)]
pub struct AeNet<B: BackendT> {
    /// Each 3×3 stride-2 convolution as a dense layer over its gathered
    /// patches: weight `[ky·kx·in][out]`, the runtime's layout as it is.
    pub enc: Vec<Linear<B>>,
    pub code: Linear<B>,
    pub hidden: Linear<B>,
    pub out: Linear<B>,
    pub(crate) in_h: usize,
    pub(crate) in_w: usize,
    pub(crate) out_c: usize,
}

/// For every output position and kernel tap (`[oy][ox][ky][kx]`), the input
/// cell it reads (`iy·w + ix`), or `h·w` (an appended zero cell) in the padding.
fn patch_index(h: usize, w: usize) -> Vec<i64> {
    let (oh, ow) = (conv_out(h, 3, 2, 1), conv_out(w, 3, 2, 1));
    let mut v = Vec::with_capacity(oh * ow * 9);
    for oy in 0..oh {
        for ox in 0..ow {
            for ky in 0..3 {
                for kx in 0..3 {
                    let (iy, ix) = ((oy * 2 + ky).wrapping_sub(1), (ox * 2 + kx).wrapping_sub(1));
                    v.push(if iy < h && ix < w {
                        (iy * w + ix) as i64
                    } else {
                        (h * w) as i64
                    });
                }
            }
        }
    }
    v
}

impl<B: BackendT> AeNet<B> {
    pub(crate) fn new(cfg: &AeConfig, dev: &burn::tensor::Device<B>) -> AeNet<B> {
        assert!(!cfg.channels.is_empty(), "at least one convolution");
        let sizes = cfg.sizes();
        let mut chans = vec![cfg.input.channels()];
        chans.extend(cfg.channels.iter().map(|&c| c as usize));
        let enc = chans
            .windows(2)
            .map(|c| LinearConfig::new(9 * c[0], c[1]).init(dev))
            .collect();
        let [top_h, top_w] = *sizes.last().unwrap();
        let flat = top_h * top_w * chans.last().unwrap();
        let (in_h, in_w, out_c) = (cfg.height as usize, cfg.width as usize, cfg.out_channels());
        AeNet {
            enc,
            code: LinearConfig::new(flat, cfg.code_dim).init(dev),
            hidden: LinearConfig::new(cfg.code_dim, cfg.hidden).init(dev),
            out: LinearConfig::new(cfg.hidden, in_h * in_w * out_c).init(dev),
            in_h,
            in_w,
            out_c,
        }
    }

    /// `[batch, H·W, C]` input channels (HWC, as the runtime) → `[batch, code_dim]`.
    pub(crate) fn encode(&self, x: Tensor<B, 3>) -> Tensor<B, 2> {
        let dev = x.device();
        let (mut x, mut h, mut w) = (x, self.in_h, self.in_w);
        for l in &self.enc {
            let [b, hw, c] = x.dims();
            let (oh, ow) = (conv_out(h, 3, 2, 1), conv_out(w, 3, 2, 1));
            let idx = Tensor::<B, 1, burn::tensor::Int>::from_data(
                TensorData::new(patch_index(h, w), [oh * ow * 9]),
                &dev,
            );
            let padded = Tensor::cat(vec![x, Tensor::zeros([b, 1, c], &dev)], 1);
            debug_assert_eq!(hw, h * w);
            // [b, oh·ow·9, c] row-major is [b, oh·ow, (ky, kx, c)].
            let patches = padded.select(1, idx).reshape([b, oh * ow, 9 * c]);
            x = relu(l.forward(patches));
            (h, w) = (oh, ow);
        }
        let [b, n, c] = x.dims();
        self.code.forward(x.reshape([b, n * c]))
    }

    /// Codes → `[batch, H·W, out_channels]` logits / values.
    pub(crate) fn decode(&self, code: Tensor<B, 2>) -> Tensor<B, 3> {
        let b = code.dims()[0];
        self.out.forward(relu(self.hidden.forward(code))).reshape([
            b,
            self.in_h * self.in_w,
            self.out_c,
        ])
    }
}

/// A batch of maps as the network's input and targets.
pub(crate) struct Batch<B: BackendT> {
    /// `[b, H·W, C]`, the runtime's input channels.
    pub x: Tensor<B, 3>,
    /// Semantics: one-hot `[b, H·W, classes]`. Depth: scaled metres `[b, H·W, 1]` (0 at no return).
    pub target: Tensor<B, 3>,
    /// Depth only: 1 where no return, `[b, H·W, 1]`.
    pub none: Option<Tensor<B, 3>>,
}

/// Builds a batch; maps must have the config's size and valid cells.
pub(crate) fn batch<B: BackendT>(
    cfg: &AeConfig,
    maps: &[&SceneMap],
    dev: &burn::tensor::Device<B>,
) -> Result<Batch<B>, String> {
    let (h, w) = (cfg.height as usize, cfg.width as usize);
    let (hw, c, b) = (h * w, cfg.input.channels(), maps.len());
    let mut x = vec![0f32; b * hw * c];
    let depth = matches!(cfg.input, Input::Depth { .. });
    let n = if depth { b * hw } else { 0 };
    let (mut val, mut none) = (vec![0f32; n], vec![0f32; n]);
    for (m, map) in maps.iter().enumerate() {
        if map.width != cfg.width || map.height != cfg.height || map.cells.len() != hw {
            return Err(format!(
                "{}x{} map, the {} autoencoder takes {w}x{h}",
                map.width,
                map.height,
                cfg.kind().name()
            ));
        }
        for (i, &v) in map.cells.iter().enumerate() {
            let at = m * hw + i;
            cfg.input.write_cell(v, &mut x[at * c..(at + 1) * c])?;
            if let Input::Depth { scale, .. } = cfg.input {
                if v == DEPTH_NONE {
                    none[at] = 1.0;
                } else {
                    val[at] = v as f32 * DEPTH_UNIT_M * scale;
                }
            }
        }
    }
    let x = Tensor::<B, 3>::from_data(TensorData::new(x, [b, hw, c]), dev);
    Ok(if depth {
        Batch {
            x,
            target: Tensor::from_data(TensorData::new(val, [b, hw, 1]), dev),
            none: Some(Tensor::from_data(TensorData::new(none, [b, hw, 1]), dev)),
        }
    } else {
        Batch {
            target: x.clone(),
            x,
            none: None,
        }
    })
}

/// Reconstruction loss of a batch (mean per cell).
pub(crate) fn loss<B: BackendT>(net: &AeNet<B>, bt: &Batch<B>) -> Tensor<B, 1> {
    let out = net.decode(net.encode(bt.x.clone()));
    let [b, hw, c] = out.dims();
    match &bt.none {
        None => (bt.target.clone() * log_softmax(out, 2))
            .sum_dim(2)
            .mean()
            .neg(),
        Some(none) => {
            let v = out.clone().slice([0..b, 0..hw, 0..1]);
            let z = out.slice([0..b, 0..hw, 1..c]);
            let hit = none.clone().neg().add_scalar(1.0);
            let n_hit = hit.clone().sum().clamp_min(1.0);
            let l1 = ((v - bt.target.clone()).abs() * hit).sum() / n_hit;
            let bce = (softplus(z.clone(), 1.0) - none.clone() * z).mean();
            l1 + bce
        }
    }
}

/// Reconstruction quality on some maps.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Recon {
    pub maps: usize,
    /// Semantics: share of cells whose class is reconstructed.
    pub accuracy: f64,
    /// Depth: mean absolute error in metres over cells with a return in both.
    pub depth_mae_m: f64,
    /// Depth: share of cells whose return / no-return is reconstructed.
    pub(crate) none_accuracy: f64,
}

impl Recon {
    /// One line for logs.
    pub fn summary(&self, kind: MapKind) -> String {
        match kind {
            MapKind::Semantics => format!(
                "pixel accuracy {:.2}% on {} maps",
                100.0 * self.accuracy,
                self.maps
            ),
            MapKind::Depth => format!(
                "depth MAE {:.3} m, no-return accuracy {:.2}% on {} maps",
                self.depth_mae_m,
                100.0 * self.none_accuracy,
                self.maps
            ),
        }
    }
}

#[derive(Default)]
struct Tally {
    cells: u64,
    right: u64,
    err_m: f64,
    hits: u64,
}

impl Tally {
    fn add(&mut self, kind: MapKind, truth: u8, pred_class: u8, pred_none: bool, pred_m: f32) {
        self.cells += 1;
        match kind {
            MapKind::Semantics => self.right += (truth == pred_class) as u64,
            MapKind::Depth => {
                let none = truth == DEPTH_NONE;
                self.right += (none == pred_none) as u64;
                if !none && !pred_none {
                    self.err_m += (truth as f32 * DEPTH_UNIT_M - pred_m).abs() as f64;
                    self.hits += 1;
                }
            }
        }
    }
    fn recon(&self, kind: MapKind, maps: usize) -> Recon {
        let acc = self.right as f64 / self.cells.max(1) as f64;
        match kind {
            MapKind::Semantics => Recon {
                maps,
                accuracy: acc,
                ..Recon::default()
            },
            MapKind::Depth => Recon {
                maps,
                none_accuracy: acc,
                depth_mae_m: self.err_m / self.hits.max(1) as f64,
                ..Recon::default()
            },
        }
    }
}

/// A trained (or training) autoencoder.
pub struct SceneAe<B: BackendT> {
    pub cfg: AeConfig,
    pub net: AeNet<B>,
}

impl<B: BackendT> SceneAe<B> {
    pub(crate) fn new(cfg: AeConfig, dev: &burn::tensor::Device<B>) -> Self {
        SceneAe {
            net: AeNet::new(&cfg, dev),
            cfg,
        }
    }

    /// Codes of some maps, `[n][code_dim]` (the burn side of the runtime's `encode`).
    pub fn codes(&self, maps: &[&SceneMap]) -> Result<Vec<Vec<f32>>, String> {
        let dev = burn::tensor::Device::<B>::default();
        let mut out = Vec::with_capacity(maps.len());
        for chunk in maps.chunks(256) {
            let bt = batch::<B>(&self.cfg, chunk, &dev)?;
            let v = values(self.net.encode(bt.x));
            out.extend(v.chunks(self.cfg.code_dim).map(|c| c.to_vec()));
        }
        Ok(out)
    }

    /// Mean reconstruction loss over some maps.
    pub fn loss_on(&self, maps: &[&SceneMap]) -> Result<f64, String> {
        let dev = burn::tensor::Device::<B>::default();
        let (mut sum, mut n) = (0f64, 0usize);
        for chunk in maps.chunks(256) {
            let bt = batch::<B>(&self.cfg, chunk, &dev)?;
            sum += values(loss(&self.net, &bt))[0] as f64 * chunk.len() as f64;
            n += chunk.len();
        }
        Ok(sum / n.max(1) as f64)
    }

    /// Reconstruction figures (argmax class; no return where the logit > 0).
    pub fn reconstruct(&self, maps: &[&SceneMap]) -> Result<Recon, String> {
        let dev = burn::tensor::Device::<B>::default();
        let kind = self.cfg.kind();
        let hw = self.cfg.width as usize * self.cfg.height as usize;
        let oc = self.cfg.out_channels();
        let scale = match self.cfg.input {
            Input::Depth { scale, .. } => scale,
            Input::OneHot { .. } => 1.0,
        };
        let mut t = Tally::default();
        for chunk in maps.chunks(256) {
            let bt = batch::<B>(&self.cfg, chunk, &dev)?;
            let out = values(self.net.decode(self.net.encode(bt.x)));
            for (m, map) in chunk.iter().enumerate() {
                let o = &out[m * oc * hw..(m + 1) * oc * hw];
                for (i, &truth) in map.cells.iter().enumerate() {
                    let at = |ch: usize| o[i * oc + ch];
                    let class = (0..oc)
                        .max_by(|&a, &b| at(a).total_cmp(&at(b)))
                        .unwrap_or(0) as u8;
                    let (pred_none, pred_m) = if oc == 2 {
                        (at(1) > 0.0, at(0) / scale)
                    } else {
                        (false, 0.0)
                    };
                    t.add(kind, truth, class, pred_none, pred_m);
                }
            }
        }
        Ok(t.recon(kind, maps.len()))
    }

    /// The encoder half for the runtime.
    pub fn export(&self, provenance: String) -> SceneEncoder {
        let mut layers = Vec::new();
        for l in &self.net.enc {
            let w = l.weight.val();
            let [k, oc] = w.dims();
            let bias = l
                .bias
                .as_ref()
                .map_or_else(|| vec![0.0; oc], |b| values(b.val()));
            // Already [ky][kx][in][out].
            layers.push(Layer::Conv {
                in_ch: (k / 9) as u16,
                out_ch: oc as u16,
                kernel: 3,
                stride: 2,
                pad: 1,
                relu: true,
                weight: values(w),
                bias,
            });
        }
        let w = self.net.code.weight.val();
        let [ni, no] = w.dims();
        let bias = self
            .net
            .code
            .bias
            .as_ref()
            .map_or_else(|| vec![0.0; no], |b| values(b.val()));
        layers.push(Layer::Dense {
            inputs: ni as u32,
            outputs: no as u32,
            relu: false,
            weight: values(w),
            bias,
        });
        SceneEncoder {
            width: self.cfg.width,
            height: self.cfg.height,
            input: self.cfg.input,
            layers,
            code_dim: self.cfg.code_dim as u32,
            provenance,
        }
    }
}

fn values<B: BackendT, const D: usize>(t: Tensor<B, D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .to_vec::<f32>()
        .unwrap_or_default()
}

/// Adam on the reconstruction loss, a batch at a time.
pub struct AeTrainer {
    pub ae: SceneAe<AutodiffBackend>,
    optim: OptimizerAdaptor<Adam, AeNet<AutodiffBackend>, AutodiffBackend>,
    dev: burn::tensor::Device<AutodiffBackend>,
}

impl AeTrainer {
    pub fn new(cfg: AeConfig) -> AeTrainer {
        let dev = Default::default();
        AutodiffBackend::seed(&dev, cfg.seed);
        let ae = SceneAe::new(cfg, &dev);
        AeTrainer {
            ae,
            optim: AdamConfig::new().init(),
            dev,
        }
    }

    /// Starts the decoder's output bias at the per-cell prior of `maps` (class
    /// log-frequencies; mean scaled metres and no-return log-odds), so training
    /// begins at the per-cell baseline and spends its steps on what the code
    /// adds. Call before the first step.
    pub fn set_prior(&mut self, maps: &[&SceneMap]) {
        let cfg = &self.ae.cfg;
        let (hw, oc) = (cfg.width as usize * cfg.height as usize, cfg.out_channels());
        let mut counts = vec![0f64; hw * oc];
        let (mut sum_v, mut n_maps) = (vec![0f64; hw], 0f64);
        for m in maps.iter().filter(|m| m.cells.len() == hw) {
            n_maps += 1.0;
            for (i, &c) in m.cells.iter().enumerate() {
                match cfg.input {
                    Input::OneHot { .. } if (c as usize) < oc => counts[i * oc + c as usize] += 1.0,
                    Input::Depth { scale, .. } if c != DEPTH_NONE => {
                        counts[i * oc] += 1.0;
                        sum_v[i] += (c as f32 * DEPTH_UNIT_M * scale) as f64;
                    }
                    Input::Depth { .. } => counts[i * oc + 1] += 1.0,
                    _ => {}
                }
            }
        }
        if n_maps == 0.0 {
            return;
        }
        let mut bias = vec![0f32; hw * oc];
        for i in 0..hw {
            let c = &counts[i * oc..(i + 1) * oc];
            match cfg.input {
                Input::OneHot { .. } => {
                    for k in 0..oc {
                        bias[i * oc + k] = ((c[k] + 0.5) / (n_maps + 0.5 * oc as f64)).ln() as f32;
                    }
                }
                Input::Depth { .. } => {
                    bias[i * oc] = (sum_v[i] / c[0].max(1.0)) as f32;
                    bias[i * oc + 1] = ((c[1] + 0.5) / (c[0] + 0.5)).ln() as f32;
                }
            }
        }
        let t =
            Tensor::<AutodiffBackend, 1>::from_data(TensorData::new(bias, [hw * oc]), &self.dev);
        self.ae.net.out.bias = Some(burn::module::Param::from_tensor(t));
    }

    /// One optimiser step on these maps; returns the batch loss before it.
    pub fn step(&mut self, maps: &[&SceneMap]) -> Result<f64, String> {
        let bt = batch::<AutodiffBackend>(&self.ae.cfg, maps, &self.dev)?;
        let l = loss(&self.ae.net, &bt);
        let v = values(l.clone())[0] as f64;
        let grads = GradientsParams::from_grads(l.backward(), &self.ae.net);
        self.ae.net = self.optim.step(self.ae.cfg.lr, self.ae.net.clone(), grads);
        Ok(v)
    }

    /// One pass over `maps` in a seeded shuffled order; mean batch loss.
    pub fn epoch(&mut self, maps: &[&SceneMap], epoch: usize) -> Result<f64, String> {
        let mut rng =
            SplitMix(self.ae.cfg.seed ^ (epoch as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let mut order: Vec<usize> = (0..maps.len()).collect();
        for i in (1..order.len()).rev() {
            order.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
        let (mut sum, mut n) = (0f64, 0usize);
        let mut chunk = Vec::with_capacity(self.ae.cfg.batch);
        for idx in order.chunks(self.ae.cfg.batch.max(1)) {
            chunk.clear();
            chunk.extend(idx.iter().map(|&i| maps[i]));
            sum += self.step(&chunk)? * idx.len() as f64;
            n += idx.len();
        }
        Ok(sum / n.max(1) as f64)
    }

    /// The inference copy.
    pub fn valid(&self) -> SceneAe<Backend> {
        SceneAe {
            cfg: self.ae.cfg.clone(),
            net: self.ae.net.valid(),
        }
    }
}

/// Progress of [`train_scene_encoders`], once per epoch.
#[derive(Clone, Debug)]
pub struct AeEpoch {
    pub kind: MapKind,
    pub epoch: usize,
    pub epochs: usize,
    pub train_loss: f64,
    /// On the held-out maps.
    pub(crate) held_out: Recon,
    pub seconds: f64,
}

impl AeEpoch {
    pub fn line(&self) -> String {
        format!(
            "{} autoencoder epoch {}/{}: loss {:.4}, held-out {} ({:.1} s)",
            self.kind.name(),
            self.epoch,
            self.epochs,
            self.train_loss,
            self.held_out.summary(self.kind),
            self.seconds
        )
    }
}

/// Trains one autoencoder for `epochs` on `fit`, scoring `held` after each
/// epoch; returns it with the last held-out figures.
pub fn fit_autoencoder(
    cfg: AeConfig,
    fit: &[&SceneMap],
    held: &[&SceneMap],
    epochs: usize,
    mut on_epoch: impl FnMut(&AeEpoch),
) -> Result<(SceneAe<Backend>, Recon), String> {
    let kind = cfg.kind();
    let mut tr = AeTrainer::new(cfg);
    tr.set_prior(fit);
    let mut last = Recon::default();
    for e in 0..epochs {
        let start = Instant::now();
        let l = tr.epoch(fit, e)?;
        let seconds = start.elapsed().as_secs_f64();
        let valid = tr.valid();
        if !held.is_empty() {
            last = valid.reconstruct(held)?;
        }
        on_epoch(&AeEpoch {
            kind,
            epoch: e + 1,
            epochs,
            train_loss: l,
            held_out: last,
            seconds,
        });
    }
    Ok((tr.valid(), last))
}

/// Trains one autoencoder per map kind in `kinds` the training samples carry
/// maps of (on their distinct maps, at most `max_maps` of them, 5% held out
/// for the progress figures), and returns the runtime encoders.
pub fn train_scene_encoders(
    train: &[Sample],
    kinds: &[MapKind],
    code_dim: usize,
    epochs: usize,
    max_maps: usize,
    mut on_epoch: impl FnMut(&AeEpoch),
) -> Result<(Option<SceneEncoder>, Option<SceneEncoder>), String> {
    let mut out = [None, None];
    for (slot, kind) in [MapKind::Semantics, MapKind::Depth].into_iter().enumerate() {
        if !kinds.contains(&kind) {
            continue;
        }
        let mut maps = distinct_maps(train, kind);
        if maps.is_empty() {
            continue;
        }
        let (w, h) = (maps[0].width, maps[0].height);
        maps.retain(|m| m.width == w && m.height == h);
        // Spread over the whole set, then cap.
        let mut rng = SplitMix(0x5CE_E4E);
        for i in (1..maps.len()).rev() {
            maps.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
        if max_maps > 0 {
            maps.truncate(max_maps);
        }
        let hold = (maps.len() / 20)
            .clamp(1, 1000)
            .min(maps.len().saturating_sub(1));
        let (held, fit) = maps.split_at(hold);
        let cfg = AeConfig {
            code_dim,
            ..AeConfig::new(kind, w, h)
        };
        let (ae, last) = fit_autoencoder(cfg, fit, held, epochs, &mut on_epoch)?;
        let base = per_cell_baseline(kind, fit, held);
        let prov = format!(
            "egonav-train scene autoencoder ({}) on {} distinct {w}x{h} maps, {epochs} epochs, batch {}, Adam lr {}; held-out {} (per-cell baseline: {})",
            kind.name(),
            fit.len(),
            ae.cfg.batch,
            ae.cfg.lr,
            last.summary(kind),
            base.summary(kind)
        );
        let enc = ae.export(prov);
        enc.validate()?;
        out[slot] = Some(enc);
    }
    let [s, d] = out;
    Ok((s, d))
}
