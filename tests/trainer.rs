//! The trainer (feature `train`): the burn model and the runtime engine compute
//! the same function on the same weights; training lowers the loss, resumes
//! where it stopped, and exports a file the runtime runs.
#![cfg(feature = "train")]

use burn::tensor::{Tensor, TensorData};

use egonav::data::synth::{GenConfig, generate};
use egonav::model::{Fusion, Modality, ModelSpec, Norm, Output, PosEncoding};
use egonav::predict::engine::{Engine, Precision, kernels};
use egonav::predict::{ModelInput, Path as Forecast, Predictor};
use egonav::train::Backend;
use egonav::train::export::export;
use egonav::train::features::Features;
use egonav::train::fit::{Run, TrainConfig};
use egonav::train::model::Cxa;

fn spec(fusion: Fusion, modalities: Vec<Modality>, pos: PosEncoding) -> ModelSpec {
    ModelSpec {
        d_model: 32,
        ff: 64,
        heads: 4,
        enc_layers: 2,
        dec_layers: 2,
        t_obs: 3,
        t_pred: 7,
        modalities,
        fusion,
        pos,
        code_dim: 24,
        output: Output::Absolute,
    }
}

#[test]
fn burn_and_the_engine_agree_to_1e4_for_every_fusion() {
    let dev = burn::tensor::Device::<Backend>::default();
    let mut rng = egonav::model::random::SplitMix(3);
    for (fusion, mods, pos, output) in [
        (
            Fusion::Cxa,
            vec![Modality::Pose, Modality::Semantics],
            PosEncoding::Sinusoidal,
            Output::Absolute,
        ),
        (
            Fusion::Cxa,
            vec![Modality::Box],
            PosEncoding::Learned,
            Output::Absolute,
        ),
        (
            Fusion::AvgPool,
            vec![Modality::Center, Modality::Depth],
            PosEncoding::Sinusoidal,
            Output::Absolute,
        ),
        (
            Fusion::MaxPool,
            vec![Modality::Pose],
            PosEncoding::Sinusoidal,
            Output::Absolute,
        ),
        (
            Fusion::Linear,
            vec![Modality::Box, Modality::Semantics],
            PosEncoding::Learned,
            Output::Absolute,
        ),
        (
            Fusion::Cxa,
            vec![Modality::Pose],
            PosEncoding::Sinusoidal,
            Output::CvResidual,
        ),
        (
            Fusion::Cxa,
            vec![Modality::Pose, Modality::Goal],
            PosEncoding::Sinusoidal,
            Output::CvResidual,
        ),
    ] {
        let sp = ModelSpec {
            output,
            ..spec(fusion, mods.clone(), pos)
        };
        let mut model = Cxa::<Backend>::new(&sp, &dev);
        // A residual model starts with a zero head (exactly constant velocity); give it weights.
        model.head = burn::nn::LinearConfig::new(32, 7).init(&dev);
        let norm_y = Norm {
            mean: vec![0.1, 0.0, 0.5, 0.0, 0.01, 0.0, 0.95],
            std: vec![0.3, 0.05, 1.2, 0.02, 0.1, 0.02, 0.05],
        };
        let norms: Vec<Norm> = mods
            .iter()
            .map(|m| {
                let d = m.dim(sp.code_dim as usize);
                Norm {
                    mean: (0..d).map(|_| 100.0 * rng.unit()).collect(),
                    std: (0..d).map(|_| 50.0 + 10.0 * rng.unit()).collect(),
                }
            })
            .collect();
        let file = export(&model, &sp, norm_y.clone(), norms.clone(), "test".into()).unwrap();
        // Raw inputs for the engine; the same, normalised, for burn.
        let mut input = ModelInput::zeroed(3, 7, 0.5);
        for t in 0..3 {
            let a = 0.05 * t as f32;
            input.y[t] = [
                0.1 * t as f32,
                0.01,
                0.6 * t as f32,
                0.0,
                (a / 2.0).sin(),
                0.0,
                (a / 2.0).cos(),
            ];
            input.centers[t]
                .iter_mut()
                .for_each(|v| *v = 240.0 + 100.0 * rng.unit());
            input.boxes[t]
                .iter_mut()
                .for_each(|v| *v = 240.0 + 100.0 * rng.unit());
            input.keypoints[t]
                .iter_mut()
                .for_each(|v| *v = 240.0 + 100.0 * rng.unit());
        }
        let mut codes = [[0f32; egonav::frame::MAX_CODE]; egonav::predict::MAX_OBS];
        codes
            .iter_mut()
            .flatten()
            .for_each(|v| *v = 100.0 * rng.unit());
        input.semantics = Some(codes);
        input.depth = Some(codes);
        input.code_dim = sp.code_dim as usize;
        input.goal = Some([3.0 * rng.unit() - 1.5, 6.0 + 4.0 * rng.unit()]);
        let tensor = |rows: Vec<Vec<f32>>, n: &Norm| {
            let d = rows[0].len();
            let flat: Vec<f32> = rows
                .iter()
                .flat_map(|r| {
                    r.iter()
                        .enumerate()
                        .map(|(j, v)| (v - n.mean[j]) / n.std[j])
                })
                .collect();
            Tensor::<Backend, 3>::from_data(TensorData::new(flat, [1, 3, d]), &dev)
        };
        let mut xs = vec![tensor(
            (0..3).map(|t| input.y[t].to_vec()).collect(),
            &norm_y,
        )];
        for (m, n) in mods.iter().zip(&norms) {
            let k = sp.code_dim as usize;
            let rows = (0..3)
                .map(|t| match m {
                    Modality::Center => input.centers[t].to_vec(),
                    Modality::Box => input.boxes[t].to_vec(),
                    Modality::Pose => input.keypoints[t].to_vec(),
                    Modality::Semantics | Modality::Depth => codes[t][..k].to_vec(),
                    Modality::Goal => egonav::io::goal_row(&input.y[t], input.goal).to_vec(),
                })
                .collect();
            xs.push(tensor(rows, n));
        }
        let out: Vec<f32> = model.forward(&xs).into_data().to_vec::<f32>().unwrap();
        let mut want = Vec::new();
        for step in 0..7 {
            let mut p: Vec<f32> = (0..7)
                .map(|j| out[step * 7 + j] * norm_y.std[j] + norm_y.mean[j])
                .collect();
            let qn = p[3..].iter().map(|v| v * v).sum::<f32>().sqrt()
                * if p[6] < 0.0 { -1.0 } else { 1.0 };
            p[3..].iter_mut().for_each(|v| *v /= qn);
            want.push(p);
        }
        let mut engine = Engine::new(&file, Precision::F32, kernels::detect()).unwrap();
        let mut got = Forecast::default();
        engine.predict(&input, &mut got).unwrap();
        for (g, w) in got.poses().iter().zip(&want) {
            for j in 0..7 {
                let rel = (g[j] - w[j]).abs() / w[j].abs().max(0.1);
                assert!(
                    rel < 1e-4,
                    "{fusion:?} {mods:?} {pos:?} {output:?}: engine {g:?} vs burn {w:?}"
                );
            }
        }
    }
}

#[test]
fn training_lowers_the_loss_resumes_and_exports_a_runnable_model() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let gcfg = GenConfig {
        seed: 5,
        train: 240,
        test: 60,
        ..GenConfig::default()
    };
    generate(&gcfg, &data, &mut |_, _, _| {}).unwrap();
    let train = egonav::train::cli::load_split(&data, egonav::data::Split::Train, 0).unwrap();
    let test = egonav::train::cli::load_split(&data, egonav::data::Split::Test, 0).unwrap();
    let sp = ModelSpec {
        d_model: 16,
        ff: 32,
        enc_layers: 1,
        dec_layers: 1,
        ..spec(Fusion::Cxa, vec![Modality::Box], PosEncoding::Sinusoidal)
    };
    let ft = Features::new(&train, &sp.modalities, 648, 3, 7);
    let fe = Features::new(&test, &sp.modalities, 648, 3, 7);
    let run = Run {
        dir: dir.path().join("run"),
    };
    let mut cfg = TrainConfig {
        spec: sp.clone(),
        epochs: 2,
        batch: 32,
        lr: 2e-3,
        lr_final: Some(5e-4),
        loss: egonav::train::fit::Loss::Raw,
        seed: 1,
        dropout: 0.0,
        data: "synthetic".into(),
    };
    let mut losses = Vec::new();
    run.train(
        &cfg,
        &ft,
        Some(&fe),
        None,
        |e, _| losses.push(e.train_loss),
        |_, _| {},
    )
    .unwrap();
    cfg.epochs = 8;
    let model = run
        .train(
            &cfg,
            &ft,
            Some(&fe),
            None,
            |e, _| losses.push(e.train_loss),
            |_, _| {},
        )
        .unwrap();
    assert_eq!(
        losses.len(),
        8,
        "the second call resumes after epoch 2: {losses:?}"
    );
    assert!(losses[7] < 0.8 * losses[0], "loss did not fall: {losses:?}");
    let log = std::fs::read_to_string(run.dir.join("log.csv")).unwrap();
    assert_eq!(log.lines().count(), 9, "{log}");
    // A different run in the same directory is refused.
    let other = TrainConfig {
        lr: 1.0,
        ..cfg.clone()
    };
    assert!(
        run.train(&other, &ft, None, None, |_, _| {}, |_, _| {})
            .is_err()
    );
    // The export loads from disk and runs in the runtime engine, f32 and int8.
    let on_disk = egonav::model::ModelFile::load(&run.dir.join("model.egm")).unwrap();
    assert_eq!(on_disk, model);
    for (m, p) in [
        (model.clone(), Precision::F32),
        (model.quantized(), Precision::Int8),
    ] {
        let mut e = Engine::new(&m, p, kernels::detect()).unwrap();
        let (s, failed) = egonav::train::eval::evaluate(&mut e, &test);
        assert_eq!(failed, 0);
        assert!(s.e_mse.is_finite() && s.n == test.len());
    }
}

/// With a validation set the export is the epoch of lowest validation loss,
/// which the log and the provenance name.
#[test]
fn a_validation_set_selects_the_exported_epoch() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    generate(
        &GenConfig {
            seed: 6,
            train: 160,
            test: 40,
            ..GenConfig::default()
        },
        &data,
        &mut |_, _, _| {},
    )
    .unwrap();
    let train = egonav::train::cli::load_split(&data, egonav::data::Split::Train, 0).unwrap();
    let val = egonav::train::cli::load_split(&data, egonav::data::Split::Test, 0).unwrap();
    let sp = ModelSpec {
        d_model: 16,
        ff: 32,
        enc_layers: 1,
        dec_layers: 1,
        ..spec(Fusion::Cxa, vec![], PosEncoding::Sinusoidal)
    };
    let ft = Features::new(&train, &sp.modalities, 648, 3, 7);
    let fv = Features::new(&val, &sp.modalities, 648, 3, 7);
    let run = Run {
        dir: dir.path().join("run"),
    };
    // A large constant rate, so the validation loss does not simply fall.
    let cfg = TrainConfig {
        spec: sp,
        epochs: 5,
        batch: 16,
        lr: 2e-2,
        lr_final: None,
        loss: egonav::train::fit::Loss::Raw,
        seed: 2,
        dropout: 0.0,
        data: "synthetic".into(),
    };
    let mut vals = Vec::new();
    let model = run
        .train(
            &cfg,
            &ft,
            None,
            Some(&fv),
            |e, _| vals.push(e.val_loss.unwrap()),
            |_, _| {},
        )
        .unwrap();
    let log = std::fs::read_to_string(run.dir.join("log.csv")).unwrap();
    let logged: Vec<f64> = log
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(logged.len(), 5, "{log}");
    let best = (0..5).min_by(|&a, &b| vals[a].total_cmp(&vals[b])).unwrap() + 1;
    assert!(
        model.provenance.contains(&format!("epoch {best} kept")),
        "{} (val losses {vals:?})",
        model.provenance
    );
    assert!(run.dir.join("best.bin").exists());
}

/// `--loss distance` is in metres on the walking plane: for a model that is
/// exactly constant velocity (an untrained residual one) it is constant
/// velocity's ADE plus the small height and orientation terms.
#[test]
fn the_distance_loss_of_constant_velocity_is_its_ade() {
    let dir = tempfile::tempdir().unwrap();
    generate(
        &GenConfig {
            seed: 7,
            train: 40,
            test: 60,
            ..GenConfig::default()
        },
        dir.path(),
        &mut |_, _, _| {},
    )
    .unwrap();
    let test = egonav::train::cli::load_split(dir.path(), egonav::data::Split::Test, 0).unwrap();
    let sp = ModelSpec {
        output: Output::CvResidual,
        ..spec(Fusion::Cxa, vec![], PosEncoding::Sinusoidal)
    };
    let f = Features::new(&test, &sp.modalities, 648, 3, 7);
    let (norm_y, norm) = f.norms();
    let model = Cxa::<Backend>::new(&sp, &burn::tensor::Device::<Backend>::default());
    let loss = egonav::train::fit::loss_on(
        &model,
        &f,
        &norm_y,
        &norm,
        64,
        egonav::train::fit::Loss::Distance,
    );
    let (cv, _) = egonav::train::eval::evaluate(&mut egonav::predict::cv::ConstantVelocity, &test);
    assert!(
        loss >= cv.ade_m * 0.999 && loss < cv.ade_m + 0.02,
        "distance loss {loss} vs CV ADE {}",
        cv.ade_m
    );
}

#[test]
fn an_untrained_residual_model_is_exactly_constant_velocity() {
    let dev = burn::tensor::Device::<Backend>::default();
    let sp = ModelSpec {
        output: Output::CvResidual,
        ..spec(Fusion::Cxa, vec![Modality::Box], PosEncoding::Sinusoidal)
    };
    let norm_y = Norm {
        mean: vec![0.1, 0.0, 0.5, 0.0, 0.01, 0.0, 0.95],
        std: vec![0.3, 0.05, 1.2, 0.02, 0.1, 0.02, 0.05],
    };
    let file = export(
        &Cxa::<Backend>::new(&sp, &dev),
        &sp,
        norm_y,
        vec![Norm::identity(20)],
        "test".into(),
    )
    .unwrap();
    let mut input = ModelInput::zeroed(3, 7, 0.5);
    for t in 0..3 {
        let a = 0.1 * t as f32;
        input.y[t] = [
            0.2 * t as f32,
            0.01 * t as f32,
            0.5 * t as f32 + 0.05 * (t * t) as f32,
            0.0,
            (a / 2.0).sin(),
            0.0,
            (a / 2.0).cos(),
        ];
    }
    let (mut got, mut cv) = (Forecast::default(), Forecast::default());
    Engine::new(&file, Precision::F32, kernels::detect())
        .unwrap()
        .predict(&input, &mut got)
        .unwrap();
    egonav::predict::cv::ConstantVelocity
        .predict(&input, &mut cv)
        .unwrap();
    assert_eq!(got.len, 7);
    for (g, c) in got.poses().iter().zip(cv.poses()) {
        for j in 0..3 {
            assert!(
                (g[j] - c[j]).abs() < 1e-5,
                "engine {g:?} vs constant velocity {c:?}"
            );
        }
        // Orientation held at the last observed one (as is the height, checked above).
        for j in 3..7 {
            assert!(
                (g[j] - input.y[2][j]).abs() < 1e-5,
                "engine {g:?} vs last pose {:?}",
                input.y[2]
            );
        }
    }
}

/// Dropout thins the activations while training (two forwards differ) and
/// is off for inference, where the model is exactly the one without it.
#[test]
fn dropout_acts_in_training_only() {
    use burn::module::AutodiffModule;
    type Ad = egonav::train::AutodiffBackend;
    let dev = burn::tensor::Device::<Ad>::default();
    let sp = spec(Fusion::Cxa, vec![Modality::Center], PosEncoding::Sinusoidal);
    let dim = Modality::Center.dim(24);
    let x = |d: usize, k: f32| {
        Tensor::<Ad, 3>::from_data(
            TensorData::new(
                (0..3 * d).map(|i| (i as f32 * k).sin()).collect::<Vec<_>>(),
                [1, 3, d],
            ),
            &dev,
        )
    };
    let inputs = [x(7, 0.3), x(dim, 0.7)];
    let inner = [inputs[0].clone().inner(), inputs[1].clone().inner()];
    let plain = Cxa::<Ad>::new(&sp, &dev);
    // (burn initialises parameters lazily: run once before cloning.)
    let p: Vec<f32> = plain.valid().forward(&inner).into_data().to_vec().unwrap();
    let dropped = plain.clone().with_dropout(0.5);
    let a: Vec<f32> = dropped.forward(&inputs).into_data().to_vec().unwrap();
    let b: Vec<f32> = dropped.forward(&inputs).into_data().to_vec().unwrap();
    assert!(
        a.iter().zip(&b).any(|(p, q)| (p - q).abs() > 1e-4),
        "training forwards with dropout 0.5 were identical"
    );
    let q: Vec<f32> = dropped
        .valid()
        .forward(&inner)
        .into_data()
        .to_vec()
        .unwrap();
    assert_eq!(p, q);
}

/// `eval` scores the shipped model on either split (`--on-train`: the
/// training windows), every row over the same samples.
#[test]
fn eval_scores_the_shipped_model_on_the_split_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    generate(
        &GenConfig {
            seed: 11,
            train: 30,
            test: 20,
            ..GenConfig::default()
        },
        dir.path(),
        &mut |_, _, _| {},
    )
    .unwrap();
    let model = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/cxa-int8.egm");
    for (flag, n) in [(None, 20), (Some("--on-train"), 30)] {
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_egonav-train"));
        cmd.arg("eval")
            .arg("--data")
            .arg(dir.path())
            .arg("--model")
            .arg(&model);
        cmd.args(flag);
        let o = cmd.output().unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{out}{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let rows: Vec<&str> = out
            .lines()
            .filter(|l| l.starts_with("| constant velocity |") || l.contains("cxa-int8.egm int8 |"))
            .collect();
        assert_eq!(rows.len(), 2, "{out}");
        for r in rows {
            assert!(r.contains(&format!("| {n} |")), "{flag:?}: {r}");
        }
    }
}

/// Import is export's inverse: a model through the file and back exports
/// the same tensors, for every fusion and positional encoding; the shipped
/// model's file too.
#[test]
fn import_is_the_inverse_of_export() {
    use egonav::train::export::import;
    let dev = burn::tensor::Device::<Backend>::default();
    for (fusion, mods, pos) in [
        (
            Fusion::Cxa,
            vec![Modality::Pose, Modality::Semantics],
            PosEncoding::Learned,
        ),
        (Fusion::Linear, vec![Modality::Box], PosEncoding::Sinusoidal),
        (Fusion::MaxPool, vec![], PosEncoding::Sinusoidal),
    ] {
        let sp = spec(fusion, mods.clone(), pos);
        let mut model = Cxa::<Backend>::new(&sp, &dev);
        model.head = burn::nn::LinearConfig::new(32, 7).init(&dev);
        let norms = mods
            .iter()
            .map(|m| Norm::identity(m.dim(24)))
            .collect::<Vec<_>>();
        let file = export(&model, &sp, Norm::identity(7), norms.clone(), "a".into()).unwrap();
        let back = import::<Backend>(&file, &dev).unwrap();
        let again = export(&back, &sp, Norm::identity(7), norms, "a".into()).unwrap();
        assert_eq!(again, file, "{fusion:?} {mods:?} {pos:?}");
    }
    let shipped = egonav::model::ModelFile::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/cxa-f32.egm"),
    )
    .unwrap();
    let back = import::<Backend>(&shipped, &dev).unwrap();
    let again = export(
        &back,
        &shipped.spec,
        shipped.norm_y.clone(),
        shipped.norm.clone(),
        shipped.provenance.clone(),
    )
    .unwrap();
    assert_eq!(again.tensors, shipped.tensors);
    // An int8 tensor or a missing one is an error naming it.
    let int8 = shipped.quantized();
    let e = import::<Backend>(&int8, &dev).err().unwrap();
    assert!(e.contains("int8") && e.contains("tensor `"), "{e}");
    let mut gone = shipped.clone();
    gone.tensors.remove("dec.head.b");
    assert_eq!(
        import::<Backend>(&gone, &dev).err().unwrap(),
        "no tensor `dec.head.b`"
    );
}

/// `--loss` has one default, the one `Loss::default()` defines (raw); a
/// config.toml from before the key existed keeps the loss it trained with.
#[test]
fn the_loss_default_is_defined_once_and_is_raw() {
    use clap::Parser;
    use egonav::train::fit::Loss;
    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        model: egonav::train::cli::ModelArgs,
    }
    assert_eq!(Loss::default(), Loss::Raw);
    let cli = Cli::try_parse_from(["x"]).unwrap();
    assert_eq!(Loss::parse(&cli.model.loss), Ok(Loss::default()));
    let cfg = cli
        .model
        .config(
            spec(Fusion::Cxa, vec![], PosEncoding::Sinusoidal),
            "d".into(),
        )
        .unwrap();
    assert_eq!(cfg.loss, Loss::Raw);
    for l in Loss::ALL {
        assert_eq!(Loss::parse(l.name()), Ok(l));
    }
    assert!(Loss::parse("l1").unwrap_err().contains("--loss `l1`"));
    let text = toml::to_string(&cfg).unwrap();
    let old: String = text
        .lines()
        .filter(|l| !l.starts_with("loss"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(
        toml::from_str::<TrainConfig>(&old).unwrap().loss,
        Loss::Normalised
    );
    assert_eq!(
        toml::from_str::<TrainConfig>(&text).unwrap().loss,
        Loss::Raw
    );
}

fn trainer(args: &[&std::ffi::OsStr]) -> (bool, String, String) {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_egonav-train"))
        .args(args)
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// `train` options at test size, `extra` (flag, value) pairs replacing them or added.
fn tiny(extra: &[&str]) -> Vec<std::ffi::OsString> {
    let mut opts: Vec<(&str, &str)> = vec![
        ("--d-model", "16"),
        ("--ff", "32"),
        ("--heads", "2"),
        ("--enc-layers", "1"),
        ("--dec-layers", "1"),
        ("--epochs", "1"),
        ("--batch", "32"),
        ("--lr", "1e-3"),
    ];
    for pair in extra.chunks(2) {
        opts.retain(|(k, _)| *k != pair[0]);
        opts.push((pair[0], pair[1]));
    }
    opts.into_iter()
        .flat_map(|(k, v)| [k.into(), v.into()])
        .collect()
}

fn os(v: &[std::ffi::OsString]) -> Vec<&std::ffi::OsStr> {
    v.iter().map(|s| s.as_os_str()).collect()
}

/// Several `--data`: the union of their train splits, each weighted, a
/// table for each test split (a dataset without one is training data
/// only), and a provenance that names each dataset by its folder, source
/// and manifest hash, never the machine's path.
#[test]
fn several_datasets_train_on_their_union_and_are_named_in_the_provenance() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("synth-a"), dir.path().join("extra-b"));
    generate(
        &GenConfig {
            seed: 21,
            train: 60,
            test: 20,
            ..GenConfig::default()
        },
        &a,
        &mut |_, _, _| {},
    )
    .unwrap();
    generate(
        &GenConfig {
            seed: 22,
            train: 50,
            test: 10,
            ..GenConfig::default()
        },
        &b,
        &mut |_, _, _| {},
    )
    .unwrap();
    // b: training data only, as the trajnet converter writes (no test split).
    let mut m = egonav::data::format::Manifest::load(&b).unwrap();
    m.splits.retain(|s| s.split == egonav::data::Split::Train);
    m.save(&b).unwrap();
    let run = dir.path().join("run");
    let mut args: Vec<std::ffi::OsString> = vec![
        "train".into(),
        "--data".into(),
        a.clone().into(),
        "--data".into(),
        format!("{}:2", b.display()).into(),
        "--run".into(),
        run.clone().into(),
    ];
    args.extend(tiny(&[]));
    let (ok, out, err) = trainer(&os(&args));
    assert!(ok, "{out}{err}");
    assert!(
        err.contains("data extra-b: 50 train samples, 100 in each epoch (weight 2)"),
        "{err}"
    );
    assert!(
        err.contains("data synth-a: 60 train samples, 60 in each epoch (weight 1)"),
        "{err}"
    );
    assert!(
        out.contains("synth-a: test split") && !out.contains("extra-b: test split"),
        "{out}"
    );
    assert_eq!(
        out.lines()
            .filter(|l| l.starts_with("| constant velocity |") && l.contains("| 20 |"))
            .count(),
        1,
        "{out}"
    );
    let model = egonav::model::ModelFile::load(&run.join("model.egm")).unwrap();
    let p = &model.provenance;
    let hash =
        |d: &std::path::Path| egonav::train::sha256::file_hex(&d.join("manifest.toml")).unwrap();
    assert!(
        p.contains(&format!(
            "synth-a (synthetic, manifest sha256 {})",
            hash(&a)
        )),
        "{p}"
    );
    assert!(
        p.contains(&format!(
            "extra-b (synthetic, manifest sha256 {}, weight 2)",
            hash(&b)
        )),
        "{p}"
    );
    assert!(p.contains("160 train samples"), "{p}");
    assert!(
        !p.contains(dir.path().to_str().unwrap()),
        "a machine's path in the provenance: {p}"
    );
    // The same command resumes; a weight is a positive number.
    let (ok, out, err) = trainer(&os(&args));
    assert!(ok, "{out}{err}");
    let mut bad = args.clone();
    bad[4] = format!("{}:0", b.display()).into();
    let (ok, _, err) = trainer(&os(&bad));
    assert!(!ok && err.contains(":0`: the weight"), "{err}");
}

/// A licence the manifest names goes into the dataset's description.
#[test]
fn a_dataset_licence_is_named_with_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("trajnet");
    generate(
        &GenConfig {
            seed: 23,
            train: 10,
            test: 5,
            ..GenConfig::default()
        },
        &d,
        &mut |_, _, _| {},
    )
    .unwrap();
    let mut set = egonav::train::cli::DataSet::open(
        &egonav::train::cli::DataArg::parse(&format!("{}:0.5", d.display())).unwrap(),
    )
    .unwrap();
    assert_eq!(
        (set.name.as_str(), set.weight, set.licence.as_deref()),
        ("trajnet", 0.5, None)
    );
    // A licence in the settings, as the trajnet converter writes it.
    let mut m = egonav::data::format::Manifest::load(&d).unwrap();
    m.settings =
        "licences=SDD:CC-BY-NC-SA-3.0(attribution);UCY:research-use val_fraction=0.2".into();
    m.save(&d).unwrap();
    let found = egonav::train::cli::DataSet::open(
        &egonav::train::cli::DataArg::parse(d.to_str().unwrap()).unwrap(),
    )
    .unwrap();
    assert_eq!(
        found.licence.as_deref(),
        Some("SDD:CC-BY-NC-SA-3.0(attribution);UCY:research-use")
    );
    set.licence = Some("CC BY-NC-SA 3.0 (Stanford Drone Dataset)".into());
    let text = egonav::train::cli::describe_all(&[set]);
    assert!(
        text.starts_with("trajnet (synthetic, manifest sha256 ")
            && text.ends_with(", licence CC BY-NC-SA 3.0 (Stanford Drone Dataset), weight 0.5)"),
        "{text}"
    );
    // Weights repeat or thin a training set evenly.
    let samples = egonav::train::cli::load_split(&d, egonav::data::Split::Train, 0).unwrap();
    let ids = |v: Vec<egonav::data::Sample>| v.into_iter().map(|s| s.meta.id).collect::<Vec<_>>();
    let all = ids(samples.clone());
    assert_eq!(
        ids(egonav::train::cli::weighted(samples.clone(), 0.5)),
        all.iter().step_by(2).cloned().collect::<Vec<_>>()
    );
    let twice = ids(egonav::train::cli::weighted(samples, 2.0));
    assert_eq!(twice.len(), 20);
    assert!(
        twice
            .chunks(2)
            .zip(&all)
            .all(|(c, id)| c[0] == *id && c[1] == *id)
    );
}

/// `train --init`: a fresh run starts from the model file (0 epochs export
/// it unchanged: weights, normalisation, scene encoder), with no autoencoder
/// of its own; the provenance names it by name and hash; the same command
/// resumes; a run from another start, an architecture that differs (the key
/// named) and an int8 file are refused.
#[test]
fn fine_tuning_starts_from_the_init_model_and_records_it() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("pre"), dir.path().join("fine"));
    generate(
        &GenConfig {
            seed: 31,
            train: 80,
            test: 20,
            ..GenConfig::default()
        },
        &a,
        &mut |_, _, _| {},
    )
    .unwrap();
    generate(
        &GenConfig {
            seed: 32,
            train: 60,
            test: 20,
            scenes: vec![egonav::sim::world::SceneKind::Plaza],
            ..GenConfig::default()
        },
        &b,
        &mut |_, _, _| {},
    )
    .unwrap();
    let pre = dir.path().join("run-pre");
    let train = |data: &std::path::Path, run: &std::path::Path, extra: &[&str]| {
        let mut args: Vec<std::ffi::OsString> = vec![
            "train".into(),
            "--data".into(),
            data.into(),
            "--run".into(),
            run.into(),
            "--scene-epochs".into(),
            "1".into(),
        ];
        args.extend(tiny(&[&["--modalities", "pose,semantics"], extra].concat()));
        trainer(&os(&args))
    };
    let (ok, out, err) = train(&a, &pre, &[]);
    assert!(ok, "{out}{err}");
    let init_path = pre.join("model.egm");
    let init = egonav::model::ModelFile::load(&init_path).unwrap();
    let init_hash = egonav::train::sha256::file_hex(&init_path).unwrap();
    // 0 epochs: the export is the init model, and its normalisation, though
    // the new data's statistics differ.
    let zero = dir.path().join("run-zero");
    let (ok, out, err) = train(
        &b,
        &zero,
        &["--init", init_path.to_str().unwrap(), "--epochs", "0"],
    );
    assert!(ok, "{out}{err}");
    let m = egonav::model::ModelFile::load(&zero.join("model.egm")).unwrap();
    assert_eq!(
        (&m.tensors, &m.norm_y, &m.norm, &m.scene),
        (&init.tensors, &init.norm_y, &init.norm, &init.scene)
    );
    assert!(
        !zero.join("scene-encoders.postcard").exists(),
        "fine-tuning trained an autoencoder"
    );
    // One epoch: new weights, the same normalisation and encoder, and the
    // provenance says from what.
    let fine = dir.path().join("run-fine");
    let args = ["--init", init_path.to_str().unwrap()];
    let (ok, out, err) = train(&b, &fine, &args);
    assert!(ok, "{out}{err}");
    assert!(
        out.contains("fine: test split") && out.contains("| model f32 |"),
        "{out}"
    );
    let m = egonav::model::ModelFile::load(&fine.join("model.egm")).unwrap();
    assert_ne!(m.tensors, init.tensors);
    assert_eq!((&m.norm_y, &m.scene), (&init.norm_y, &init.scene));
    let want = format!(
        "fine-tuned from run-pre/model.egm (sha256 {init_hash}), whose provenance: {}",
        init.provenance
    );
    assert!(m.provenance.contains(&want), "{}", m.provenance);
    // The same command resumes (one more epoch asked for); without --init it is refused.
    let (ok, out, err) = train(
        &b,
        &fine,
        &["--init", init_path.to_str().unwrap(), "--epochs", "2"],
    );
    assert!(ok, "{out}{err}");
    assert_eq!(
        std::fs::read_to_string(fine.join("log.csv"))
            .unwrap()
            .lines()
            .count(),
        3
    );
    let (ok, _, err) = train(&b, &fine, &["--epochs", "3"]);
    assert!(
        !ok && err.contains("this run started from --init run-pre/model.egm")
            && err.contains("fresh run only"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    // Another architecture: one line naming the key.
    let (ok, _, err) = train(
        &b,
        &dir.path().join("run-d32"),
        &["--init", init_path.to_str().unwrap(), "--d-model", "32"],
    );
    assert!(
        !ok && err.contains("its `d_model` is 16, this run's is 32") && err.contains("--d-model"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    let (ok, _, err) = train(
        &b,
        &dir.path().join("run-mods"),
        &[
            "--init",
            init_path.to_str().unwrap(),
            "--modalities",
            "pose",
        ],
    );
    assert!(!ok && err.contains("`modalities`"), "{err}");
    // An int8 file (as `egonav quantize` writes) is refused.
    let q = dir.path().join("int8.egm");
    init.quantized().save(&q).unwrap();
    let (ok, _, err) = train(
        &b,
        &dir.path().join("run-q"),
        &["--init", q.to_str().unwrap()],
    );
    assert!(!ok && err.contains("an int8 model"), "{err}");
}

/// `eval` scores every row on the same samples: a model that cannot predict
/// some of them stops the command with one line naming it and a sample,
/// and no partial table.
#[test]
fn eval_refuses_rows_over_different_samples() {
    let dir = tempfile::tempdir().unwrap();
    generate(
        &GenConfig {
            seed: 12,
            train: 10,
            test: 20,
            ..GenConfig::default()
        },
        dir.path(),
        &mut |_, _, _| {},
    )
    .unwrap();
    let test = egonav::train::cli::load_split(dir.path(), egonav::data::Split::Test, 0).unwrap();
    // A model whose normalisation blows observed x positions up to infinity
    // (the engine then has no finite output to give).
    let sp = ModelSpec {
        output: Output::CvResidual,
        d_model: 16,
        ff: 32,
        enc_layers: 1,
        dec_layers: 1,
        ..spec(Fusion::Cxa, vec![], PosEncoding::Sinusoidal)
    };
    let mut model = Cxa::<Backend>::new(&sp, &burn::tensor::Device::<Backend>::default());
    model.head =
        burn::nn::LinearConfig::new(16, 7).init(&burn::tensor::Device::<Backend>::default());
    let mut norm_y = Norm::identity(7);
    (norm_y.mean[0], norm_y.std[0]) = (3e38, 1e-38);
    let file = export(&model, &sp, norm_y, vec![], "test".into()).unwrap();
    let path = dir.path().join("broken.egm");
    file.save(&path).unwrap();
    let mut e = Engine::new(&file, Precision::F32, kernels::detect()).unwrap();
    let (_, failed) = egonav::train::eval::evaluate(&mut e, &test);
    assert!(failed > 0, "the broken model predicted every sample");
    let (ok, out, err) = trainer(&[
        std::ffi::OsStr::new("eval"),
        "--data".as_ref(),
        dir.path().as_os_str(),
        "--model".as_ref(),
        path.as_os_str(),
    ]);
    assert!(!ok, "{out}{err}");
    assert!(
        err.contains("broken.egm f32: ")
            && err.contains("samples could not be predicted, the first sample "),
        "{err}"
    );
    assert!(
        test.iter()
            .any(|s| err.contains(&format!("sample {} (", s.meta.id))),
        "{err}"
    );
    assert!(
        !out.contains("| constant velocity |"),
        "a partial table: {out}"
    );
}
