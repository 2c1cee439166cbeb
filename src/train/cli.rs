//! `egonav-train train` and `eval`: argument types and the commands, kept in
//! the library so the binary only dispatches. Datasets enter here once
//! ([`DataSet::open`]: manifest read, hashed, named), so the rest of the
//! trainer sees samples and a description, never a path to record.

use std::path::{Path, PathBuf};

use clap::Args;

use super::eval::evaluate_all;
use super::features::{Features, missing};
use super::fit::{Init, Loss, Run, TrainConfig};
use super::scene_ae::{codes_from_maps, encode_with};
use crate::data::format::{MANIFEST, Manifest};
use crate::data::{Sample, Split};
use crate::model::{Fusion, Modality, ModelFile, ModelSpec, Output, PosEncoding, SceneEncoder};
use crate::predict::cv::ConstantVelocity;
use crate::predict::engine::{Engine, Precision, kernels};

/// `egonav-train train`'s command line.
#[derive(Args, Debug)]
pub struct TrainCmd {
    /// Training dataset directory, `DIR` or `DIR:WEIGHT`; repeat for several.
    /// The training set is the union of their train splits, each sampled
    /// WEIGHT times its size per epoch (default 1; 0.5 keeps every second
    /// sample, 2 repeats each); each test split gets its own table.
    #[arg(long = "data", required = true, value_parser = DataArg::parse)]
    pub data: Vec<DataArg>,
    /// Run directory: config, log.csv, checkpoint, model.egm. An existing run resumes.
    #[arg(long)]
    pub run: PathBuf,
    /// Fine-tune: start a fresh run from this f32 model file (or a run
    /// directory's model.egm), keeping its normalisation and scene encoders;
    /// the architecture options must match it.
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// Modalities besides Y, in fusion order: center, box, pose, semantics, depth.
    #[arg(long, value_delimiter = ',', default_value = "pose")]
    pub modalities: Vec<String>,
    /// cxa, avg, max or linear.
    #[arg(long, default_value = "cxa")]
    pub fusion: String,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Use at most this many training samples of each dataset (0: all).
    #[arg(long, default_value_t = 0)]
    pub limit: usize,
    /// Epochs of the scene autoencoders, trained first (and kept in the run
    /// directory) when a semantics or depth stream is asked for and the data
    /// carries maps; the model file embeds their encoders. Not with --init,
    /// whose encoders are kept.
    #[arg(long, default_value_t = 8)]
    pub scene_epochs: usize,
}

/// One `--data` value: a dataset directory and its sampling weight.
#[derive(Clone, Debug, PartialEq)]
pub struct DataArg {
    pub dir: PathBuf,
    pub weight: f64,
}

impl DataArg {
    /// `DIR` or `DIR:WEIGHT` (a number after the last colon is the weight).
    pub fn parse(text: &str) -> Result<DataArg, String> {
        if let Some((dir, w)) = text.rsplit_once(':')
            && let Ok(weight) = w.parse::<f64>()
        {
            if !(weight.is_finite() && weight > 0.0) || dir.is_empty() {
                return Err(format!(
                    "`{text}`: the weight after `:` must be a positive number, and a directory before it"
                ));
            }
            return Ok(DataArg {
                dir: dir.into(),
                weight,
            });
        }
        Ok(DataArg {
            dir: text.into(),
            weight: 1.0,
        })
    }
}

impl From<&Path> for DataArg {
    fn from(dir: &Path) -> DataArg {
        DataArg {
            dir: dir.to_path_buf(),
            weight: 1.0,
        }
    }
}

/// A dataset directory, checked and named once: what the model's provenance
/// records of it (its folder name, the manifest's source and licence, and the
/// SHA-256 of `manifest.toml`, which names its files and their counts) and
/// which splits it has.
#[derive(Clone, Debug)]
pub struct DataSet {
    pub dir: PathBuf,
    pub weight: f64,
    /// The directory's own name (e.g. `zara1`), never the path to it.
    pub name: String,
    pub manifest: Manifest,
    pub sha256: String,
    /// A `licence` (or `license`) key of the manifest, or a `licences=...`
    /// word of its settings, when it has one.
    pub licence: Option<String>,
}

impl DataSet {
    pub fn open(arg: &DataArg) -> Result<DataSet, String> {
        let path = arg.dir.join(MANIFEST);
        let text = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let manifest = Manifest::load(&arg.dir).map_err(|e| e.to_string())?;
        // Read as a plain table, so a licence key is found whatever the
        // manifest's version calls it.
        let table: toml::Table = std::str::from_utf8(&text)
            .ok()
            .and_then(|t| t.parse().ok())
            .unwrap_or_default();
        let licence = ["licence", "license", "licenses", "licences"]
            .iter()
            .find_map(|k| match table.get(*k)? {
                toml::Value::String(s) => Some(s.clone()),
                toml::Value::Array(v) => Some(
                    v.iter()
                        .filter_map(|x| x.as_str())
                        .collect::<Vec<_>>()
                        .join("; "),
                ),
                _ => None,
            });
        // Or a `licences=...` word of its settings (what the trajnet converter writes).
        let licence = licence.or_else(|| {
            manifest.settings.split_whitespace().find_map(|w| {
                ["licences=", "licence=", "licenses=", "license="]
                    .iter()
                    .find_map(|p| w.strip_prefix(p))
                    .map(str::to_string)
            })
        });
        // The name as given (a symlinked fold keeps its own); `.` and the like by the real folder.
        let name = match arg.dir.file_name() {
            Some(n) => n.to_string_lossy().into_owned(),
            None => arg
                .dir
                .canonicalize()
                .ok()
                .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
                .unwrap_or_else(|| "data".into()),
        };
        Ok(DataSet {
            dir: arg.dir.clone(),
            weight: arg.weight,
            name,
            manifest,
            sha256: super::sha256::hex(&text),
            licence,
        })
    }

    pub(crate) fn has(&self, split: Split) -> bool {
        self.manifest.split(split).is_some()
    }

    /// `zara1 (eth-ucy, manifest sha256 …[, licence …][, weight 2])`.
    pub(crate) fn describe(&self) -> String {
        let mut s = format!(
            "{} ({}, manifest sha256 {}",
            self.name, self.manifest.source, self.sha256
        );
        if let Some(l) = &self.licence {
            s += &format!(", licence {l}");
        }
        if self.weight != 1.0 {
            s += &format!(", weight {}", self.weight);
        }
        s + ")"
    }
}

/// The datasets of a run as its provenance names them.
pub fn describe_all(sets: &[DataSet]) -> String {
    sets.iter()
        .map(DataSet::describe)
        .collect::<Vec<_>>()
        .join(" + ")
}

/// `samples` sampled `weight` times their number: index ⌊i / weight⌋ for
/// i < round(weight · n), so each sample is repeated or skipped evenly.
pub fn weighted(samples: Vec<Sample>, weight: f64) -> Vec<Sample> {
    if weight == 1.0 || samples.is_empty() {
        return samples;
    }
    let n = ((samples.len() as f64 * weight).round() as usize).max(1);
    (0..n)
        .map(|i| samples[((i as f64 / weight) as usize).min(samples.len() - 1)].clone())
        .collect()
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
    #[arg(long, default_value = Loss::default().name())]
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
    /// The goal the goal stream reads (`--modalities ...,goal`): `app` (the
    /// synthetic walker's own goal, a real track's end: what a navigation
    /// app knows) or `later` (where the wearer is 9 s on: more than that).
    #[arg(long, default_value = "app")]
    pub goal_from: String,
    /// The fraction of training samples whose goal is withheld, so a
    /// goal-aware model also forecasts without one (the warning mode).
    #[arg(long, default_value_t = 0.2)]
    pub goal_drop: f64,
}

impl ModelArgs {
    /// Every sample's goal as `--goal-from` says, and on `train` (the
    /// training split) `--goal-drop` of them withheld.
    pub(crate) fn goals(&self, samples: &mut [Sample], train: bool) -> Result<(), String> {
        crate::train::features::choose_goals(samples, &self.goal_from)?;
        if train {
            crate::train::features::drop_goals(samples, self.goal_drop);
        }
        Ok(())
    }

    /// The training samples, with their mirror images when `--mirror` is on
    /// (about the default camera's principal point, the camera of the
    /// synthetic and ETH/UCY sets).
    pub(crate) fn augment(&self, train: &mut Vec<Sample>) -> Result<(), String> {
        if self.mirror {
            crate::data::mirror::add_mirrors(train, crate::frame::Camera::default().cx)?;
        }
        Ok(())
    }

    /// The validation samples for `--select` (none without it): each
    /// dataset's `DIR/val` (which `eth-ucy` writes from the training scenes'
    /// own validation files), at least one of them.
    pub(crate) fn val_set(&self, data: &[&Path]) -> Result<Vec<Sample>, String> {
        if !self.select {
            return Ok(Vec::new());
        }
        let dirs: Vec<PathBuf> = data
            .iter()
            .map(|d| d.join("val"))
            .filter(|d| d.join(MANIFEST).exists())
            .collect();
        if dirs.is_empty() {
            let names: Vec<String> = data
                .iter()
                .map(|d| d.join("val").display().to_string())
                .collect();
            return Err(format!(
                "--select: no validation set in {} (egonav-train eth-ucy writes one)",
                names.join(", ")
            ));
        }
        let mut out = Vec::new();
        for d in dirs {
            out.extend(load_split(&d, Split::Train, 0)?);
        }
        Ok(out)
    }

    pub(crate) fn spec(
        &self,
        modalities: Vec<Modality>,
        fusion: Fusion,
    ) -> Result<ModelSpec, String> {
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

    /// The run's configuration; `data` is what the provenance says of the
    /// training data ([`describe_all`]).
    pub fn config(&self, spec: ModelSpec, data: String) -> Result<TrainConfig, String> {
        let loss = Loss::parse(&self.loss)?;
        let data = if spec.modalities.contains(&Modality::Goal) {
            format!(
                "{data}; goal from `{}`, withheld from {} of the training samples",
                self.goal_from, self.goal_drop
            )
        } else {
            data
        };
        Ok(TrainConfig {
            spec,
            epochs: self.epochs,
            batch: self.batch,
            lr: self.lr,
            lr_final: self.lr_final,
            loss,
            seed: self.seed,
            dropout: self.dropout,
            data,
        })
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
    pub(crate) on_train: bool,
    /// The goal a goal-aware model reads: `app` (the synthetic walker's own
    /// goal, a real track's end), `later` (9 s on) or `none`.
    #[arg(long, default_value = "app")]
    pub goal_from: String,
}

pub(crate) fn modality(name: &str) -> Result<Modality, String> {
    Ok(match name {
        "center" | "c" => Modality::Center,
        "box" | "b" => Modality::Box,
        "pose" | "p" => Modality::Pose,
        "semantics" | "s" => Modality::Semantics,
        "depth" | "d" => Modality::Depth,
        "goal" | "g" => Modality::Goal,
        _ => {
            return Err(format!(
                "unknown modality `{name}` (center, box, pose, semantics, depth, goal)"
            ));
        }
    })
}

pub(crate) fn fusion(name: &str) -> Result<Fusion, String> {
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

/// Splits `all` back into consecutive parts of the given lengths.
fn split_back(mut all: Vec<Sample>, lens: &[usize]) -> Vec<Vec<Sample>> {
    let mut out = Vec::with_capacity(lens.len());
    for &n in lens.iter().rev() {
        out.push(all.split_off(all.len() - n));
    }
    out.reverse();
    out
}

/// `egonav-train train`: the union of the datasets' train splits (weighted),
/// from scratch or from `--init`; then one test table per dataset with a
/// test split.
pub fn train(a: &TrainCmd) -> Result<(), String> {
    // The backend (EGONAV_TRAIN_BACKEND), checked before any data is loaded.
    super::selected_backend()?;
    let modalities = a
        .modalities
        .iter()
        .filter(|m| !m.is_empty())
        .map(|m| modality(m))
        .collect::<Result<Vec<_>, _>>()?;
    let spec = a.model.spec(modalities.clone(), fusion(&a.fusion)?)?;
    let init = a.init.as_deref().map(Init::load).transpose()?;
    if let Some(i) = &init {
        i.check_spec(&spec)?;
    }
    // Before any data is read: a begun run resumes only with the start it had.
    Run { dir: a.run.clone() }.check_init(init.as_ref())?;
    let sets = a
        .data
        .iter()
        .map(DataSet::open)
        .collect::<Result<Vec<_>, _>>()?;
    let mut trains = Vec::with_capacity(sets.len());
    let mut tests = Vec::with_capacity(sets.len());
    for d in &sets {
        let mut train = load_split(&d.dir, Split::Train, a.limit)?;
        a.model.augment(&mut train)?;
        a.model.goals(&mut train, true)?;
        trains.push(train);
        let mut test = if d.has(Split::Test) {
            load_split(&d.dir, Split::Test, 0)?
        } else {
            Vec::new()
        };
        a.model.goals(&mut test, false)?;
        tests.push(test);
    }
    std::fs::create_dir_all(&a.run).map_err(|e| format!("{}: {e}", a.run.display()))?;
    let scene = match &init {
        // The init model's encoders: codes mean what they meant in pretraining.
        Some(i) => {
            for set in trains.iter_mut().chain(tests.iter_mut()) {
                encode_with(set, &i.file.scene)?;
            }
            i.file.scene.clone()
        }
        None => {
            let (ltrain, ltest): (Vec<usize>, Vec<usize>) = (
                trains.iter().map(Vec::len).collect(),
                tests.iter().map(Vec::len).collect(),
            );
            let (mut all_train, mut all_test): (Vec<Sample>, Vec<Sample>) = (
                trains.into_iter().flatten().collect(),
                tests.into_iter().flatten().collect(),
            );
            let scene = codes_from_maps(
                &a.run.join("scene-encoders.postcard"),
                &mut all_train,
                &mut all_test,
                &modalities,
                a.scene_epochs,
            )?;
            (trains, tests) = (split_back(all_train, &ltrain), split_back(all_test, &ltest));
            scene
        }
    };
    let keep = |v: Vec<Sample>| -> Vec<Sample> {
        v.into_iter()
            .filter(|s| missing(s, &modalities, spec.code_dim as usize).is_none())
            .collect()
    };
    let dirs: Vec<&Path> = sets.iter().map(|d| d.dir.as_path()).collect();
    let mut val = a.model.val_set(&dirs)?;
    a.model.goals(&mut val, false)?;
    encode_with(&mut val, &scene)?;
    let val = keep(val);
    let mut train = Vec::new();
    for (d, t) in sets.iter().zip(trains) {
        let n_all = t.len();
        let t = keep(t);
        let w = weighted(t, d.weight);
        eprintln!(
            "data {}: {n_all} train samples, {} in each epoch (weight {})",
            d.name,
            w.len(),
            d.weight
        );
        train.extend(w);
    }
    if train.is_empty() {
        return Err(format!(
            "{}: no training sample has the inputs {:?} need",
            dirs.iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
            a.modalities
        ));
    }
    let tests: Vec<Vec<Sample>> = tests.into_iter().map(keep).collect();
    let test_all: Vec<Sample> = tests.iter().flatten().cloned().collect();
    eprintln!(
        "{} train samples in each epoch, {} test, {} validation",
        train.len(),
        test_all.len(),
        val.len()
    );
    let cfg = a.model.config(spec, describe_all(&sets))?;
    let model = fit_cxa(&a.run, &cfg, init.as_ref(), &train, &test_all, &val, scene)?;
    let rows = [
        ("model f32", &model, Precision::F32),
        ("model int8", &model.quantized(), Precision::Int8),
    ];
    let mut tables = 0;
    for (d, test) in sets.iter().zip(&tests) {
        if d.has(Split::Test) {
            println!("\n{}: test split\n", d.name);
            report(&rows, test)?;
            tables += 1;
        }
    }
    if tables == 0 {
        eprintln!("no dataset has a test split: no test table");
    }
    Ok(())
}

/// Trains (or resumes) one CXA-Transformer in `run` with a progress bar and
/// one line per epoch; returns the exported model (the epoch with the lowest
/// loss on `val` when it is not empty), `scene` (the encoders that made the
/// samples' codes) embedded. With `init`, a fresh run starts from that model.
pub(crate) fn fit_cxa(
    run: &Path,
    cfg: &TrainConfig,
    init: Option<&Init>,
    train: &[Sample],
    test: &[Sample],
    val: &[Sample],
    scene: Vec<SceneEncoder>,
) -> Result<ModelFile, String> {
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
    let (t_obs, t_pred, k) = (
        spec.t_obs as usize,
        spec.t_pred as usize,
        spec.code_dim as usize,
    );
    let ftrain = Features::new(train, &spec.modalities, k, t_obs, t_pred);
    let ftest = Features::new(test, &spec.modalities, k, t_obs, t_pred);
    let fval = (!val.is_empty()).then(|| Features::new(val, &spec.modalities, k, t_obs, t_pred));
    let run = Run {
        dir: run.to_path_buf(),
    };
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "epoch {msg} [{bar:30}] {pos}/{len} batches, {elapsed} elapsed, ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let epoch_no = std::cell::Cell::new(0usize);
    let model = run.train_from(
        cfg,
        init,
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
                    e.val_loss
                        .map_or(String::new(), |v| format!("  val {v:.5}")),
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
        model
            .save(&run.dir.join("model.egm"))
            .map_err(|e| e.to_string())?;
    }
    eprintln!("wrote {}", run.dir.join("model.egm").display());
    Ok(model)
}

/// The evaluation table (Markdown) of models and constant velocity on the
/// same samples; each model sees them through its own scene encoders. A
/// sample some model lacks inputs for is left out of every row (and
/// counted); a sample a predictor fails on, or a model the engine refuses,
/// stops the command with an error naming it.
fn report(models: &[(&str, &ModelFile, Precision)], samples: &[Sample]) -> Result<(), String> {
    let mut sets = Vec::with_capacity(models.len());
    for (name, m, _) in models {
        let mut set = samples.to_vec();
        encode_with(&mut set, &m.scene).map_err(|e| format!("{name}: {e}"))?;
        sets.push(set);
    }
    // Only samples every model can take, so all rows are over the same ones.
    let usable: Vec<bool> = (0..samples.len())
        .map(|i| {
            models.iter().zip(&sets).all(|((_, m, _), set)| {
                missing(&set[i], &m.spec.modalities, m.spec.code_dim as usize).is_none()
            })
        })
        .collect();
    let pick = |set: &[Sample]| -> Vec<Sample> {
        set.iter()
            .zip(&usable)
            .filter(|(_, u)| **u)
            .map(|(s, _)| s.clone())
            .collect()
    };
    let base = pick(samples);
    eprintln!(
        "{} of {} test samples usable by every model",
        base.len(),
        samples.len()
    );
    let mut lines = vec![
        super::metrics::Summary::HEADER.to_string(),
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|".to_string(),
    ];
    let cv = evaluate_all(&mut ConstantVelocity, &base)
        .map_err(|f| f.describe("constant velocity", &base))?;
    lines.push(cv.row("constant velocity"));
    for ((name, m, prec), set) in models.iter().zip(&sets) {
        let mut e = Engine::new(m, *prec, kernels::detect()).map_err(|e| format!("{name}: {e}"))?;
        let set = pick(set);
        let s = evaluate_all(&mut e, &set).map_err(|f| f.describe(name, &set))?;
        lines.push(s.row(name));
    }
    // Printed whole, so a failed row leaves no partial table.
    println!("{}", lines.join("\n"));
    Ok(())
}

pub fn eval(a: &EvalArgs) -> Result<(), String> {
    let split = if a.on_train {
        Split::Train
    } else {
        Split::Test
    };
    let mut test = load_split(&a.data, split, a.limit)?;
    crate::train::features::choose_goals(&mut test, &a.goal_from)?;
    let mut files = Vec::new();
    for p in &a.model {
        let m = ModelFile::load(p).map_err(|e| e.to_string())?;
        let int8 = m
            .tensors
            .values()
            .any(|t| matches!(t, crate::model::Tensor::I8 { .. }));
        files.push((p.display().to_string(), m, int8));
    }
    let mut rows: Vec<(String, &ModelFile, Precision)> = Vec::new();
    for (name, m, int8) in &files {
        if !*int8 {
            rows.push((format!("{name} f32"), m, Precision::F32));
        }
        rows.push((format!("{name} int8"), m, Precision::Int8));
    }
    let refs: Vec<(&str, &ModelFile, Precision)> =
        rows.iter().map(|(n, m, p)| (n.as_str(), *m, *p)).collect();
    eprintln!(
        "{}: {} {} samples",
        a.data.display(),
        test.len(),
        split.name()
    );
    report(&refs, &test)
}
