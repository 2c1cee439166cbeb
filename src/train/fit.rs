//! The training loop: Adam on the L2 loss of the greedy 7-step decode, a run
//! directory (config, CSV log, checkpoint) that a stopped run resumes from,
//! and the export of the result: the last epoch's model, or, given a
//! validation set, the epoch's with the lowest validation loss (early
//! stopping; it only guards against what the validation set can see).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::{AutodiffModule, Module};
use burn::optim::{AdamConfig, GradientsParams, Optimizer};
use burn::record::{BinBytesRecorder, BinFileRecorder, FullPrecisionSettings, Recorder};
use burn::tensor::backend::{AutodiffBackend as AutodiffBackendT, Backend as BackendT};
use burn::tensor::{Tensor, TensorData};
use serde::{Deserialize, Serialize};

use super::export::export;
use super::features::Features;
use super::model::Cxa;
use super::{AutodiffBackend, Backend, BackendKind};
use crate::model::random::SplitMix;
use crate::model::{ModelFile, ModelSpec, Norm};

/// Everything that defines a run (saved as `config.toml` in the run directory).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub spec: ModelSpec,
    pub epochs: usize,
    pub batch: usize,
    pub lr: f64,
    /// Cosine decay from `lr` to this over all the run's batches; None: constant.
    #[serde(default)]
    pub lr_final: Option<f64>,
    #[serde(default = "Loss::unrecorded")]
    pub loss: Loss,
    pub seed: u64,
    /// Dropout on every residual branch and the embeddings, in training only.
    #[serde(default)]
    pub dropout: f64,
    /// What the data was, for the model's provenance: each dataset's name and
    /// the hash of its manifest (`cli::DataSet::describe`), never a path.
    pub data: String,
}

/// Where the L2 loss is measured. The default (raw) is defined here once;
/// the command line's `--loss` default is its [`Loss::name`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Loss {
    /// On the normalised outputs (each pose value divided by its training
    /// std): a quaternion component that barely varies weighs as much as a
    /// position in metres.
    Normalised,
    /// In the outputs' own units (metres, quaternion components): the
    /// quantity E-MSE measures, dominated by positions.
    #[default]
    Raw,
    /// The walking-plane distance (metres, what ADE measures) plus the raw
    /// L2 of height and orientation: L2 spends the model on the few large
    /// errors (turns), ADE weighs every step alike.
    Distance,
}

impl Loss {
    pub const ALL: [Loss; 3] = [Loss::Raw, Loss::Normalised, Loss::Distance];

    /// The name `--loss` and `config.toml` use.
    pub fn name(self) -> &'static str {
        match self {
            Loss::Normalised => "normalised",
            Loss::Raw => "raw",
            Loss::Distance => "distance",
        }
    }

    /// A `--loss` value (`normalized` accepted too).
    pub fn parse(name: &str) -> Result<Loss, String> {
        match name {
            "normalized" => Ok(Loss::Normalised),
            _ => Loss::ALL
                .into_iter()
                .find(|l| l.name() == name)
                .ok_or_else(|| format!("unknown --loss `{name}` (raw, normalised, distance)")),
        }
    }

    /// The loss of a `config.toml` written before the key existed (13 Dec
    /// 2026): those runs trained on normalised outputs. Not a default for
    /// new runs, so that resuming one keeps its loss.
    fn unrecorded() -> Loss {
        Loss::Normalised
    }
}

impl TrainConfig {
    /// The learning rate at batch `i` of `n`.
    pub(crate) fn lr_at(&self, i: usize, n: usize) -> f64 {
        cosine_lr(self.lr, self.lr_final, i, n)
    }
}

/// The learning rate at batch `i` of `n`: cosine decay from `lr` to `end`,
/// or constant without an end (the people trainer's schedule too).
pub(crate) fn cosine_lr(lr: f64, end: Option<f64>, i: usize, n: usize) -> f64 {
    match end {
        Some(end) if n > 1 => {
            let f = (i.min(n) as f64 / (n - 1) as f64).min(1.0);
            end + (lr - end) * 0.5 * (1.0 + (std::f64::consts::PI * f).cos())
        }
        _ => lr,
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct State {
    epochs_done: usize,
    norm_y: Norm,
    norm: Vec<Norm>,
    /// The epoch with the lowest validation loss so far, and that loss (its
    /// weights are the `best` checkpoint).
    #[serde(default)]
    best: Option<(usize, f64)>,
}

/// One epoch's figures (the training loss: L2 in `TrainConfig::loss` units).
#[derive(Clone, Copy, Debug)]
pub struct EpochLog {
    pub epoch: usize,
    pub train_loss: f64,
    pub(crate) test_loss: Option<f64>,
    pub val_loss: Option<f64>,
    pub seconds: f64,
    pub(crate) samples_per_s: f64,
}

pub fn batch_tensors<B: burn::tensor::backend::Backend>(
    f: &Features,
    idx: &[usize],
    norm_y: &Norm,
    norm: &[Norm],
    dev: &burn::tensor::Device<B>,
) -> (Vec<Tensor<B, 3>>, Tensor<B, 3>) {
    let b = idx.len();
    let t = |v: Vec<f32>, rows: usize, dim: usize| {
        Tensor::<B, 3>::from_data(TensorData::new(v, [b, rows, dim]), dev)
    };
    let mut inputs = vec![t(
        Features::gather(&f.y, f.t_obs, 7, idx, norm_y),
        f.t_obs,
        7,
    )];
    for ((data, &dim), n) in f.mods.iter().zip(&f.dims).zip(norm) {
        inputs.push(t(
            Features::gather(data, f.t_obs, dim, idx, n),
            f.t_obs,
            dim,
        ));
    }
    let target = t(
        Features::gather(&f.target, f.t_pred, 7, idx, norm_y),
        f.t_pred,
        7,
    );
    (inputs, target)
}

/// The L2 loss of normalised predictions against normalised targets, in
/// normalised or raw units.
pub fn l2<B: burn::tensor::backend::Backend>(
    pred: Tensor<B, 3>,
    target: Tensor<B, 3>,
    loss: Loss,
    norm_y: &Norm,
) -> Tensor<B, 1> {
    let d = pred - target;
    let raw = |d: Tensor<B, 3>| {
        let std = Tensor::<B, 1>::from_data(TensorData::new(norm_y.std.clone(), [7]), &d.device())
            .reshape([1, 1, 7]);
        d * std
    };
    match loss {
        Loss::Normalised => d.powf_scalar(2.0).mean(),
        Loss::Raw => raw(d).powf_scalar(2.0).mean(),
        Loss::Distance => {
            let d = raw(d);
            let [b, t, _] = d.dims();
            let sq = d.powf_scalar(2.0);
            let xz = sq.clone().slice([0..b, 0..t, 0..1]) + sq.clone().slice([0..b, 0..t, 2..3]);
            // The ε keeps the gradient finite at a perfect prediction.
            let dist = (xz + 1e-6).sqrt().mean();
            dist + sq.clone().slice([0..b, 0..t, 1..2]).mean() * (1.0 / 7.0)
                + sq.slice([0..b, 0..t, 3..7]).mean() * (4.0 / 7.0)
        }
    }
}

/// Mean loss of a model on a whole feature set.
pub fn loss_on<B: burn::tensor::backend::Backend>(
    m: &Cxa<B>,
    f: &Features,
    norm_y: &Norm,
    norm: &[Norm],
    batch: usize,
    loss: Loss,
) -> f64 {
    let dev = burn::tensor::Device::<B>::default();
    let (mut sum, mut n) = (0f64, 0usize);
    let all: Vec<usize> = (0..f.n).collect();
    for idx in all.chunks(batch.max(1)) {
        let (x, y) = batch_tensors::<B>(f, idx, norm_y, norm, &dev);
        let e = l2(m.forward(&x), y, loss, norm_y).into_scalar();
        sum += burn::tensor::ElementConversion::elem::<f64>(e) * idx.len() as f64;
        n += idx.len();
    }
    if n == 0 { f64::NAN } else { sum / n as f64 }
}

/// `0..n` in a seeded random order, different for every epoch.
pub fn shuffled(n: usize, seed: u64, epoch: usize) -> Vec<usize> {
    let mut rng = SplitMix(seed ^ (epoch as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let mut v: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        v.swap(i, j);
    }
    v
}

/// Wall-clock seconds of the parts of training steps, summed (the bench's split).
#[derive(Clone, Copy, Debug, Default)]
pub struct StepTimes {
    /// Gathering and normalising the batch, and making its tensors.
    pub batch: f64,
    /// The forward pass and the loss (read back, which waits for it).
    pub forward: f64,
    /// The backward pass and the gradients' collection.
    pub backward: f64,
    /// The Adam step.
    pub optim: f64,
}

impl StepTimes {
    pub fn total(&self) -> f64 {
        self.batch + self.forward + self.backward + self.optim
    }
}

/// One Adam step on the samples `idx` of `f`; returns the model and the
/// batch's loss. With `times`, each part's wall-clock time is added to it.
#[allow(clippy::too_many_arguments)]
pub fn train_step<B: AutodiffBackendT, O: Optimizer<Cxa<B>, B>>(
    model: Cxa<B>,
    optim: &mut O,
    f: &Features,
    idx: &[usize],
    norm_y: &Norm,
    norm: &[Norm],
    loss: Loss,
    lr: f64,
    dev: &burn::tensor::Device<B>,
    times: Option<&mut StepTimes>,
) -> (Cxa<B>, f64) {
    let t0 = Instant::now();
    let (x, y) = batch_tensors::<B>(f, idx, norm_y, norm, dev);
    let t1 = Instant::now();
    let loss = l2(model.forward(&x), y, loss, norm_y);
    let l: f64 = burn::tensor::ElementConversion::elem(loss.clone().into_scalar());
    let t2 = Instant::now();
    let grads = GradientsParams::from_grads(loss.backward(), &model);
    let t3 = Instant::now();
    let model = optim.step(lr, model, grads);
    if let Some(t) = times {
        // The step is eager on the CPU backends; read one value back so an
        // asynchronous backend is timed to the end of the step. (`[0..1]` is
        // burn's one-dimension slice, not a one-element array of ranges.)
        #[allow(clippy::single_range_in_vec_init)]
        let _ = model
            .head
            .bias
            .as_ref()
            .map(|b| b.val().slice([0..1]).into_data());
        let t4 = Instant::now();
        t.batch += (t1 - t0).as_secs_f64();
        t.forward += (t2 - t1).as_secs_f64();
        t.backward += (t3 - t2).as_secs_f64();
        t.optim += (t4 - t3).as_secs_f64();
    }
    (model, l)
}

/// A model moved between backends through its record (full precision:
/// the values are bit for bit the same).
pub(crate) fn to_backend<A: BackendT, B: BackendT>(
    m: Cxa<A>,
    spec: &ModelSpec,
    dev: &burn::tensor::Device<B>,
) -> Cxa<B> {
    let rec = BinBytesRecorder::<FullPrecisionSettings>::default();
    let drop = m.drop.clone();
    let bytes = rec
        .record(m.into_record(), ())
        .expect("a model record serialises");
    let mut out = Cxa::<B>::new(spec, dev)
        .load_record(rec.load(bytes, dev).expect("the record just written loads"));
    out.drop = drop;
    out
}

/// The untrained model of `spec` for `seed`, on `B`: initialised on ndarray
/// (what the seed has always meant), then moved to `B` when `B` is another
/// backend (which is then seeded too, for dropout).
pub fn init_model<B: AutodiffBackendT>(
    spec: &ModelSpec,
    seed: u64,
    dev: &burn::tensor::Device<B>,
) -> Cxa<B> {
    use std::any::TypeId;
    if TypeId::of::<B>() == TypeId::of::<AutodiffBackend>() {
        B::seed(dev, seed);
        return Cxa::<B>::new(spec, dev);
    }
    let ndev = burn::tensor::Device::<Backend>::default();
    Backend::seed(&ndev, seed);
    let m = Cxa::<Backend>::new(spec, &ndev);
    B::seed(dev, seed);
    to_backend(m, spec, dev)
}

/// The model a fine-tuning run starts from (`train --init`): an f32 model
/// file, which carries everything a run needs in one checked file (spec,
/// normalisation, weights, scene encoders), where a run's checkpoint needs
/// its `config.toml`, `state.toml` and `scene-encoders.postcard` beside it
/// and the shipped model has no run directory at all.
#[derive(Clone, Debug)]
pub(crate) struct Init {
    pub file: ModelFile,
    /// What the provenance calls it: the path's last two parts (e.g.
    /// `models/cxa-f32.egm`), not a machine's directories.
    pub name: String,
    /// SHA-256 of the file's bytes.
    pub sha256: String,
}

/// `init.toml` of a fine-tuning run: which model it started from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct InitId {
    name: String,
    sha256: String,
}

impl Init {
    /// Reads `path`: a model file, or a run directory (its `model.egm`).
    /// An int8 file is refused: fine-tuning needs the f32 weights.
    pub(crate) fn load(path: &Path) -> Result<Init, String> {
        let path = if path.is_dir() {
            path.join("model.egm")
        } else {
            path.to_path_buf()
        };
        let bytes = std::fs::read(&path).map_err(|e| format!("--init {}: {e}", path.display()))?;
        let file = ModelFile::from_bytes(&bytes, &path.display().to_string())
            .map_err(|e| format!("--init {e}"))?;
        if file
            .tensors
            .values()
            .any(|t| matches!(t, crate::model::Tensor::I8 { .. }))
        {
            return Err(format!(
                "--init {}: an int8 model; fine-tuning starts from the f32 file the trainer exported",
                path.display()
            ));
        }
        let parts: Vec<String> = path
            .components()
            .rev()
            .take(2)
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect();
        let name = parts.into_iter().rev().collect::<Vec<_>>().join("/");
        Ok(Init {
            file,
            name,
            sha256: super::sha256::hex(&bytes),
        })
    }

    /// The run's architecture must be the init model's; the first key that
    /// differs is the error (with the option that sets it).
    pub(crate) fn check_spec(&self, spec: &ModelSpec) -> Result<(), String> {
        if self.file.spec == *spec {
            return Ok(());
        }
        let (key, theirs, ours) = first_difference(&self.file.spec, spec)
            .unwrap_or_else(|| ("spec".into(), "another".into(), "this".into()));
        // The options that set a spec key (`modalities`, `fusion`, `d_model` ...).
        let option = match key.as_str() {
            "t_obs" | "t_pred" | "code_dim" => String::new(),
            k => format!("; set --{}", k.replace('_', "-")),
        };
        Err(format!(
            "--init {}: its `{key}` is {theirs}, this run's is {ours} (fine-tuning keeps the architecture{option})",
            self.name
        ))
    }

    fn id(&self) -> InitId {
        InitId {
            name: self.name.clone(),
            sha256: self.sha256.clone(),
        }
    }
}

/// The first top-level key whose value differs between two serialisable
/// values, with both values (TOML text); None when they are equal.
pub(crate) fn first_difference<T: Serialize>(a: &T, b: &T) -> Option<(String, String, String)> {
    let table = |v: &T| match toml::Value::try_from(v) {
        Ok(toml::Value::Table(t)) => t,
        _ => toml::map::Map::new(),
    };
    let (ta, tb) = (table(a), table(b));
    let keys: std::collections::BTreeSet<&String> = ta.keys().chain(tb.keys()).collect();
    let show = |v: Option<&toml::Value>| v.map_or("unset".to_string(), |v| v.to_string());
    keys.into_iter()
        .find(|k| ta.get(*k) != tb.get(*k))
        .map(|k| (k.clone(), show(ta.get(k)), show(tb.get(k))))
}

pub struct Run {
    pub dir: PathBuf,
}

impl Run {
    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// A run that has begun (it has a `state.toml`) resumes from its
    /// checkpoint, so it must be asked for with the start it had: the same
    /// `--init` model (by hash, `init.toml`), or none.
    pub(crate) fn check_init(&self, init: Option<&Init>) -> Result<(), String> {
        if !self.path("state.toml").exists() {
            return Ok(());
        }
        let init_path = self.path("init.toml");
        let started: Option<InitId> = match std::fs::read_to_string(&init_path) {
            Ok(t) => Some(toml::from_str(&t).map_err(|e| format!("{}: {e}", init_path.display()))?),
            Err(_) => None,
        };
        let asked = init.map(Init::id);
        if started.as_ref().map(|i| &i.sha256) != asked.as_ref().map(|i| &i.sha256) {
            let say = |i: &Option<InitId>| {
                i.as_ref()
                    .map_or("no --init (from scratch)".to_string(), |i| {
                        format!("--init {} (sha256 {})", i.name, i.sha256)
                    })
            };
            return Err(format!(
                "{}: this run started from {}, not {}; --init applies to a fresh run only",
                self.dir.display(),
                say(&started),
                say(&asked)
            ));
        }
        Ok(())
    }

    /// Trains (or resumes) in the run directory; returns the exported model
    /// file (with `val`, the epoch with the lowest loss on it). Runs on the
    /// backend [`super::selected_backend`] names (ndarray unless told otherwise).
    pub fn train(
        &self,
        cfg: &TrainConfig,
        train: &Features,
        test: Option<&Features>,
        val: Option<&Features>,
        on_epoch: impl FnMut(&EpochLog, usize),
        on_batch: impl FnMut(usize, usize),
    ) -> Result<ModelFile, String> {
        self.train_from(cfg, None, train, test, val, on_epoch, on_batch)
    }

    /// [`Run::train`], a fresh run starting from `init` when given (its
    /// weights and its normalisation, so inputs mean what they meant to it;
    /// a fresh Adam state). A resumed run continues from its checkpoint and
    /// must name the same `init` it started from (`init.toml`).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn train_from(
        &self,
        cfg: &TrainConfig,
        init: Option<&Init>,
        train: &Features,
        test: Option<&Features>,
        val: Option<&Features>,
        on_epoch: impl FnMut(&EpochLog, usize),
        on_batch: impl FnMut(usize, usize),
    ) -> Result<ModelFile, String> {
        match super::selected_backend()? {
            BackendKind::NdArray => {
                self.train_on::<AutodiffBackend>(cfg, init, train, test, val, on_epoch, on_batch)
            }
            #[cfg(feature = "train-tch")]
            BackendKind::Tch => {
                self.train_on::<super::TchAutodiff>(cfg, init, train, test, val, on_epoch, on_batch)
            }
        }
    }

    /// [`Run::train`] on the autodiff backend `B`. The weights are initialised
    /// on ndarray from the seed whatever `B` is (so every backend starts from
    /// the same model), then moved to `B`; checkpoints are backend-independent.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn train_on<B: AutodiffBackendT>(
        &self,
        cfg: &TrainConfig,
        init: Option<&Init>,
        train: &Features,
        test: Option<&Features>,
        val: Option<&Features>,
        mut on_epoch: impl FnMut(&EpochLog, usize),
        mut on_batch: impl FnMut(usize, usize),
    ) -> Result<ModelFile, String> {
        std::fs::create_dir_all(&self.dir).map_err(|e| format!("{}: {e}", self.dir.display()))?;
        let cfg_path = self.path("config.toml");
        let cfg_text = toml::to_string(cfg).map_err(|e| e.to_string())?;
        if cfg_path.exists() {
            let old = std::fs::read_to_string(&cfg_path)
                .map_err(|e| format!("{}: {e}", cfg_path.display()))?;
            let old: TrainConfig =
                toml::from_str(&old).map_err(|e| format!("{}: {e}", cfg_path.display()))?;
            // Resuming only makes sense for the same run; more epochs may be asked for.
            let old = TrainConfig {
                epochs: cfg.epochs,
                ..old
            };
            if old != *cfg {
                let (key, theirs, ours) = first_difference(&old, cfg)
                    .unwrap_or_else(|| ("config".into(), "another".into(), "this".into()));
                return Err(format!(
                    "{}: a different run lives here (its config's `{key}` is {theirs}, this one's {ours}); use another run directory",
                    cfg_path.display()
                ));
            }
        }
        if let Some(i) = init {
            i.check_spec(&cfg.spec)?;
        }
        let state_path = self.path("state.toml");
        let init_path = self.path("init.toml");
        self.check_init(init)?;
        if !state_path.exists() {
            match init {
                Some(i) => std::fs::write(
                    &init_path,
                    toml::to_string(&i.id()).map_err(|e| e.to_string())?,
                )
                .map_err(|e| format!("{}: {e}", init_path.display()))?,
                None => {
                    let _ = std::fs::remove_file(&init_path);
                }
            }
        }
        std::fs::write(&cfg_path, cfg_text).map_err(|e| format!("{}: {e}", cfg_path.display()))?;

        let dev = burn::tensor::Device::<B>::default();
        let recorder = BinFileRecorder::<FullPrecisionSettings>::new();
        let mut model = match init {
            Some(i) => {
                let ndev = burn::tensor::Device::<Backend>::default();
                to_backend::<Backend, B>(
                    super::export::import::<Backend>(&i.file, &ndev)?,
                    &cfg.spec,
                    &dev,
                )
            }
            None => init_model::<B>(&cfg.spec, cfg.seed, &dev),
        }
        .with_dropout(cfg.dropout);
        let mut optim = AdamConfig::new().init::<B, Cxa<B>>();
        let (mut state, resumed) = match std::fs::read_to_string(&state_path) {
            Ok(text) => {
                let st: State =
                    toml::from_str(&text).map_err(|e| format!("{}: {e}", state_path.display()))?;
                model = model
                    .load_file(self.path("checkpoint"), &recorder, &dev)
                    .map_err(|e| format!("checkpoint: {e}"))?;
                let rec = recorder
                    .load(self.path("optimizer"), &dev)
                    .map_err(|e| format!("optimizer state: {e}"))?;
                optim = optim.load_record(rec);
                (st, true)
            }
            Err(_) => {
                let (norm_y, norm) = match init {
                    Some(i) => (i.file.norm_y.clone(), i.file.norm.clone()),
                    None => train.norms(),
                };
                (
                    State {
                        epochs_done: 0,
                        norm_y,
                        norm,
                        best: None,
                    },
                    false,
                )
            }
        };
        let mut log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(self.path("log.csv"))
            .map_err(|e| format!("log: {e}"))?;
        if !resumed {
            let _ = writeln!(
                log,
                "epoch,train_loss,test_loss,seconds,samples_per_s,val_loss"
            );
        }
        for epoch in state.epochs_done..cfg.epochs {
            let start = Instant::now();
            let order = shuffled(train.n, cfg.seed, epoch);
            let (mut sum, mut seen) = (0f64, 0usize);
            let batches = order.len().div_ceil(cfg.batch.max(1));
            for (bi, idx) in order.chunks(cfg.batch.max(1)).enumerate() {
                let lr = cfg.lr_at(epoch * batches + bi, cfg.epochs * batches);
                let l;
                (model, l) = train_step(
                    model,
                    &mut optim,
                    train,
                    idx,
                    &state.norm_y,
                    &state.norm,
                    cfg.loss,
                    lr,
                    &dev,
                    None,
                );
                sum += l * idx.len() as f64;
                seen += idx.len();
                on_batch(bi + 1, batches);
            }
            let secs = start.elapsed().as_secs_f64();
            let valid = model.valid();
            let test_loss = test.map(|t| {
                loss_on::<B::InnerBackend>(&valid, t, &state.norm_y, &state.norm, 512, cfg.loss)
            });
            let val_loss = val.map(|v| {
                loss_on::<B::InnerBackend>(&valid, v, &state.norm_y, &state.norm, 512, cfg.loss)
            });
            let e = EpochLog {
                epoch: epoch + 1,
                train_loss: sum / seen.max(1) as f64,
                test_loss,
                val_loss,
                seconds: secs,
                samples_per_s: seen as f64 / secs,
            };
            let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.6}"));
            let _ = writeln!(
                log,
                "{},{:.6},{},{:.2},{:.1},{}",
                e.epoch,
                e.train_loss,
                opt(e.test_loss),
                e.seconds,
                e.samples_per_s,
                opt(e.val_loss)
            );
            if let Some(v) = val_loss
                && state.best.is_none_or(|(_, b)| v < b)
            {
                valid
                    .clone()
                    .save_file(self.path("best"), &recorder)
                    .map_err(|e| format!("best checkpoint: {e}"))?;
                state.best = Some((epoch + 1, v));
            }
            model
                .clone()
                .save_file(self.path("checkpoint"), &recorder)
                .map_err(|e| format!("checkpoint: {e}"))?;
            recorder
                .record(optim.to_record(), self.path("optimizer"))
                .map_err(|e| format!("optimizer state: {e}"))?;
            state.epochs_done = epoch + 1;
            std::fs::write(
                &state_path,
                toml::to_string(&state).map_err(|e| e.to_string())?,
            )
            .map_err(|e| format!("{}: {e}", state_path.display()))?;
            on_epoch(&e, cfg.epochs);
        }
        let (valid, chosen) = match (val, state.best) {
            (Some(_), Some((epoch, v))) => {
                let dev = burn::tensor::Device::<B::InnerBackend>::default();
                let best = Cxa::<B::InnerBackend>::new(&cfg.spec, &dev)
                    .load_file(self.path("best"), &recorder, &dev)
                    .map_err(|e| format!("best checkpoint: {e}"))?;
                (
                    best,
                    format!(" (epoch {epoch} kept: lowest validation loss, {v:.5})"),
                )
            }
            _ => (model.valid(), String::new()),
        };
        let final_test = test.map(|t| {
            loss_on::<B::InnerBackend>(&valid, t, &state.norm_y, &state.norm, 512, cfg.loss)
        });
        let provenance = format!(
            "egonav-train on {}: {} train samples, {} epochs{chosen}, batch {}, Adam lr {}{}, {:?} L2 loss, seed {}; final test loss {}",
            cfg.data,
            train.n,
            state.epochs_done,
            cfg.batch,
            cfg.lr,
            cfg.lr_final
                .map_or(String::new(), |e| format!(" (cosine to {e})")),
            cfg.loss,
            cfg.seed,
            final_test.map_or("n/a".into(), |v| format!("{v:.5}"))
        );
        let provenance = match init {
            Some(i) => format!(
                "{provenance}; fine-tuned from {} (sha256 {}), whose provenance: {}",
                i.name, i.sha256, i.file.provenance
            ),
            None => provenance,
        };
        let file = export(
            &valid,
            &cfg.spec,
            state.norm_y.clone(),
            state.norm.clone(),
            provenance,
        )?;
        file.save(&self.path("model.egm"))
            .map_err(|e| e.to_string())?;
        Ok(file)
    }
}
