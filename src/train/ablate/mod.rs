//! `egonav-train ablate`: the paper's experiments as one command. Table I
//! (every method on the same samples), Table II (fusions), Table III
//! (modality sets), each as Markdown and CSV, with the error-against-horizon
//! chart (Fig. 6b), predicted against true paths (Fig. 7) and training
//! curves. Several datasets (the ETH/UCY leave-one-scene-out folds) give a
//! table each and one averaged over them. It composes the trainer's parts and
//! must not import the runtime, the guide or the outputs.
//!
//! Every row is cached in `out/<dataset>/rows/<key>.toml` once done and every
//! CXA run resumes from its run directory, so a stopped ablation picks up
//! where it was; delete a row's file to redo it. `--extra-data` (training
//! data added to every fold) and `--init` (CXA rows fine-tuned from a
//! pretrained model) make the pretrain / fine-tune recipe one command.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use serde::{Deserialize, Serialize};

use super::baselines::conv::ConvDeconv;
use super::baselines::lstm::{LipLstm, TripleLstm};
use super::baselines::simple::{ConstantVelocity, Gpr, RandomSampling};
use super::baselines::{Baseline, FitOptions, canonical, score};
use super::cli::{
    DataArg, DataSet, ModelArgs, describe_all, fit_cxa, load_split, modality, weighted,
};
use super::eval::{Mean, evaluate_all, evaluate_mirrored_all, input_of, predict_mirrored};
use super::features::{Features, missing};
use super::fit::Init;
use super::metrics::Summary;
use super::scene_ae::{codes_from_maps, encode_with};
use crate::charts::{Series, lines};
use crate::data::mirror::mirrored;
use crate::data::{Sample, Split};
use crate::model::{Fusion, Modality, SceneEncoder};
use crate::predict::engine::{Engine, Precision, kernels};
use crate::predict::{Path as Forecast, Pose7, Predictor};

mod report;
use report::{write_average, write_charts, write_tables};

#[derive(Args, Clone, Debug)]
pub struct AblateArgs {
    /// Dataset directories; several (e.g. the ETH/UCY folds) also give an average.
    #[arg(long, required = true)]
    pub data: Vec<PathBuf>,
    /// Output directory: tables, charts, cached rows and run directories.
    #[arg(long)]
    pub out: PathBuf,
    /// Tables to make: 1 (methods), 2 (fusions), 3 (modalities).
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    pub tables: Vec<u8>,
    /// The full model's modalities besides Y (Table I's inputs, Table II's streams).
    #[arg(long, value_delimiter = ',', default_value = "pose,semantics")]
    pub modalities: Vec<String>,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Epochs of the learned baselines.
    #[arg(long, default_value_t = 20)]
    pub baseline_epochs: usize,
    /// Training samples the GPR conditions on (exact GP: cubic cost).
    #[arg(long, default_value_t = 2000)]
    pub gpr_points: usize,
    /// Methods to leave out, by key prefix (cv, random, gpr, convdeconv, triple, lip, cxa).
    #[arg(long, value_delimiter = ',')]
    pub skip: Vec<String>,
    /// Epochs of the scene autoencoders (trained once per dataset when a row
    /// needs semantics or depth and the data carries maps).
    #[arg(long, default_value_t = 8)]
    pub scene_epochs: usize,
    /// Use at most this many training / test samples (0: all; the first ones).
    #[arg(long, default_value_t = 0)]
    pub limit: usize,
    /// Keep every k-th training sample (before mirroring): a smaller budget
    /// that still spans every training scene, where `--limit` would take the
    /// first scenes only.
    #[arg(long, default_value_t = 1)]
    pub train_stride: usize,
    #[arg(long, default_value_t = 0)]
    pub test_limit: usize,
    /// Train each CXA row with this many seeds (`--seed` and the next ones;
    /// run directories `<key>`, `<key>-s<seed>`) and score their mean forecast.
    #[arg(long, default_value_t = 1)]
    pub ensemble: u64,
    /// Score each CXA row by test-time mirroring: the mean of its forecast for
    /// a test sample and the mirrored forecast for the sample's mirror image.
    #[arg(long)]
    pub mirror_test: bool,
    /// Training data added to every dataset's (fold's) training set, `DIR`
    /// or `DIR:WEIGHT` (as `train --data`); its train split only.
    #[arg(long = "extra-data", value_parser = DataArg::parse)]
    pub extra_data: Vec<DataArg>,
    /// Fine-tune every CXA row from this f32 model file (its normalisation
    /// and scene encoders, which then make every row's codes); the CXA rows'
    /// architecture must be its own.
    #[arg(long)]
    pub init: Option<PathBuf>,
}

/// What one row of a table runs.
#[derive(Clone, Debug)]
enum Method {
    Baseline(String),
    Cxa(Fusion, Vec<Modality>),
}

#[derive(Clone, Debug)]
struct Row {
    table: u8,
    key: String,
    label: String,
    method: Method,
    modalities: Vec<Modality>,
}

/// A finished row as cached on disk.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct RowResult {
    pub label: String,
    pub summary: Summary,
    /// Random sampling: runs and the standard deviation of their E-MSE.
    pub runs: usize,
    pub(crate) e_mse_std: Option<f64>,
    pub seconds: f64,
    /// Predictions for the example samples of Fig. 7.
    pub examples: Vec<Vec<Pose7>>,
    /// How a CXA row was scored (see [`scoring`]); empty for one model, plain.
    #[serde(default)]
    pub scoring: String,
    /// What the row was trained on besides the dataset (see [`recipe`]);
    /// empty for the dataset alone, from scratch.
    #[serde(default)]
    pub recipe: String,
}

/// A row of a table: its result, or none and why.
type Outcome = (Row, Option<RowResult>, String);

/// The scoring options a row's result depends on besides its key (shown in its label).
fn scoring(a: &AblateArgs, row: &Row, init: Option<&Init>) -> String {
    let mut s = Vec::new();
    if matches!(row.method, Method::Cxa(..)) {
        if let Some(i) = init {
            s.push(format!("fine-tuned from {}", i.name));
        }
        if a.ensemble > 1 {
            s.push(format!("mean of {} seeds", a.ensemble));
        }
        if a.mirror_test {
            s.push("test-time mirroring".to_string());
        }
    }
    s.join(", ")
}

/// The training set's additions and the initial model, for the row cache:
/// a row made with other ones is made again.
fn recipe(extra: &[DataSet], init: Option<&Init>) -> String {
    let mut s = Vec::new();
    if let Some(i) = init {
        s.push(format!("fine-tuned from {} (sha256 {})", i.name, i.sha256));
    }
    if !extra.is_empty() {
        s.push(format!("extra training data {}", describe_all(extra)));
    }
    s.join("; ")
}

fn short(ms: &[Modality]) -> String {
    let mut s = String::from("Y");
    for m in ms {
        s.push('+');
        s.push_str(&m.name().to_uppercase());
    }
    s
}

fn fusion_name(f: Fusion) -> &'static str {
    match f {
        Fusion::Cxa => "cxa",
        Fusion::AvgPool => "avg",
        Fusion::MaxPool => "max",
        Fusion::Linear => "linear",
    }
}

fn cxa_row(table: u8, f: Fusion, ms: Vec<Modality>, label: String) -> Row {
    let key = format!(
        "cxa-{}-{}",
        fusion_name(f),
        short(&ms).to_lowercase().replace('+', "")
    );
    Row {
        table,
        key,
        label,
        method: Method::Cxa(f, ms.clone()),
        modalities: ms,
    }
}

fn rows(tables: &[u8], full: &[Modality]) -> Vec<Row> {
    let mut out = Vec::new();
    let tag = short(full);
    if tables.contains(&1) {
        for (key, label, uses) in [
            ("cv", "constant velocity".to_string(), false),
            ("random", "random sampling (10 runs)".to_string(), false),
            ("gpr", "Gaussian process regression".to_string(), false),
            ("convdeconv", format!("1D Conv-DeConv {tag}"), true),
            ("triple", format!("Triple-Stream LSTM {tag}"), true),
            ("lip", format!("LIP-LSTM {tag}"), true),
        ] {
            let key = if uses {
                format!("{key}-{}", tag.to_lowercase().replace('+', ""))
            } else {
                key.to_string()
            };
            let name = key.split('-').next().unwrap_or_default().to_string();
            out.push(Row {
                table: 1,
                key,
                label,
                method: Method::Baseline(name),
                modalities: if uses { full.to_vec() } else { vec![] },
            });
        }
        out.push(cxa_row(
            1,
            Fusion::Cxa,
            full.to_vec(),
            format!("CXA-Transformer {tag}"),
        ));
    }
    if tables.contains(&2) {
        for f in [
            Fusion::Cxa,
            Fusion::AvgPool,
            Fusion::MaxPool,
            Fusion::Linear,
        ] {
            let name = match f {
                Fusion::Cxa => "cascaded cross-attention",
                Fusion::AvgPool => "average pooling",
                Fusion::MaxPool => "max pooling",
                Fusion::Linear => "linear + ReLU",
            };
            out.push(cxa_row(2, f, full.to_vec(), format!("{name} {tag}")));
        }
    }
    if tables.contains(&3) {
        use Modality::*;
        let mut sets: Vec<Vec<Modality>> = vec![
            vec![],
            vec![Center],
            vec![Box],
            vec![Pose],
            vec![Semantics],
            vec![Depth],
        ];
        for p in [Center, Box, Pose] {
            for s in [Semantics, Depth] {
                sets.push(vec![p, s]);
            }
        }
        for ms in sets {
            let label = short(&ms);
            out.push(cxa_row(3, Fusion::Cxa, ms, label));
        }
    }
    out
}

fn baseline(key: &str, a: &AblateArgs) -> Option<std::boxed::Box<dyn Baseline>> {
    Some(match key {
        "cv" => std::boxed::Box::new(ConstantVelocity),
        "gpr" => std::boxed::Box::new(Gpr::new(a.gpr_points)),
        "convdeconv" => std::boxed::Box::new(ConvDeconv::default()),
        "triple" => std::boxed::Box::new(TripleLstm::default()),
        "lip" => std::boxed::Box::new(LipLstm::default()),
        _ => return None,
    })
}

/// Test samples for Fig. 7: the median, 90th and 99th percentile of how far
/// the true path leaves the straight line, so the examples include turns.
fn example_indices(test: &[Sample]) -> Vec<usize> {
    let mut off: Vec<(f32, usize)> = test
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let f = s.future();
            (f.last().map_or(0.0, |p| p[0].abs()), i)
        })
        .collect();
    off.sort_by(|a, b| a.0.total_cmp(&b.0));
    if off.is_empty() {
        return vec![];
    }
    [0.5, 0.9, 0.99]
        .iter()
        .map(|q| off[((off.len() - 1) as f64 * q) as usize].1)
        .collect()
}

fn rows_of(flat: &[f32], t_pred: usize) -> Vec<Pose7> {
    flat.chunks_exact(7)
        .take(t_pred)
        .map(|c| {
            let mut p: Pose7 = c.try_into().expect("7 values");
            canonical(&mut p);
            p
        })
        .collect()
}

struct Dataset {
    name: String,
    /// What the CXA rows' provenance says of the training data.
    described: String,
    train: Vec<Sample>,
    test: Vec<Sample>,
    examples: Vec<usize>,
    /// The scene encoders that made the codes (embedded in the CXA rows' models).
    scene: Vec<SceneEncoder>,
    /// Validation samples for `--select` (empty without it).
    val: Vec<Sample>,
    /// With `--mirror-test`, the mirror image of each test sample (else empty).
    test_mirror: Vec<Sample>,
}

fn run_row(
    row: &Row,
    ds: &Dataset,
    a: &AblateArgs,
    init: Option<&Init>,
    out: &Path,
) -> Result<RowResult, String> {
    let t0 = Instant::now();
    let k = crate::data::CODE_DIM;
    let (t_obs, t_pred) = (crate::data::T_OBS, crate::data::T_PRED);
    let opts = FitOptions {
        epochs: a.baseline_epochs,
        batch: a.model.batch,
        lr: 1e-3,
        seed: a.model.seed,
    };
    let ex_samples: Vec<Sample> = ds.examples.iter().map(|&i| ds.test[i].clone()).collect();
    let mut res = RowResult {
        label: row.label.clone(),
        summary: Summary::default(),
        runs: 1,
        e_mse_std: None,
        seconds: 0.0,
        examples: vec![],
        scoring: scoring(a, row, init),
        recipe: String::new(),
    };
    match &row.method {
        Method::Baseline(name) if name == "random" => {
            let f = Features::new(&ds.test, &[], k, t_obs, t_pred);
            let runs: Vec<Summary> = (0..10)
                .map(|seed| score(&RandomSampling { seed }.predict(&f), &f))
                .collect();
            let e: Vec<f64> = runs.iter().map(|s| s.e_mse).collect();
            let mean = e.iter().sum::<f64>() / e.len() as f64;
            res.e_mse_std = Some(
                (e.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (e.len() - 1) as f64).sqrt(),
            );
            res.summary = Summary::mean(&runs);
            res.runs = runs.len();
            let fx = Features::new(&ex_samples, &[], k, t_obs, t_pred);
            let p = RandomSampling { seed: 0 }.predict(&fx);
            res.examples = p
                .chunks_exact(t_pred * 7)
                .map(|c| rows_of(c, t_pred))
                .collect();
        }
        Method::Baseline(key) => {
            let mut b = baseline(key, a).ok_or_else(|| format!("unknown baseline `{key}`"))?;
            let ftrain = Features::new(&ds.train, &row.modalities, k, t_obs, t_pred);
            b.fit(&ftrain, &opts, &mut |line| {
                eprintln!("  {}: {line}", row.label)
            })?;
            let f = Features::new(&ds.test, &row.modalities, k, t_obs, t_pred);
            res.summary = score(&b.predict(&f), &f);
            let fx = Features::new(&ex_samples, &row.modalities, k, t_obs, t_pred);
            res.examples = b
                .predict(&fx)
                .chunks_exact(t_pred * 7)
                .map(|c| rows_of(c, t_pred))
                .collect();
        }
        Method::Cxa(f, ms) => {
            let spec = a.model.spec(ms.clone(), *f)?;
            let scene: Vec<SceneEncoder> = ds
                .scene
                .iter()
                .filter(|e| ms.iter().any(|m| m.map() == Some(e.kind())))
                .cloned()
                .collect();
            let mut members = Vec::new();
            for seed in a.model.seed..a.model.seed + a.ensemble.max(1) {
                let cfg = ModelArgs {
                    seed,
                    ..a.model.clone()
                }
                .config(spec.clone(), ds.described.clone())?;
                let dir = if seed == a.model.seed {
                    row.key.clone()
                } else {
                    format!("{}-s{seed}", row.key)
                };
                let model = fit_cxa(
                    &out.join("runs").join(dir),
                    &cfg,
                    init,
                    &ds.train,
                    &ds.test,
                    &ds.val,
                    scene.clone(),
                )?;
                members.push(
                    Engine::new(&model, Precision::F32, kernels::detect())
                        .map_err(|e| e.to_string())?,
                );
            }
            let mut e = Mean(members);
            let mirrored = !ds.test_mirror.is_empty();
            let s = if mirrored {
                evaluate_mirrored_all(&mut e, &ds.test, &ds.test_mirror)
            } else {
                evaluate_all(&mut e, &ds.test)
            };
            res.summary = s.map_err(|f| f.describe(&row.label, &ds.test))?;
            let mut path = Forecast::default();
            for &i in &ds.examples {
                let s = &ds.test[i];
                if mirrored {
                    predict_mirrored(&mut e, s, &ds.test_mirror[i], &mut path)
                } else {
                    e.predict(&input_of(s), &mut path)
                }
                .map_err(|e| format!("{}: {e:?}", row.label))?;
                res.examples.push(path.poses().to_vec());
            }
        }
    }
    res.seconds = t0.elapsed().as_secs_f64();
    Ok(res)
}

pub fn ablate(a: &AblateArgs) -> Result<(), String> {
    super::selected_backend()?;
    let full = a
        .modalities
        .iter()
        .filter(|m| !m.is_empty())
        .map(|m| modality(m))
        .collect::<Result<Vec<_>, _>>()?;
    let init = a.init.as_deref().map(Init::load).transpose()?;
    let init = init.as_ref();
    let extra = a
        .extra_data
        .iter()
        .map(DataSet::open)
        .collect::<Result<Vec<_>, _>>()?;
    let recipe = recipe(&extra, init);
    let mut all_rows = rows(&a.tables, &full);
    for r in all_rows.iter_mut() {
        let s = scoring(a, r, init);
        if !s.is_empty() {
            r.label = format!("{} ({s})", r.label);
        }
    }
    let skipped = |r: &Row| a.skip.iter().any(|s| r.key.starts_with(s.as_str()));
    // Every CXA row that will run must have the init model's architecture.
    if let Some(i) = init {
        for r in all_rows.iter().filter(|r| !skipped(r)) {
            if let Method::Cxa(f, ms) = &r.method {
                i.check_spec(&a.model.spec(ms.clone(), *f)?).map_err(|e| {
                    format!("row {}: {e}; choose its rows with --tables / --skip", r.key)
                })?;
            }
        }
    }
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let mut per_dataset = Vec::new();
    for dir in &a.data {
        let set = DataSet::open(&DataArg::from(dir.as_path()))?;
        let name = set.name.clone();
        let out = a.out.join(&name);
        std::fs::create_dir_all(out.join("rows")).map_err(|e| format!("{}: {e}", out.display()))?;
        let mut train = load_split(dir, Split::Train, a.limit)?;
        if a.train_stride > 1 {
            train = train.into_iter().step_by(a.train_stride).collect();
        }
        a.model.augment(&mut train)?;
        // The extra training data, read for each fold (not held across folds).
        let mut extras = Vec::with_capacity(extra.len());
        for x in &extra {
            let mut t = load_split(&x.dir, Split::Train, a.limit)?;
            if a.train_stride > 1 {
                t = t.into_iter().step_by(a.train_stride).collect();
            }
            a.model.augment(&mut t)?;
            extras.push(t);
        }
        let mut test = load_split(dir, Split::Test, a.test_limit)?;
        let mut test_mirror = match a.mirror_test {
            true => test
                .iter()
                .map(|s| mirrored(s, crate::frame::Camera::default().cx))
                .collect::<Result<Vec<_>, _>>()?,
            false => Vec::new(),
        };
        // Autoencoders only for the map streams of rows that will run.
        let ms: Vec<Modality> = all_rows
            .iter()
            .filter(|r| !skipped(r))
            .flat_map(|r| r.modalities.iter().copied())
            .collect();
        // (With --init, its encoders: codes mean what they meant in pretraining.)
        let scene = match init {
            Some(i) => {
                encode_with(&mut train, &i.file.scene)?;
                encode_with(&mut test, &i.file.scene)?;
                i.file.scene.clone()
            }
            None => codes_from_maps(
                &out.join("scene-encoders.postcard"),
                &mut train,
                &mut test,
                &ms,
                a.scene_epochs,
            )?,
        };
        for t in extras.iter_mut() {
            encode_with(t, &scene)?;
        }
        // A modality is in play when the training set has it; rows needing
        // another are reported as skipped. All rows then see the same samples.
        let wanted: Vec<Modality> = {
            let mut v: Vec<Modality> = all_rows.iter().flat_map(|r| r.modalities.clone()).collect();
            v.sort_by_key(|m| m.name());
            v.dedup();
            v
        };
        let have: Vec<Modality> = wanted
            .iter()
            .copied()
            .filter(|m| {
                train
                    .iter()
                    .any(|s| missing(s, &[*m], crate::data::CODE_DIM).is_none())
            })
            .collect();
        train.retain(|s| missing(s, &have, crate::data::CODE_DIM).is_none());
        for (x, mut t) in extra.iter().zip(extras) {
            t.retain(|s| missing(s, &have, crate::data::CODE_DIM).is_none());
            let t = weighted(t, x.weight);
            eprintln!("{name}: {} training samples from {} added", t.len(), x.name);
            train.extend(t);
        }
        let mut val = a.model.val_set(&[dir.as_path()])?;
        encode_with(&mut val, &scene)?;
        val.retain(|s| missing(s, &have, crate::data::CODE_DIM).is_none());
        encode_with(&mut test_mirror, &scene)?;
        let keep: Vec<bool> = test
            .iter()
            .map(|s| missing(s, &have, crate::data::CODE_DIM).is_none())
            .collect();
        let kept = |v: Vec<Sample>| -> Vec<Sample> {
            v.into_iter()
                .zip(&keep)
                .filter(|(_, k)| **k)
                .map(|(s, _)| s)
                .collect()
        };
        let test = kept(test);
        let test_mirror = if test_mirror.is_empty() {
            test_mirror
        } else {
            kept(test_mirror)
        };
        if train.is_empty() || test.is_empty() {
            return Err(format!(
                "{}: no train or test samples with {have:?}",
                dir.display()
            ));
        }
        eprintln!(
            "{}: {} train, {} test samples; modalities available {have:?}",
            dir.display(),
            train.len(),
            test.len()
        );
        let examples = example_indices(&test);
        let described = describe_all(
            &std::iter::once(set)
                .chain(extra.iter().cloned())
                .collect::<Vec<_>>(),
        );
        let ds = Dataset {
            name: name.clone(),
            described,
            train,
            test,
            examples,
            scene,
            val,
            test_mirror,
        };
        let mut results: Vec<Outcome> = Vec::new();
        let mut done_keys: Vec<String> = Vec::new();
        for row in &all_rows {
            if skipped(row) {
                results.push((row.clone(), None, "skipped (--skip)".into()));
                continue;
            }
            if let Some(m) = row.modalities.iter().find(|m| !have.contains(m)) {
                results.push((
                    row.clone(),
                    None,
                    format!("skipped: the data has no {m:?} input"),
                ));
                continue;
            }
            let cache = out.join("rows").join(format!("{}.toml", row.key));
            // A cached row counts only if it was scored the same way.
            let cached = std::fs::read_to_string(&cache)
                .ok()
                .and_then(|t| toml::from_str::<RowResult>(&t).ok());
            let res =
                match cached.filter(|r| r.scoring == scoring(a, row, init) && r.recipe == recipe) {
                    Some(r) => r,
                    None => {
                        if done_keys.contains(&row.key) {
                            continue;
                        }
                        eprintln!("{name}: {} ({})", row.label, row.key);
                        let r = RowResult {
                            recipe: recipe.clone(),
                            ..run_row(row, &ds, a, init, &out)?
                        };
                        std::fs::write(&cache, toml::to_string(&r).map_err(|e| e.to_string())?)
                            .map_err(|e| format!("{}: {e}", cache.display()))?;
                        r
                    }
                };
            done_keys.push(row.key.clone());
            results.push((
                row.clone(),
                Some(RowResult {
                    label: row.label.clone(),
                    ..res
                }),
                String::new(),
            ));
        }
        write_tables(&out, &name, &recipe, &results)?;
        write_charts(&out, &ds, &results)?;
        per_dataset.push((name, results));
    }
    if per_dataset.len() > 1 {
        write_average(&a.out, &per_dataset)?;
    }
    eprintln!("wrote {}", a.out.display());
    Ok(())
}
