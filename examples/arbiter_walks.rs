//! Offline study of the runtime's arbitration (`predict::arbiter`) on a
//! dataset: each wearer's samples in time order are one walk, fed to the
//! runtime's own `Arbiter` exactly as `Fallback` feeds it, for a grid of
//! settings. The model's and constant velocity's paths are computed once per
//! sample (the runtime engine, the model's own scene encoders), so a grid
//! costs seconds. `--min-walk N` keeps walks of at least N predictions (the
//! device is worn for minutes; a wearer track of a few seconds is mostly
//! the arbiter's start). Choose settings on validation data (a fold's `val/`,
//! `--split train`), never on a test split.
//!
//! cargo run --release --features train --example arbiter_walks -- \
//!     --data DATA/eth/val --split train --model RUN/model.egm [--data ...] \
//!     [--min-walk N] [--grid]
//!
//! Without `--grid` it scores the model alone and the default settings.

use std::collections::BTreeMap;
use std::path::PathBuf;

use egonav::data::Split;
use egonav::model::ModelFile;
use egonav::predict::arbiter::{Arbiter, ArbiterConfig, CV, MODEL, Source, USED};
use egonav::predict::cv::ConstantVelocity;
use egonav::predict::engine::{Engine, Precision, kernels};
use egonav::predict::{ModelInput, Path, Predictor};
use egonav::train::cli::load_split;
use egonav::train::eval::input_of;
use egonav::train::scene_ae::encode_with;

struct Step {
    input: ModelInput,
    model: Option<Path>,
    cv: Option<Path>,
}

/// Scene name → walks (one per wearer track, in time order).
type Walks = BTreeMap<String, Vec<Vec<Step>>>;

fn load(
    dirs: &[PathBuf],
    split: Split,
    model: &ModelFile,
    min_walk: usize,
) -> Result<Walks, String> {
    let mut engine =
        Engine::new(model, Precision::Int8, kernels::detect()).map_err(|e| e.to_string())?;
    let mut walks: Walks = BTreeMap::new();
    for dir in dirs {
        let mut samples = load_split(dir, split, 0)?;
        encode_with(&mut samples, &model.scene)?;
        samples.sort_by(|a, b| {
            (&a.meta.scene, a.meta.episode, a.meta.t0_us).cmp(&(
                &b.meta.scene,
                b.meta.episode,
                b.meta.t0_us,
            ))
        });
        let mut key = None;
        for s in &samples {
            let mut input = input_of(s);
            input.t0_us = s.meta.t0_us;
            let mut m = Path::default();
            let mut c = Path::default();
            let model_ok = engine.predict(&input, &mut m).is_ok();
            let cv_ok = ConstantVelocity.predict(&input, &mut c).is_ok();
            let k = (s.meta.scene.clone(), s.meta.episode);
            let ws = walks.entry(scene_of(dir, &s.meta.scene)).or_default();
            if key.as_ref() != Some(&k) {
                ws.push(Vec::new());
                key = Some(k);
            }
            ws.last_mut().unwrap().push(Step {
                input,
                model: model_ok.then_some(m),
                cv: cv_ok.then_some(c),
            });
        }
    }
    for ws in walks.values_mut() {
        ws.retain(|w| w.len() >= min_walk);
    }
    Ok(walks)
}

/// Folds are named by their folder (`eth`, `eth/val` → `eth`).
fn scene_of(dir: &std::path::Path, scene: &str) -> String {
    let name = |p: &std::path::Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
    match name(dir).as_deref() {
        Some("val") => dir
            .parent()
            .and_then(name)
            .unwrap_or_else(|| scene.to_string()),
        Some(n) => n.to_string(),
        None => scene.to_string(),
    }
}

/// Mean ADE of (used, model, CV) per scene, and the share of time on the model.
fn run(walks: &Walks, cfg: &ArbiterConfig) -> BTreeMap<String, ([f64; 3], u64, f64)> {
    let mut out = BTreeMap::new();
    for (scene, ws) in walks {
        let (mut ade, mut n, mut model_us, mut all_us) = ([0f64; 3], 0u64, 0u64, 0u64);
        for w in ws {
            let mut a = Arbiter::new(cfg);
            for s in w {
                let source = if s.model.is_some() && a.preferred() == Source::Model {
                    Source::Model
                } else {
                    Source::ConstantVelocity
                };
                a.on_prediction(&s.input, source, s.model.as_ref(), s.cv.as_ref());
            }
            for row in [USED, MODEL, CV] {
                ade[row] += a.score.ade_m[row];
            }
            n += a.score.n;
            model_us += a.in_use_us[0];
            all_us += a.in_use_us[0] + a.in_use_us[1];
        }
        out.insert(
            scene.clone(),
            (
                ade.map(|x| x / n.max(1) as f64),
                n,
                model_us as f64 / all_us.max(1) as f64,
            ),
        );
    }
    out
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (mut dirs, mut split, mut model, mut min_walk, mut full) =
        (Vec::new(), Split::Test, None, 1, false);
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a == "--grid" {
            full = true;
            continue;
        }
        let v = it.next().ok_or(format!("{a} needs a value"))?;
        match a.as_str() {
            "--data" => dirs.push(PathBuf::from(v)),
            "--split" => {
                split = Split::ALL
                    .into_iter()
                    .find(|s| s.name() == v)
                    .ok_or(format!("--split {v}"))?
            }
            "--model" => model = Some(PathBuf::from(v)),
            "--min-walk" => min_walk = v.parse().map_err(|_| format!("--min-walk {v}"))?,
            _ => return Err(format!("unknown option {a}")),
        }
    }
    let model = ModelFile::load(&model.ok_or("--model FILE")?).map_err(|e| e.to_string())?;
    let walks = load(&dirs, split, &model, min_walk)?;
    let mut grid = vec![
        (
            "off".to_string(),
            ArbiterConfig {
                enabled: false,
                ..ArbiterConfig::default()
            },
        ),
        ("default".to_string(), ArbiterConfig::default()),
    ];
    // The grid the defaults were chosen from (on validation walks only).
    for tau in [2.0, 4.0, 8.0, 16.0].into_iter().filter(|_| full) {
        for to_cv in [0.0, 0.05, 0.1, 0.2] {
            for gap in [0.02, 0.05, 0.1] {
                for clip_mps in [0.3, 10.0] {
                    for min_pairs in [3, 12] {
                        for start_on_cv in [false, true] {
                            let c = ArbiterConfig {
                                tau_s: tau,
                                to_cv,
                                to_model: to_cv - gap,
                                clip_mps,
                                min_pairs,
                                start_on_cv,
                                ..ArbiterConfig::default()
                            };
                            let name = format!(
                                "tau {tau} to_cv {to_cv} gap {gap} clip {clip_mps} min {min_pairs} cv-start {start_on_cv}"
                            );
                            grid.push((name, c));
                        }
                    }
                }
            }
        }
    }
    println!(
        "| setting | scene | n | used ADE | model ADE | CV ADE | used vs CV | model vs CV | model share |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (name, cfg) in &grid {
        let r = run(&walks, cfg);
        let mut mean = [0f64; 3];
        for (scene, (ade, n, share)) in &r {
            println!(
                "| {name} | {scene} | {n} | {:.4} | {:.4} | {:.4} | {:+.2} % | {:+.2} % | {:.2} |",
                ade[USED],
                ade[MODEL],
                ade[CV],
                100.0 * (ade[USED] / ade[CV] - 1.0),
                100.0 * (ade[MODEL] / ade[CV] - 1.0),
                share
            );
            for row in 0..3 {
                mean[row] += ade[row] / r.len() as f64;
            }
        }
        println!(
            "| {name} | mean | | {:.4} | {:.4} | {:.4} | {:+.2} % | {:+.2} % | |",
            mean[USED],
            mean[MODEL],
            mean[CV],
            100.0 * (mean[USED] / mean[CV] - 1.0),
            100.0 * (mean[MODEL] / mean[CV] - 1.0)
        );
    }
    Ok(())
}
