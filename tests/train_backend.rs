//! The trainer's speed work (issue 16) changes no function: the cached
//! greedy decode is the uncached one, and the optional LibTorch backend
//! (feature `train-tch`) follows ndarray's loss curve from the same seed and
//! exports the same model file.
#![cfg(feature = "train")]

use burn::module::AutodiffModule;
use burn::optim::AdamConfig;
use burn::tensor::backend::AutodiffBackend as AutodiffBackendT;
use burn::tensor::{Distribution, Tensor};

use egonav::data::synth::{GenConfig, generate};
use egonav::model::{Fusion, MapKind, Modality, ModelSpec, Output, PosEncoding};
use egonav::train::features::Features;
use egonav::train::fit::{Loss, init_model, shuffled, train_step};
use egonav::train::model::Cxa;
use egonav::train::{AutodiffBackend, Backend};

fn spec(d: u32, ff: u32, mods: Vec<Modality>, output: Output) -> ModelSpec {
    ModelSpec {
        d_model: d,
        ff,
        heads: 4,
        enc_layers: 2,
        dec_layers: 2,
        t_obs: 3,
        t_pred: 7,
        modalities: mods,
        fusion: Fusion::Cxa,
        pos: PosEncoding::Sinusoidal,
        code_dim: 648,
        output,
    }
}

fn max_abs_diff<const D: usize>(a: Tensor<Backend, D>, b: Tensor<Backend, D>) -> f32 {
    let a = a.into_data().to_vec::<f32>().unwrap();
    let b = b.into_data().to_vec::<f32>().unwrap();
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn the_cached_decode_is_the_uncached_decode() {
    let dev = burn::tensor::Device::<Backend>::default();
    for (output, pos) in [
        (Output::CvResidual, PosEncoding::Sinusoidal),
        (Output::Absolute, PosEncoding::Learned),
    ] {
        let sp = ModelSpec {
            pos,
            ..spec(32, 64, vec![Modality::Pose, Modality::Semantics], output)
        };
        let mut m = Cxa::<Backend>::new(&sp, &dev);
        // A residual model starts with a zero head; give it weights.
        m.head = burn::nn::LinearConfig::new(32, 7).init(&dev);
        let x: Vec<Tensor<Backend, 3>> = [7, 260, 648]
            .iter()
            .map(|&d| Tensor::random([5, 3, d], Distribution::Normal(0.0, 1.0), &dev))
            .collect();
        let diff = max_abs_diff(m.forward_cached(&x), m.forward(&x));
        assert!(
            diff < 1e-4,
            "{output:?}: cached and uncached decodes differ by {diff}"
        );
    }
    // Its gradients are not on ndarray (burn 0.21): the output head's
    // gradient of the cached decode is a fraction of the uncached one's (which
    // finite differences confirm, see below), so training uses `forward`.
}

/// The training features of a small synthetic dataset with Y + P + S (scene
/// codes from an untrained encoder: the real pipeline, no training time).
fn features(seed: u64, n: u64, sp: &ModelSpec) -> Features {
    let dir = tempfile::tempdir().unwrap();
    generate(
        &GenConfig {
            seed,
            train: n,
            test: 8,
            ..GenConfig::default()
        },
        dir.path(),
        &mut |_, _, _| {},
    )
    .unwrap();
    let mut train =
        egonav::train::cli::load_split(dir.path(), egonav::data::Split::Train, 0).unwrap();
    let (sem, _) = egonav::train::scene_ae::train_scene_encoders(
        &train,
        &[MapKind::Semantics],
        648,
        0,
        64,
        |_| {},
    )
    .unwrap();
    egonav::train::scene_ae::encode_samples(&mut train, sem.as_ref(), None).unwrap();
    let train: Vec<_> = train
        .into_iter()
        .filter(|s| egonav::train::features::missing(s, &sp.modalities, 648).is_none())
        .collect();
    Features::new(&train, &sp.modalities, 648, 3, 7)
}

/// The losses of `steps` Adam steps from the seeded initial model, and the
/// exported model file after them.
#[allow(dead_code)]
fn curve<B: AutodiffBackendT>(
    sp: &ModelSpec,
    f: &Features,
    steps: usize,
    lr: f64,
) -> (Vec<f64>, egonav::model::ModelFile) {
    let dev = burn::tensor::Device::<B>::default();
    let mut model = init_model::<B>(sp, 1, &dev);
    let mut optim = AdamConfig::new().init::<B, Cxa<B>>();
    let (ny, nm) = f.norms();
    let order: Vec<usize> = (0..)
        .flat_map(|e| shuffled(f.n, 1, e))
        .take(steps * 64)
        .collect();
    let mut losses = Vec::new();
    for idx in order.chunks(64) {
        let l;
        (model, l) = train_step(
            model,
            &mut optim,
            f,
            idx,
            &ny,
            &nm,
            Loss::Raw,
            lr,
            &dev,
            None,
        );
        losses.push(l);
    }
    let file = egonav::train::export::export(&model.valid(), sp, ny, nm, "test".into()).unwrap();
    (losses, file)
}

/// The gradients of the first batch's loss from the seeded initial model, for
/// a few weight matrices (head, a decoder attention, the semantics embedding, a
/// feed-forward layer), on the host.
#[allow(dead_code)]
fn first_gradients<B: AutodiffBackendT>(sp: &ModelSpec, f: &Features) -> Vec<Vec<f32>> {
    let dev = burn::tensor::Device::<B>::default();
    let model = init_model::<B>(sp, 1, &dev);
    let (ny, nm) = f.norms();
    let idx: Vec<usize> = shuffled(f.n, 1, 0).into_iter().take(64).collect();
    let (x, y) = egonav::train::fit::batch_tensors::<B>(f, &idx, &ny, &nm, &dev);
    let g = egonav::train::fit::l2(model.forward(&x), y, Loss::Raw, &ny).backward();
    let ws = [
        &model.head.weight,
        &model.dec[0].self_attn.q.weight,
        &model.streams[2].embed.weight,
        &model.dec[1].ff1.weight,
    ];
    ws.iter()
        .map(|w| {
            w.val()
                .grad(&g)
                .unwrap()
                .into_data()
                .convert::<f32>()
                .to_vec::<f32>()
                .unwrap()
        })
        .collect()
}

/// Same seed, same batches: LibTorch's first-step gradients are ndarray's to
/// 1e-4 of the largest, its loss curve over 20 Adam steps (lr 1e-4, batch
/// 64) is ndarray's within 1e-4 relative at every step (measured: 4e-7), and
/// the exported files have the same tensors (names, shapes) with weights
/// within 1e-4 (measured: 4e-7). Only float summation order differs.
#[cfg(feature = "train-tch")]
#[test]
fn libtorch_follows_the_ndarray_loss_curve_and_exports_the_same_file() {
    let sp = spec(
        32,
        64,
        vec![Modality::Pose, Modality::Semantics],
        Output::CvResidual,
    );
    let f = features(5, 160, &sp);
    let (ga, gb) = (
        first_gradients::<AutodiffBackend>(&sp, &f),
        first_gradients::<egonav::train::TchAutodiff>(&sp, &f),
    );
    for (i, (a, b)) in ga.iter().zip(&gb).enumerate() {
        let scale = a.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-12);
        let worst = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max)
            / scale;
        assert!(
            worst < 1e-4,
            "gradient {i}: LibTorch differs from ndarray by {worst:.2e} of the largest value"
        );
    }
    let (la, fa) = curve::<AutodiffBackend>(&sp, &f, 20, 1e-4);
    let (lb, fb) = curve::<egonav::train::TchAutodiff>(&sp, &f, 20, 1e-4);
    eprintln!("ndarray {la:?}\nlibtorch {lb:?}");
    assert!(la[19] < la[0], "the loss fell: {la:?}");
    assert!(
        (la[0] - lb[0]).abs() / la[0] < 1e-6,
        "first loss: ndarray {}, libtorch {}",
        la[0],
        lb[0]
    );
    for (i, (a, b)) in la.iter().zip(&lb).enumerate() {
        let rel = (a - b).abs() / a.abs().max(1e-9);
        assert!(
            rel < 1e-4,
            "step {i}: ndarray {a}, libtorch {b} ({rel:.2e} relative)"
        );
    }
    assert_eq!(fa.spec, fb.spec);
    assert_eq!(fa.norm_y, fb.norm_y);
    assert_eq!(
        fa.tensors.keys().collect::<Vec<_>>(),
        fb.tensors.keys().collect::<Vec<_>>()
    );
    let mut worst = 0f32;
    for (name, ta) in &fa.tensors {
        match (ta, &fb.tensors[name]) {
            (
                egonav::model::Tensor::F32 {
                    shape: sa,
                    data: da,
                },
                egonav::model::Tensor::F32 {
                    shape: sb,
                    data: db,
                },
            ) => {
                assert_eq!(sa, sb, "{name}");
                worst = da
                    .iter()
                    .zip(db)
                    .map(|(x, y)| (x - y).abs())
                    .fold(worst, f32::max);
            }
            _ => panic!("{name}: not f32"),
        }
    }
    eprintln!("exported weights differ by up to {worst}");
    assert!(worst < 1e-4, "weights differ by up to {worst}");
}

/// `Run::train` on LibTorch (as `EGONAV_TRAIN_BACKEND=tch egonav-train train`
/// does) writes a model file the runtime engine loads and runs.
#[cfg(feature = "train-tch")]
#[test]
fn a_libtorch_run_exports_a_model_the_engine_runs() {
    use egonav::predict::engine::{Engine, Precision, kernels};
    let sp = ModelSpec {
        d_model: 16,
        ff: 32,
        enc_layers: 1,
        dec_layers: 1,
        ..spec(16, 32, vec![Modality::Pose], Output::CvResidual)
    };
    let f = features(6, 96, &sp);
    let dir = tempfile::tempdir().unwrap();
    let cfg = egonav::train::fit::TrainConfig {
        spec: sp.clone(),
        epochs: 2,
        batch: 32,
        lr: 1e-3,
        lr_final: None,
        loss: Loss::Raw,
        seed: 1,
        dropout: 0.0,
        data: "synthetic".into(),
    };
    egonav::train::select_backend(egonav::train::BackendKind::Tch);
    let run = egonav::train::fit::Run {
        dir: dir.path().join("run"),
    };
    let model = run
        .train(&cfg, &f, None, None, |_, _| {}, |_, _| {})
        .unwrap();
    egonav::train::select_backend(egonav::train::BackendKind::NdArray);
    let on_disk = egonav::model::ModelFile::load(&run.dir.join("model.egm")).unwrap();
    assert_eq!(on_disk, model);
    Engine::new(&model, Precision::F32, kernels::detect()).unwrap();
}

/// The trainer's gradients (ndarray, `Cxa::forward`) are the loss's: the
/// output head's against central finite differences (the head starts at zero,
/// so every other gradient of the first step is zero and the head's carries
/// the whole greedy chain).
#[test]
fn ndarray_gradients_match_finite_differences() {
    use burn::module::Param;
    let sp = spec(
        32,
        64,
        vec![Modality::Pose, Modality::Semantics],
        Output::CvResidual,
    );
    let f = features(5, 160, &sp);
    let dev = burn::tensor::Device::<Backend>::default();
    let (ny, nm) = f.norms();
    let idx: Vec<usize> = shuffled(f.n, 1, 0).into_iter().take(64).collect();
    let (x, y) = egonav::train::fit::batch_tensors::<Backend>(&f, &idx, &ny, &nm, &dev);
    let ad = init_model::<AutodiffBackend>(&sp, 1, &Default::default());
    let (xa, ya) = egonav::train::fit::batch_tensors::<AutodiffBackend>(
        &f,
        &idx,
        &ny,
        &nm,
        &Default::default(),
    );
    let g = egonav::train::fit::l2(ad.forward(&xa), ya, Loss::Raw, &ny).backward();
    let grad = ad
        .head
        .weight
        .val()
        .grad(&g)
        .unwrap()
        .into_data()
        .to_vec::<f32>()
        .unwrap();
    for k in [0usize, 2, 9] {
        let mut ls = Vec::new();
        for e in [1e-2f32, -1e-2] {
            let mut m = ad.valid();
            let mut w = m.head.weight.val().into_data().to_vec::<f32>().unwrap();
            w[k] += e;
            m.head.weight = Param::from_tensor(Tensor::from_data(
                burn::tensor::TensorData::new(w, [32, 7]),
                &dev,
            ));
            let l: f32 =
                egonav::train::fit::l2(m.forward(&x), y.clone(), Loss::Raw, &ny).into_scalar();
            ls.push(l as f64);
        }
        let fd = (ls[0] - ls[1]) / 2e-2;
        let rel = (fd - grad[k] as f64).abs() / fd.abs().max(1e-3);
        assert!(
            rel < 0.02,
            "head.w[{k}]: autodiff {}, finite difference {fd}",
            grad[k]
        );
    }
}
