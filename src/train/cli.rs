//! `egonav-train train` and `eval`: argument types and the commands, kept in
//! the library so the binary only dispatches.

use std::path::{Path, PathBuf};

use clap::Args;

use super::eval::evaluate;
use super::features::{Features, missing};
use super::fit::{Loss, Run, TrainConfig};
use super::scene_ae::{codes_from_maps, encode_with};
use crate::data::format::Manifest;
use crate::data::{Sample, Split};
use crate::model::{Fusion, Modality, ModelFile, ModelSpec, Output, PosEncoding, SceneEncoder};
use crate::predict::cv::ConstantVelocity;
use crate::predict::engine::{Engine, Precision, kernels};

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Dataset directory (manifest.toml with train and test splits).
    #[arg(long)]
    pub data: PathBuf,
    /// Run directory: config, log.csv, checkpoint, model.egm. An existing run resumes.
    #[arg(long)]
    pub run: PathBuf,
    /// Modalities besides Y, in fusion order: center, box, pose, semantics, depth.
    #[arg(long, value_delimiter = ',', default_value = "pose")]
    pub modalities: Vec<String>,
    /// cxa, avg, max or linear.
    #[arg(long, default_value = "cxa")]
    pub fusion: String,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Use at most this many training samples (0: all).
    #[arg(long, default_value_t = 0)]
    pub limit: usize,
    /// Epochs of the scene autoencoders, trained first (and kept in the run
    /// directory) when a semantics or depth stream is asked for and the data
    /// carries maps; the model file embeds their encoders.
    #[arg(long, default_value_t = 8)]
    pub scene_epochs: usize,
}

/// The CXA-Transformer's size and training, shared by `train` and `ablate`.
#[derive(Args, Debug, Clone)]
pub struct ModelArgs {
    #[arg(long, default_value_t = 64)]
    pub d_model: u32,
    #[arg(long, default_value_t = 128)]
    pub ff: u32,
    #[arg(long, default_value_t = 4)]
    pub heads: u32,
    #[arg(long, default_value_t = 2)]
    pub enc_layers: u32,
    #[arg(long, default_value_t = 2)]
    pub dec_layers: u32,
    /// sinusoidal or learned.
    #[arg(long, default_value = "sinusoidal")]
    pub pos: String,
    /// What the head predicts: `residual` (a correction to constant velocity)
    /// or `absolute` (the next pose, as in the paper).
    #[arg(long, default_value = "residual")]
    pub output: String,
    #[arg(long, default_value_t = 20)]
    pub epochs: usize,
    #[arg(long, default_value_t = 256)]
    pub batch: usize,
    /// The paper's 5e-5 is for 300 epochs; shorter budgets need more.
    #[arg(long, default_value_t = 5e-4)]
    pub lr: f64,
    /// Decay the learning rate to this value over the run (cosine); unset: constant.
    #[arg(long)]
    pub lr_final: Option<f64>,
    /// L2 loss on `normalised` outputs (each value over its training std) or
    /// in `raw` units (metres and quaternion components, what E-MSE
    /// measures), or `distance`: the walking-plane distance (what ADE
    /// measures) plus the raw L2 of height and orientation.
    #[arg(long, default_value = "raw")]
    pub loss: String,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Dropout probability on the residual branches and embeddings (training only).
    #[arg(long, default_value_t = 0.0)]
    pub dropout: f64,
    /// Add the left-right mirror image of every training sample
    /// (`data::mirror`; needs maps, not precomputed codes).
    #[arg(long)]
    pub mirror: bool,
    /// Export the epoch with the lowest loss on the dataset's validation set
    /// (DATA/val, which `eth-ucy` writes from the training scenes' own
    /// validation files) instead of the last epoch.
    #[arg(long)]
    pub select: bool,
}

impl ModelArgs {
    /// The training samples, with their mirror images when `--mirror` is on
    /// (about the default camera's principal point, the camera of the
    /// synthetic and ETH/UCY sets).
    pub fn augment(&self, train: &mut Vec<Sample>) -> Result<(), String> {
        if self.mirror {
            crate::data::mirror::add_mirrors(train, crate::frame::Camera::default().cx)?;
        }
        Ok(())
    }

    /// The validation samples for `--select` (none without it).
    pub fn val_set(&self, data: &Path) -> Result<Vec<Sample>, String> {
        if !self.select {
            return Ok(Vec::new());
        }
        let dir = data.join("val");
        if !dir.join("manifest.toml").exists() {
            return Err(format!("--select: no validation set in {} (egonav-train eth-ucy writes one)", dir.display()));
        }
        load_split(&dir, Split::Train, 0)
    }

    pub fn spec(&self, modalities: Vec<Modality>, fusion: Fusion) -> Result<ModelSpec, String> {
        let spec = ModelSpec {
            d_model: self.d_model,
            ff: self.ff,
            heads: self.heads,
            enc_layers: self.enc_layers,
            dec_layers: self.dec_layers,
            t_obs: crate::data::T_OBS as u32,
            t_pred: crate::data::T_PRED as u32,
            modalities,
            fusion,
            pos: match self.pos.as_str() {
                "sinusoidal" => PosEncoding::Sinusoidal,
                "learned" => PosEncoding::Learned,
                p => return Err(format!("unknown --pos `{p}` (sinusoidal, learned)")),
            },
            code_dim: crate::data::CODE_DIM as u32,
            output: match self.output.as_str() {
                "residual" => Output::CvResidual,
                "absolute" => Output::Absolute,
                o => return Err(format!("unknown --output `{o}` (residual, absolute)")),
            },
        };
        spec.validate()?;
        Ok(spec)
    }

    pub fn config(&self, spec: ModelSpec, data: &Path) -> Result<TrainConfig, String> {
        let loss = match self.loss.as_str() {
            "raw" => Loss::Raw,
            "normalised" | "normalized" => Loss::Normalised,
            "distance" => Loss::Distance,
            l => return Err(format!("unknown --loss `{l}` (raw, normalised, distance)")),
        };
        Ok(TrainConfig { spec, epochs: self.epochs, batch: self.batch, lr: self.lr, lr_final: self.lr_final, loss, seed: self.seed, dropout: self.dropout, data: data.display().to_string() })
    }
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    #[arg(long)]
    pub data: PathBuf,
    /// Model files to evaluate (f32 files run in f32 and int8; int8 files in int8).
    #[arg(long, required = true)]
    pub model: Vec<PathBuf>,
    /// Use at most this many test samples (0: all).
    #[arg(long, default_value_t = 0)]
    pub limit: usize,
    /// Score on the `train` split instead of `test` (how well the model fits
    /// what it saw, against how well constant velocity does there).
    #[arg(long)]
    pub on_train: bool,
}

pub fn modality(name: &str) -> Result<Modality, String> {
    Ok(match name {
        "center" | "c" => Modality::Center,
        "box" | "b" => Modality::Box,
        "pose" | "p" => Modality::Pose,
        "semantics" | "s" => Modality::Semantics,
        "depth" | "d" => Modality::Depth,
        _ => return Err(format!("unknown modality `{name}` (center, box, pose, semantics, depth)")),
    })
}

pub fn fusion(name: &str) -> Result<Fusion, String> {
    Ok(match name {
        "cxa" => Fusion::Cxa,
        "avg" => Fusion::AvgPool,
        "max" => Fusion::MaxPool,
        "linear" => Fusion::Linear,
        _ => return Err(format!("unknown fusion `{name}` (cxa, avg, max, linear)")),
    })
}

/// All samples of a split (at most `limit`, 0 for all).
pub fn load_split(dir: &Path, split: Split, limit: usize) -> Result<Vec<Sample>, String> {
    let manifest = Manifest::load(dir).map_err(|e| e.to_string())?;
    let (reader, _) = manifest.open_split(dir, split).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    for s in reader {
        out.push(s.map_err(|e| e.to_string())?);
        if limit > 0 && out.len() >= limit {
            break;
        }
    }
    Ok(out)
}

pub fn train(a: &TrainArgs) -> Result<(), String> {
    // The backend (EGONAV_TRAIN_BACKEND), checked before any data is loaded.
    super::selected_backend()?;
    let modalities = a.modalities.iter().filter(|m| !m.is_empty()).map(|m| modality(m)).collect::<Result<Vec<_>, _>>()?;
    let spec = a.model.spec(modalities.clone(), fusion(&a.fusion)?)?;
    let keep = |v: Vec<Sample>| -> Vec<Sample> { v.into_iter().filter(|s| missing(s, &modalities, spec.code_dim as usize).is_none()).collect() };
    let mut train = load_split(&a.data, Split::Train, a.limit)?;
    a.model.augment(&mut train)?;
    let mut test = load_split(&a.data, Split::Test, 0)?;
    std::fs::create_dir_all(&a.run).map_err(|e| format!("{}: {e}", a.run.display()))?;
    let scene = codes_from_maps(&a.run.join("scene-encoders.postcard"), &mut train, &mut test, &modalities, a.scene_epochs)?;
    let mut val = a.model.val_set(&a.data)?;
    encode_with(&mut val, &scene)?;
    let val = keep(val);
    let n_all = train.len();
    let train = keep(train);
    if train.is_empty() {
        return Err(format!("{}: no training sample has the inputs {:?} need", a.data.display(), a.modalities));
    }
    let test = keep(test);
    eprintln!("data {}: {} train samples ({} usable), {} test", a.data.display(), n_all, train.len(), test.len());
    let model = fit_cxa(&a.run, &a.model.config(spec, &a.data)?, &train, &test, &val, scene)?;
    report(&[("model f32", &model, Precision::F32), ("model int8", &model.quantized(), Precision::Int8)], &test)
}

/// Trains (or resumes) one CXA-Transformer in `run` with a progress bar and
/// one line per epoch; returns the exported model (the epoch with the lowest
/// loss on `val` when it is not empty), `scene` (the encoders that made the
/// samples' codes) embedded.
pub fn fit_cxa(run: &Path, cfg: &TrainConfig, train: &[Sample], test: &[Sample], val: &[Sample], scene: Vec<SceneEncoder>) -> Result<ModelFile, String> {
    let spec = &cfg.spec;
    eprintln!(
        "{}: spec d {} ff {} heads {} enc {} dec {} {:?} {:?} {:?}; {} parameters",
        run.display(),
        spec.d_model,
        spec.ff,
        spec.heads,
        spec.enc_layers,
        spec.dec_layers,
        spec.modalities,
        spec.fusion,
        spec.output,
        spec.parameters()
    );
    let (t_obs, t_pred, k) = (spec.t_obs as usize, spec.t_pred as usize, spec.code_dim as usize);
    let ftrain = Features::new(train, &spec.modalities, k, t_obs, t_pred);
    let ftest = Features::new(test, &spec.modalities, k, t_obs, t_pred);
    let fval = (!val.is_empty()).then(|| Features::new(val, &spec.modalities, k, t_obs, t_pred));
    let run = Run { dir: run.to_path_buf() };
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("epoch {msg} [{bar:30}] {pos}/{len} batches, {elapsed} elapsed, ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let epoch_no = std::cell::Cell::new(0usize);
    let model = run.train(
        cfg,
        &ftrain,
        Some(&ftest),
        fval.as_ref(),
        |e, total| {
            bar.suspend(|| {
                eprintln!(
                    "epoch {:>3}/{total}: train {:.5}  test {}{}  {:.1} s ({:.0} samples/s)",
                    e.epoch,
                    e.train_loss,
                    e.test_loss.map_or("-".into(), |v| format!("{v:.5}")),
                    e.val_loss.map_or(String::new(), |v| format!("  val {v:.5}")),
                    e.seconds,
                    e.samples_per_s
                )
            });
            epoch_no.set(e.epoch);
        },
        |b, n| {
            if b == 1 {
                bar.reset();
                bar.set_length(n as u64);
                bar.set_message(format!("{}", epoch_no.get() + 1));
            }
            bar.set_position(b as u64);
        },
    )?;
    bar.finish_and_clear();
    let mut model = model;
    if !scene.is_empty() {
        model.scene = scene;
        model.validate()?;
        model.save(&run.dir.join("model.egm")).map_err(|e| e.to_string())?;
    }
    eprintln!("wrote {}", run.dir.join("model.egm").display());
    Ok(model)
}

/// The evaluation table (Markdown) of models and constant velocity on the
/// same samples; each model sees them through its own scene encoders.
fn report(models: &[(&str, &ModelFile, Precision)], samples: &[Sample]) -> Result<(), String> {
    let mut sets = Vec::with_capacity(models.len());
    for (name, m, _) in models {
        let mut set = samples.to_vec();
        encode_with(&mut set, &m.scene).map_err(|e| format!("{name}: {e}"))?;
        sets.push(set);
    }
    // Only samples every model can take, so all rows are over the same ones.
    let usable: Vec<bool> = (0..samples.len())
        .map(|i| models.iter().zip(&sets).all(|((_, m, _), set)| missing(&set[i], &m.spec.modalities, m.spec.code_dim as usize).is_none()))
        .collect();
    let pick = |set: &[Sample]| -> Vec<Sample> { set.iter().zip(&usable).filter(|(_, u)| **u).map(|(s, _)| s.clone()).collect() };
    let base = pick(samples);
    eprintln!("{} of {} test samples usable by every model", base.len(), samples.len());
    println!("{}", super::metrics::Summary::HEADER);
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let (cv, _) = evaluate(&mut ConstantVelocity, &base);
    println!("{}", cv.row("constant velocity"));
    for ((name, m, prec), set) in models.iter().zip(&sets) {
        match Engine::new(m, *prec, kernels::detect()) {
            Ok(mut e) => {
                let (s, failed) = evaluate(&mut e, &pick(set));
                println!("{}", s.row(name));
                if failed > 0 {
                    eprintln!("{name}: {failed} samples could not be predicted");
                }
            }
            Err(e) => eprintln!("{name}: {e}"),
        }
    }
    Ok(())
}

pub fn eval(a: &EvalArgs) -> Result<(), String> {
    let split = if a.on_train { Split::Train } else { Split::Test };
    let test = load_split(&a.data, split, a.limit)?;
    let mut files = Vec::new();
    for p in &a.model {
        let m = ModelFile::load(p).map_err(|e| e.to_string())?;
        let int8 = m.tensors.values().any(|t| matches!(t, crate::model::Tensor::I8 { .. }));
        files.push((p.display().to_string(), m, int8));
    }
    let mut rows: Vec<(String, &ModelFile, Precision)> = Vec::new();
    for (name, m, int8) in &files {
        if !*int8 {
            rows.push((format!("{name} f32"), m, Precision::F32));
        }
        rows.push((format!("{name} int8"), m, Precision::Int8));
    }
    let refs: Vec<(&str, &ModelFile, Precision)> = rows.iter().map(|(n, m, p)| (n.as_str(), *m, *p)).collect();
    eprintln!("{}: {} {} samples", a.data.display(), test.len(), split.name());
    report(&refs, &test)
}
