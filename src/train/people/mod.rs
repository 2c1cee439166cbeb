//! The trainer of the learned people forecaster (`model::people`): samples
//! from real tracks (ETH/UCY, TrajNet) as the runtime's tracker would give
//! them, a small MLP trained in burn, its offline evaluation against
//! constant velocity leave-one-scene-out (`docs/people-forecaster.md`).

pub mod eval;
pub mod fit;
pub mod harvest;
pub mod samples;
#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};

use clap::Args;

use self::fit::{PeopleConfig, PeopleLoss};
use self::samples::{Draw, Raw, Source, all_samples, draw, split_samples};
use crate::model::people::PeopleFile;
use crate::sim::world::rng::Rng;

/// The scenes a fold holds out or `people-eval` tests on.
pub const TEST_SCENES: [&str; 5] = ["eth", "hotel", "zara1", "zara2", "trajnet"];

/// `egonav-train people-train`.
#[derive(Args, Debug)]
pub struct PeopleTrainCmd {
    /// The ETH/UCY folder (scene folders eth, hotel, zara1, zara2, univ).
    #[arg(long)]
    pub eth_ucy: PathBuf,
    /// The TrajNet folder (stanford/, crowds/, mot/); not read with --holdout trajnet.
    #[arg(long)]
    pub trajnet: Option<PathBuf>,
    /// The scene left out: eth, hotel, zara1, zara2, trajnet, or none (the shipped model).
    #[arg(long)]
    pub holdout: String,
    /// Run directory: model.egm, model-int8.egm, log.csv, data.txt.
    #[arg(long)]
    pub run: PathBuf,
    #[arg(long, value_delimiter = ',', default_value = "64,64")]
    pub hidden: Vec<u32>,
    #[arg(long, default_value_t = 20)]
    pub epochs: usize,
    #[arg(long, default_value_t = 256)]
    pub batch: usize,
    #[arg(long, default_value_t = 2e-3)]
    pub lr: f64,
    /// Cosine decay of the learning rate to this (0: constant).
    #[arg(long, default_value_t = 1e-4)]
    pub lr_final: f64,
    /// The tracker's noise scale on the inputs (0: clean, the whole history).
    #[arg(long, default_value_t = 1.0)]
    pub noise: f32,
    /// Mirror half the samples (x → −x in the person's frame), drawn afresh each epoch.
    #[arg(long)]
    pub mirror: bool,
    /// distance (mean per-step Euclidean, ADE-like) or mse.
    #[arg(long, default_value = "distance")]
    pub loss: String,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Export the epoch with the lowest validation loss instead of the last.
    #[arg(long)]
    pub select: bool,
    /// Also train on the runtime's own tracks harvested by `closed-loop
    /// --people-harvest DIR` (repeatable; the held-out fold's walks left out).
    #[arg(long)]
    pub harvest: Vec<PathBuf>,
}

/// `egonav-train people-eval`.
#[derive(Args, Debug)]
pub struct PeopleEvalCmd {
    #[arg(long)]
    pub eth_ucy: PathBuf,
    #[arg(long)]
    pub trajnet: Option<PathBuf>,
    /// A model file (tested on every scene), or a recipe directory of fold
    /// runs (`fold-<scene>/model-int8.egm` tested on its own held-out scene).
    #[arg(long = "model")]
    pub models: Vec<PathBuf>,
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "eth,hotel,zara1,zara2,trajnet"
    )]
    pub scenes: Vec<String>,
    /// The tracker's noise scale (0: clean inputs, the whole history).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f32,
    /// Seed of the stand-in wearers and of the noise.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Also write the table here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Test instead on the validation parts of this fold's training
    /// recordings (the choices of the recipe are made there, never on a
    /// held-out scene); the model arguments must be files.
    #[arg(long)]
    pub on_val: Option<String>,
}

/// A seed for a recording: the same wearers whatever else is loaded.
fn file_seed(seed: u64, file: &str) -> u64 {
    file.bytes().fold(seed ^ 0xCBF2_9CE4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01B3)
    })
}

fn check_scene(s: &str) -> Result<(), String> {
    if TEST_SCENES.contains(&s) {
        Ok(())
    } else {
        Err(format!("unknown scene `{s}` ({})", TEST_SCENES.join(", ")))
    }
}

/// The training data of a fold: every recording but the held-out scene's
/// (`none`: all), each cut into its first 80 % (train) and last 20 % (val).
pub fn fold_data(sources: &[Source], holdout: &str, seed: u64) -> (Vec<Raw>, Vec<Raw>, String) {
    let (mut train, mut val) = (Vec::new(), Vec::new());
    let mut files = Vec::new();
    for s in sources.iter().filter(|s| s.scene != holdout) {
        let mut rng = Rng::new(file_seed(seed, &s.file));
        let (a, b) = split_samples(s, &mut rng);
        files.push(format!(
            "{} (sha256 {}, {} train + {} val samples)",
            s.file,
            s.sha256,
            a.len(),
            b.len()
        ));
        train.extend(a);
        val.extend(b);
    }
    let describe = format!(
        "held out: {holdout}; each recording's last {:.0} % in time is validation; recordings: {}",
        samples::VAL_FRACTION * 100.0,
        files.join("; ")
    );
    (train, val, describe)
}

pub fn people_train(a: &PeopleTrainCmd) -> Result<(), String> {
    if a.holdout != "none" {
        check_scene(&a.holdout)?;
    }
    let trajnet = if a.holdout == "trajnet" {
        None
    } else {
        Some(
            a.trajnet
                .as_deref()
                .ok_or("--trajnet DIR is needed (every fold but --holdout trajnet trains on it)")?,
        )
    };
    let cfg = PeopleConfig {
        hidden: a.hidden.clone(),
        epochs: a.epochs,
        batch: a.batch,
        lr: a.lr,
        lr_final: (a.lr_final > 0.0).then_some(a.lr_final),
        noise: a.noise,
        mirror: a.mirror,
        loss: PeopleLoss::parse(&a.loss)?,
        seed: a.seed,
        select: a.select,
    };
    if cfg.hidden.is_empty() || !(cfg.noise.is_finite() && cfg.noise >= 0.0) {
        return Err("--hidden needs at least one width, --noise a number ≥ 0".into());
    }
    // The widths the runtime's file allows, checked before any training.
    crate::model::people::random(&cfg.hidden, 0)
        .validate()
        .map_err(|e| format!("--hidden: {e}"))?;
    let sources = samples::load(&a.eth_ucy, trajnet)?;
    let (train, val, describe) = fold_data(&sources, &a.holdout, a.seed);
    let extra = if a.harvest.is_empty() {
        harvest::Harvested::default()
    } else {
        harvest::load(&a.harvest, &a.holdout)?
    };
    let describe = if a.harvest.is_empty() {
        describe
    } else {
        format!("{describe}; {}", extra.describe)
    };
    eprintln!(
        "people-train {}: {} train samples, {} val samples (of them harvested: {} and {})",
        a.run.display(),
        train.len() + extra.train.len(),
        val.len() + extra.val.len(),
        extra.train.len(),
        extra.val.len()
    );
    let t = fit::train(&cfg, &train, &val, &extra, &describe, &mut |e| {
        eprintln!(
            "epoch {:>3}: train {:.4}  val {:.4}  ({:.1} s)",
            e.epoch, e.train_loss, e.val_loss, e.seconds
        )
    })?;
    std::fs::create_dir_all(&a.run).map_err(|e| format!("{}: {e}", a.run.display()))?;
    let data = a.run.join("data.txt");
    std::fs::write(&data, describe.replace("; ", "\n") + "\n")
        .map_err(|e| format!("{}: {e}", data.display()))?;
    let (f, q) = fit::save_run(&a.run, &t)?;
    eprintln!(
        "epoch {} exported: {} and {}",
        t.chosen_epoch,
        f.display(),
        q.display()
    );
    Ok(())
}

/// The model `arg` names for `scene`: a file, or a recipe directory's fold.
fn model_for(arg: &Path, scene: &str) -> PathBuf {
    if arg.is_dir() {
        arg.join(format!("fold-{scene}")).join("model-int8.egm")
    } else {
        arg.to_path_buf()
    }
}

fn label(arg: &Path) -> String {
    if arg.is_dir() {
        format!("{} folds (int8, scene held out)", arg.display())
    } else {
        arg.display().to_string()
    }
}

/// The evaluation rows: per scene, constant velocity and each model.
pub fn evaluate(
    sources: &[Source],
    scenes: &[String],
    models: &[PathBuf],
    noise: f32,
    seed: u64,
) -> Result<Vec<eval::Row>, String> {
    let mut rows = Vec::new();
    for scene in scenes {
        check_scene(scene)?;
        let files: Vec<PeopleFile> = models
            .iter()
            .map(|m| PeopleFile::load(&model_for(m, scene)).map_err(|e| e.to_string()))
            .collect::<Result<_, _>>()?;
        let mut cv = eval::Errors::default();
        let mut errs = vec![eval::Errors::default(); files.len()];
        let mut any = false;
        for s in sources.iter().filter(|s| s.scene == *scene) {
            any = true;
            let mut rng = Rng::new(file_seed(seed, &s.file));
            let how = Draw {
                noise,
                mirror: false,
            };
            for r in all_samples(&s.rec, &mut rng) {
                let d = draw(&r, how, &mut rng);
                cv.add(&eval::cv_forecast(&d), &d);
                for (m, e) in files.iter().zip(errs.iter_mut()) {
                    e.add(&eval::model_forecast(m, &d), &d);
                }
            }
        }
        if !any {
            return Err(format!(
                "scene {scene}: no recordings (is --trajnet given?)"
            ));
        }
        rows.push(eval::Row {
            scene: scene.clone(),
            predictor: "constant velocity".into(),
            errors: cv,
        });
        for (m, e) in models.iter().zip(errs) {
            rows.push(eval::Row {
                scene: scene.clone(),
                predictor: label(m),
                errors: e,
            });
        }
    }
    Ok(rows)
}

/// The rows of models (files) on the validation parts of fold `holdout`'s
/// training recordings.
pub fn evaluate_val(
    sources: &[Source],
    holdout: &str,
    models: &[PathBuf],
    noise: f32,
    seed: u64,
) -> Result<Vec<eval::Row>, String> {
    let files: Vec<PeopleFile> = models
        .iter()
        .map(|m| PeopleFile::load(m).map_err(|e| e.to_string()))
        .collect::<Result<_, _>>()?;
    let (_, val, _) = fold_data(sources, holdout, seed);
    let mut rng = Rng::new(seed);
    let mut cv = eval::Errors::default();
    let mut errs = vec![eval::Errors::default(); files.len()];
    let how = Draw {
        noise,
        mirror: false,
    };
    for r in &val {
        let d = draw(r, how, &mut rng);
        cv.add(&eval::cv_forecast(&d), &d);
        for (m, e) in files.iter().zip(errs.iter_mut()) {
            e.add(&eval::model_forecast(m, &d), &d);
        }
    }
    let scene = format!("val (fold {holdout})");
    let mut rows = vec![eval::Row {
        scene: scene.clone(),
        predictor: "constant velocity".into(),
        errors: cv,
    }];
    for (m, e) in models.iter().zip(errs) {
        rows.push(eval::Row {
            scene: scene.clone(),
            predictor: label(m),
            errors: e,
        });
    }
    Ok(rows)
}

pub fn people_eval(a: &PeopleEvalCmd) -> Result<(), String> {
    if !(a.noise.is_finite() && a.noise >= 0.0) {
        return Err("--noise must be a number ≥ 0".into());
    }
    let sources = samples::load(&a.eth_ucy, a.trajnet.as_deref())?;
    let rows = match &a.on_val {
        Some(h) => {
            if h != "none" {
                check_scene(h)?;
            }
            evaluate_val(&sources, h, &a.models, a.noise, a.seed)?
        }
        None => evaluate(&sources, &a.scenes, &a.models, a.noise, a.seed)?,
    };
    let mode = if a.noise > 0.0 {
        format!(
            "noisy inputs (--noise {}: tracker noise, history cut to 0.4-2.8 s)",
            a.noise
        )
    } else {
        "clean inputs (--noise 0), the whole history (up to 2.8 s)".into()
    };
    let text = format!(
        "people-eval, {mode}, seed {}: displacement error at 1, 2, 3 s and mean up to 3 s (every 0.2 s)\n\n{}",
        a.seed,
        eval::table(&rows)
    );
    print!("{text}");
    if let Some(out) = &a.out {
        std::fs::write(out, &text).map_err(|e| format!("{}: {e}", out.display()))?;
    }
    Ok(())
}
