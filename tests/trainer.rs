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
    ModelSpec { d_model: 32, ff: 64, heads: 4, enc_layers: 2, dec_layers: 2, t_obs: 3, t_pred: 7, modalities, fusion, pos, code_dim: 24, output: Output::Absolute }
}

#[test]
fn burn_and_the_engine_agree_to_1e4_for_every_fusion() {
    let dev = burn::tensor::Device::<Backend>::default();
    let mut rng = egonav::model::random::SplitMix(3);
    for (fusion, mods, pos, output) in [
        (Fusion::Cxa, vec![Modality::Pose, Modality::Semantics], PosEncoding::Sinusoidal, Output::Absolute),
        (Fusion::Cxa, vec![Modality::Box], PosEncoding::Learned, Output::Absolute),
        (Fusion::AvgPool, vec![Modality::Center, Modality::Depth], PosEncoding::Sinusoidal, Output::Absolute),
        (Fusion::MaxPool, vec![Modality::Pose], PosEncoding::Sinusoidal, Output::Absolute),
        (Fusion::Linear, vec![Modality::Box, Modality::Semantics], PosEncoding::Learned, Output::Absolute),
        (Fusion::Cxa, vec![Modality::Pose], PosEncoding::Sinusoidal, Output::CvResidual),
    ] {
        let sp = ModelSpec { output, ..spec(fusion, mods.clone(), pos) };
        let mut model = Cxa::<Backend>::new(&sp, &dev);
        // A residual model starts with a zero head (exactly constant velocity); give it weights.
        model.head = burn::nn::LinearConfig::new(32, 7).init(&dev);
        let norm_y = Norm { mean: vec![0.1, 0.0, 0.5, 0.0, 0.01, 0.0, 0.95], std: vec![0.3, 0.05, 1.2, 0.02, 0.1, 0.02, 0.05] };
        let norms: Vec<Norm> = mods
            .iter()
            .map(|m| {
                let d = m.dim(sp.code_dim as usize);
                Norm { mean: (0..d).map(|_| 100.0 * rng.unit()).collect(), std: (0..d).map(|_| 50.0 + 10.0 * rng.unit()).collect() }
            })
            .collect();
        let file = export(&model, &sp, norm_y.clone(), norms.clone(), "test".into()).unwrap();
        // Raw inputs for the engine; the same, normalised, for burn.
        let mut input = ModelInput::zeroed(3, 7, 0.5);
        for t in 0..3 {
            let a = 0.05 * t as f32;
            input.y[t] = [0.1 * t as f32, 0.01, 0.6 * t as f32, 0.0, (a / 2.0).sin(), 0.0, (a / 2.0).cos()];
            input.centers[t].iter_mut().for_each(|v| *v = 240.0 + 100.0 * rng.unit());
            input.boxes[t].iter_mut().for_each(|v| *v = 240.0 + 100.0 * rng.unit());
            input.keypoints[t].iter_mut().for_each(|v| *v = 240.0 + 100.0 * rng.unit());
        }
        let mut codes = [[0f32; egonav::frame::MAX_CODE]; egonav::predict::MAX_OBS];
        codes.iter_mut().flatten().for_each(|v| *v = 100.0 * rng.unit());
        input.semantics = Some(codes);
        input.depth = Some(codes);
        input.code_dim = sp.code_dim as usize;
        let tensor = |rows: Vec<Vec<f32>>, n: &Norm| {
            let d = rows[0].len();
            let flat: Vec<f32> = rows.iter().flat_map(|r| r.iter().enumerate().map(|(j, v)| (v - n.mean[j]) / n.std[j])).collect();
            Tensor::<Backend, 3>::from_data(TensorData::new(flat, [1, 3, d]), &dev)
        };
        let mut xs = vec![tensor((0..3).map(|t| input.y[t].to_vec()).collect(), &norm_y)];
        for (m, n) in mods.iter().zip(&norms) {
            let k = sp.code_dim as usize;
            let rows = (0..3)
                .map(|t| match m {
                    Modality::Center => input.centers[t].to_vec(),
                    Modality::Box => input.boxes[t].to_vec(),
                    Modality::Pose => input.keypoints[t].to_vec(),
                    Modality::Semantics | Modality::Depth => codes[t][..k].to_vec(),
                })
                .collect();
            xs.push(tensor(rows, n));
        }
        let out: Vec<f32> = model.forward(&xs).into_data().to_vec::<f32>().unwrap();
        let mut want = Vec::new();
        for step in 0..7 {
            let mut p: Vec<f32> = (0..7).map(|j| out[step * 7 + j] * norm_y.std[j] + norm_y.mean[j]).collect();
            let qn = p[3..].iter().map(|v| v * v).sum::<f32>().sqrt() * if p[6] < 0.0 { -1.0 } else { 1.0 };
            p[3..].iter_mut().for_each(|v| *v /= qn);
            want.push(p);
        }
        let mut engine = Engine::new(&file, Precision::F32, kernels::detect()).unwrap();
        let mut got = Forecast::default();
        engine.predict(&input, &mut got).unwrap();
        for (g, w) in got.poses().iter().zip(&want) {
            for j in 0..7 {
                let rel = (g[j] - w[j]).abs() / w[j].abs().max(0.1);
                assert!(rel < 1e-4, "{fusion:?} {mods:?} {pos:?} {output:?}: engine {g:?} vs burn {w:?}");
            }
        }
    }
}

#[test]
fn training_lowers_the_loss_resumes_and_exports_a_runnable_model() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let gcfg = GenConfig { seed: 5, train: 240, test: 60, ..GenConfig::default() };
    generate(&gcfg, &data, &mut |_, _, _| {}).unwrap();
    let train = egonav::train::cli::load_split(&data, egonav::data::Split::Train, 0).unwrap();
    let test = egonav::train::cli::load_split(&data, egonav::data::Split::Test, 0).unwrap();
    let sp = ModelSpec { d_model: 16, ff: 32, enc_layers: 1, dec_layers: 1, ..spec(Fusion::Cxa, vec![Modality::Box], PosEncoding::Sinusoidal) };
    let ft = Features::new(&train, &sp.modalities, 648, 3, 7);
    let fe = Features::new(&test, &sp.modalities, 648, 3, 7);
    let run = Run { dir: dir.path().join("run") };
    let mut cfg = TrainConfig { spec: sp.clone(), epochs: 2, batch: 32, lr: 2e-3, lr_final: Some(5e-4), loss: egonav::train::fit::Loss::Raw, seed: 1, dropout: 0.0, data: "synthetic".into() };
    let mut losses = Vec::new();
    run.train(&cfg, &ft, Some(&fe), None, |e, _| losses.push(e.train_loss), |_, _| {}).unwrap();
    cfg.epochs = 8;
    let model = run.train(&cfg, &ft, Some(&fe), None, |e, _| losses.push(e.train_loss), |_, _| {}).unwrap();
    assert_eq!(losses.len(), 8, "the second call resumes after epoch 2: {losses:?}");
    assert!(losses[7] < 0.8 * losses[0], "loss did not fall: {losses:?}");
    let log = std::fs::read_to_string(run.dir.join("log.csv")).unwrap();
    assert_eq!(log.lines().count(), 9, "{log}");
    // A different run in the same directory is refused.
    let other = TrainConfig { lr: 1.0, ..cfg.clone() };
    assert!(run.train(&other, &ft, None, None, |_, _| {}, |_, _| {}).is_err());
    // The export loads from disk and runs in the runtime engine, f32 and int8.
    let on_disk = egonav::model::ModelFile::load(&run.dir.join("model.egm")).unwrap();
    assert_eq!(on_disk, model);
    for (m, p) in [(model.clone(), Precision::F32), (model.quantized(), Precision::Int8)] {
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
    generate(&GenConfig { seed: 6, train: 160, test: 40, ..GenConfig::default() }, &data, &mut |_, _, _| {}).unwrap();
    let train = egonav::train::cli::load_split(&data, egonav::data::Split::Train, 0).unwrap();
    let val = egonav::train::cli::load_split(&data, egonav::data::Split::Test, 0).unwrap();
    let sp = ModelSpec { d_model: 16, ff: 32, enc_layers: 1, dec_layers: 1, ..spec(Fusion::Cxa, vec![], PosEncoding::Sinusoidal) };
    let ft = Features::new(&train, &sp.modalities, 648, 3, 7);
    let fv = Features::new(&val, &sp.modalities, 648, 3, 7);
    let run = Run { dir: dir.path().join("run") };
    // A large constant rate, so the validation loss does not simply fall.
    let cfg = TrainConfig { spec: sp, epochs: 5, batch: 16, lr: 2e-2, lr_final: None, loss: egonav::train::fit::Loss::Raw, seed: 2, dropout: 0.0, data: "synthetic".into() };
    let mut vals = Vec::new();
    let model = run.train(&cfg, &ft, None, Some(&fv), |e, _| vals.push(e.val_loss.unwrap()), |_, _| {}).unwrap();
    let log = std::fs::read_to_string(run.dir.join("log.csv")).unwrap();
    let logged: Vec<f64> = log.lines().skip(1).map(|l| l.rsplit(',').next().unwrap().parse().unwrap()).collect();
    assert_eq!(logged.len(), 5, "{log}");
    let best = (0..5).min_by(|&a, &b| vals[a].total_cmp(&vals[b])).unwrap() + 1;
    assert!(model.provenance.contains(&format!("epoch {best} kept")), "{} (val losses {vals:?})", model.provenance);
    assert!(run.dir.join("best.bin").exists());
}

/// `--loss distance` is in metres on the walking plane: for a model that is
/// exactly constant velocity (an untrained residual one) it is constant
/// velocity's ADE plus the small height and orientation terms.
#[test]
fn the_distance_loss_of_constant_velocity_is_its_ade() {
    let dir = tempfile::tempdir().unwrap();
    generate(&GenConfig { seed: 7, train: 40, test: 60, ..GenConfig::default() }, dir.path(), &mut |_, _, _| {}).unwrap();
    let test = egonav::train::cli::load_split(dir.path(), egonav::data::Split::Test, 0).unwrap();
    let sp = ModelSpec { output: Output::CvResidual, ..spec(Fusion::Cxa, vec![], PosEncoding::Sinusoidal) };
    let f = Features::new(&test, &sp.modalities, 648, 3, 7);
    let (norm_y, norm) = f.norms();
    let model = Cxa::<Backend>::new(&sp, &burn::tensor::Device::<Backend>::default());
    let loss = egonav::train::fit::loss_on(&model, &f, &norm_y, &norm, 64, egonav::train::fit::Loss::Distance);
    let (cv, _) = egonav::train::eval::evaluate(&mut egonav::predict::cv::ConstantVelocity, &test);
    assert!(loss >= cv.ade_m * 0.999 && loss < cv.ade_m + 0.02, "distance loss {loss} vs CV ADE {}", cv.ade_m);
}

#[test]
fn an_untrained_residual_model_is_exactly_constant_velocity() {
    let dev = burn::tensor::Device::<Backend>::default();
    let sp = ModelSpec { output: Output::CvResidual, ..spec(Fusion::Cxa, vec![Modality::Box], PosEncoding::Sinusoidal) };
    let norm_y = Norm { mean: vec![0.1, 0.0, 0.5, 0.0, 0.01, 0.0, 0.95], std: vec![0.3, 0.05, 1.2, 0.02, 0.1, 0.02, 0.05] };
    let file = export(&Cxa::<Backend>::new(&sp, &dev), &sp, norm_y, vec![Norm::identity(20)], "test".into()).unwrap();
    let mut input = ModelInput::zeroed(3, 7, 0.5);
    for t in 0..3 {
        let a = 0.1 * t as f32;
        input.y[t] = [0.2 * t as f32, 0.01 * t as f32, 0.5 * t as f32 + 0.05 * (t * t) as f32, 0.0, (a / 2.0).sin(), 0.0, (a / 2.0).cos()];
    }
    let (mut got, mut cv) = (Forecast::default(), Forecast::default());
    Engine::new(&file, Precision::F32, kernels::detect()).unwrap().predict(&input, &mut got).unwrap();
    egonav::predict::cv::ConstantVelocity.predict(&input, &mut cv).unwrap();
    assert_eq!(got.len, 7);
    for (g, c) in got.poses().iter().zip(cv.poses()) {
        for j in 0..3 {
            assert!((g[j] - c[j]).abs() < 1e-5, "engine {g:?} vs constant velocity {c:?}");
        }
        // Orientation held at the last observed one (as is the height, checked above).
        for j in 3..7 {
            assert!((g[j] - input.y[2][j]).abs() < 1e-5, "engine {g:?} vs last pose {:?}", input.y[2]);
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
    let x = |d: usize, k: f32| Tensor::<Ad, 3>::from_data(TensorData::new((0..3 * d).map(|i| (i as f32 * k).sin()).collect::<Vec<_>>(), [1, 3, d]), &dev);
    let inputs = [x(7, 0.3), x(dim, 0.7)];
    let inner = [inputs[0].clone().inner(), inputs[1].clone().inner()];
    let plain = Cxa::<Ad>::new(&sp, &dev);
    // (burn initialises parameters lazily: run once before cloning.)
    let p: Vec<f32> = plain.valid().forward(&inner).into_data().to_vec().unwrap();
    let dropped = plain.clone().with_dropout(0.5);
    let a: Vec<f32> = dropped.forward(&inputs).into_data().to_vec().unwrap();
    let b: Vec<f32> = dropped.forward(&inputs).into_data().to_vec().unwrap();
    assert!(a.iter().zip(&b).any(|(p, q)| (p - q).abs() > 1e-4), "training forwards with dropout 0.5 were identical");
    let q: Vec<f32> = dropped.valid().forward(&inner).into_data().to_vec().unwrap();
    assert_eq!(p, q);
}

/// `eval` scores the shipped model on either split (`--on-train`: the
/// training windows), every row over the same samples.
#[test]
fn eval_scores_the_shipped_model_on_the_split_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    generate(&GenConfig { seed: 11, train: 30, test: 20, ..GenConfig::default() }, dir.path(), &mut |_, _, _| {}).unwrap();
    let model = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/cxa-int8.egm");
    for (flag, n) in [(None, 20), (Some("--on-train"), 30)] {
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_egonav-train"));
        cmd.arg("eval").arg("--data").arg(dir.path()).arg("--model").arg(&model);
        cmd.args(flag);
        let o = cmd.output().unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{out}{}", String::from_utf8_lossy(&o.stderr));
        let rows: Vec<&str> = out.lines().filter(|l| l.starts_with("| constant velocity |") || l.contains("cxa-int8.egm int8 |")).collect();
        assert_eq!(rows.len(), 2, "{out}");
        for r in rows {
            assert!(r.contains(&format!("| {n} |")), "{flag:?}: {r}");
        }
    }
}
