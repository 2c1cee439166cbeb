//! Training throughput of the CXA-Transformer (issue 16): samples per second
//! of full Adam steps, split into the batch (gather + normalise + tensors),
//! the forward pass with the loss, the backward pass and the optimiser step,
//! on the real data pipeline: a small synthetic dataset from
//! `data::synth::generate`, its semantic maps turned into scene codes by a
//! scene encoder (untrained: the codes' values do not change the step's
//! cost), the training-set normalisation and the trainer's own step
//! (`train::fit::train_step`).
//!
//! ```sh
//! cargo bench --features train --bench train_step                  # shipped config, ndarray
//! cargo bench --features train --bench train_step -- --config paper
//! cargo bench --features train-tch --bench train_step -- --backend tch   # LibTorch (docs/trainer-speed.md)
//! ```
//!
//! Options: `--config shipped|paper|both`, `--backend ndarray|tch`,
//! `--steps N`, `--warmup N`, `--batch N`, `--train N` (dataset size),
//! `--cached` (the decode with a key/value cache, `Cxa::forward_cached`:
//! faster, but its ndarray gradients are wrong, so the trainer does not use it).
//! The shipped configuration is `models/README.md`'s: d 64, FF 128, 4 heads,
//! 2+2 layers, Y+P+S, residual output, raw L2 loss, batch 256. The paper
//! configuration: d 512, FF 2048, 3+3 layers, batch 256 (the paper's 1024 does
//! not finish a few steps in minutes on two cores; `--batch 1024` runs it).

use std::time::Instant;

// As `egonav-train` does (docs/trainer-speed.md: the default allocator
// made the ndarray backend spend more time in the kernel than in user code).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::backend::AutodiffBackend as AutodiffBackendT;

use egonav::data::Split;
use egonav::data::synth::{GenConfig, generate};
use egonav::model::{Fusion, MapKind, Modality, ModelSpec, Norm, Output, PosEncoding};
use egonav::train::features::Features;
use egonav::train::fit::{Loss, StepTimes, batch_tensors, init_model, l2, shuffled, train_step};
use egonav::train::model::Cxa;

struct Opts {
    config: String,
    backend: String,
    steps: usize,
    warmup: usize,
    batch: Option<usize>,
    train: usize,
    /// Time the decode with the key/value cache (`Cxa::forward_cached`; not what the trainer runs).
    cached: bool,
}

fn opts() -> Opts {
    let mut o = Opts {
        config: "shipped".into(),
        backend: "ndarray".into(),
        steps: 0,
        warmup: 0,
        batch: None,
        train: 2048,
        cached: false,
    };
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut i = 0;
    while i < args.len() {
        let val = args.get(i + 1).cloned().unwrap_or_default();
        let num = || {
            val.parse::<usize>()
                .unwrap_or_else(|_| panic!("{}: a number, got `{val}`", args[i]))
        };
        match args[i].as_str() {
            "--config" => o.config = val.clone(),
            "--backend" => o.backend = val.clone(),
            "--steps" => o.steps = num(),
            "--warmup" => o.warmup = num(),
            "--batch" => o.batch = Some(num()),
            "--train" => o.train = num(),
            "--cached" => {
                o.cached = true;
                i += 1;
                continue;
            }
            // `cargo bench` passes `--bench`; anything else is a filter we do not use.
            _ => {
                i += 1;
                continue;
            }
        }
        i += 2;
    }
    o
}

fn spec(d: u32, ff: u32, enc: u32, dec: u32) -> ModelSpec {
    ModelSpec {
        d_model: d,
        ff,
        heads: 4,
        enc_layers: enc,
        dec_layers: dec,
        t_obs: egonav::data::T_OBS as u32,
        t_pred: egonav::data::T_PRED as u32,
        modalities: vec![Modality::Pose, Modality::Semantics],
        fusion: Fusion::Cxa,
        pos: PosEncoding::Sinusoidal,
        code_dim: egonav::data::CODE_DIM as u32,
        output: Output::CvResidual,
    }
}

/// The training features of a small synthetic dataset, scene codes included.
fn features(n_train: usize, sp: &ModelSpec) -> Features {
    let dir = tempfile::tempdir().expect("temp dir");
    let t = Instant::now();
    let gcfg = GenConfig {
        seed: 1,
        train: n_train as u64,
        test: 8,
        jobs: 2,
        ..GenConfig::default()
    };
    generate(&gcfg, dir.path(), &mut |_, _, _| {}).expect("synthetic data");
    let mut train =
        egonav::train::cli::load_split(dir.path(), Split::Train, 0).expect("train split");
    // An untrained semantics encoder (0 epochs) over the real maps: the real
    // code pipeline, at no training cost.
    let (sem, _) = egonav::train::scene_ae::train_scene_encoders(
        &train,
        &[MapKind::Semantics],
        egonav::data::CODE_DIM,
        0,
        256,
        |_| {},
    )
    .expect("scene encoder");
    egonav::train::scene_ae::encode_samples(&mut train, sem.as_ref(), None).expect("scene codes");
    let k = sp.code_dim as usize;
    let train: Vec<_> = train
        .into_iter()
        .filter(|s| egonav::train::features::missing(s, &sp.modalities, k).is_none())
        .collect();
    let f = Features::new(
        &train,
        &sp.modalities,
        k,
        sp.t_obs as usize,
        sp.t_pred as usize,
    );
    eprintln!(
        "data: {} synthetic training samples with scene codes ({:.1} s to make)",
        f.n,
        t.elapsed().as_secs_f64()
    );
    f
}

/// `train_step` with `Cxa::forward_cached` (the key/value-cached decode).
#[allow(clippy::too_many_arguments)]
fn step_cached<B: AutodiffBackendT, O: burn::optim::Optimizer<Cxa<B>, B>>(
    model: Cxa<B>,
    optim: &mut O,
    f: &Features,
    idx: &[usize],
    norm_y: &Norm,
    norm: &[Norm],
    dev: &burn::tensor::Device<B>,
    t: &mut StepTimes,
) -> (Cxa<B>, f64) {
    let t0 = Instant::now();
    let (x, y) = batch_tensors::<B>(f, idx, norm_y, norm, dev);
    let t1 = Instant::now();
    let loss = l2(model.forward_cached(&x), y, Loss::Raw, norm_y);
    let l: f64 = burn::tensor::ElementConversion::elem(loss.clone().into_scalar());
    let t2 = Instant::now();
    let grads = GradientsParams::from_grads(loss.backward(), &model);
    let t3 = Instant::now();
    let model = optim.step(1e-3, model, grads);
    let t4 = Instant::now();
    t.batch += (t1 - t0).as_secs_f64();
    t.forward += (t2 - t1).as_secs_f64();
    t.backward += (t3 - t2).as_secs_f64();
    t.optim += (t4 - t3).as_secs_f64();
    (model, l)
}

#[allow(clippy::too_many_arguments)]
fn run<B: AutodiffBackendT>(
    name: &str,
    backend: &str,
    sp: &ModelSpec,
    f: &Features,
    batch: usize,
    warmup: usize,
    steps: usize,
    cached: bool,
) {
    let dev = burn::tensor::Device::<B>::default();
    let mut model = init_model::<B>(sp, 1, &dev);
    let mut optim = AdamConfig::new().init::<B, Cxa<B>>();
    let (norm_y, norm) = f.norms();
    let mut order = Vec::new();
    let mut epoch = 0;
    let mut next = || {
        if order.len() < batch {
            order.extend(shuffled(f.n, 1, epoch));
            epoch += 1;
        }
        order.drain(..batch).collect::<Vec<usize>>()
    };
    for _ in 0..warmup {
        let idx = next();
        if cached {
            (model, _) = step_cached(
                model,
                &mut optim,
                f,
                &idx,
                &norm_y,
                &norm,
                &dev,
                &mut StepTimes::default(),
            );
        } else {
            (model, _) = train_step(
                model,
                &mut optim,
                f,
                &idx,
                &norm_y,
                &norm,
                Loss::Raw,
                1e-3,
                &dev,
                None,
            );
        }
    }
    let mut per_step = Vec::with_capacity(steps);
    let mut sum = StepTimes::default();
    let mut last_loss = 0.0;
    for _ in 0..steps {
        let idx = next();
        let mut t = StepTimes::default();
        if cached {
            (model, last_loss) =
                step_cached(model, &mut optim, f, &idx, &norm_y, &norm, &dev, &mut t);
        } else {
            (model, last_loss) = train_step(
                model,
                &mut optim,
                f,
                &idx,
                &norm_y,
                &norm,
                Loss::Raw,
                1e-3,
                &dev,
                Some(&mut t),
            );
        }
        per_step.push(t.total());
        sum.batch += t.batch;
        sum.forward += t.forward;
        sum.backward += t.backward;
        sum.optim += t.optim;
    }
    per_step.sort_by(f64::total_cmp);
    let median = per_step[per_step.len() / 2];
    let n = steps as f64;
    let ms = |s: f64| s / n * 1e3;
    println!(
        "train_step {name} [{backend}{}] d{} ff{} enc{} dec{} Y+P+S ({} params), batch {batch}, {steps} steps after {warmup} warm-up, threads {}",
        if cached { ", cached decode" } else { "" },
        sp.d_model,
        sp.ff,
        sp.enc_layers,
        sp.dec_layers,
        sp.parameters(),
        threads()
    );
    println!(
        "  step median {:.1} ms, min {:.1} ms -> {:.0} samples/s (median), {:.0} samples/s (min); last loss {last_loss:.4}",
        median * 1e3,
        per_step[0] * 1e3,
        batch as f64 / median,
        batch as f64 / per_step[0]
    );
    println!(
        "  mean per step: batch {:.1} ms, forward {:.1} ms, backward {:.1} ms, optimiser {:.1} ms (total {:.1} ms)",
        ms(sum.batch),
        ms(sum.forward),
        ms(sum.backward),
        ms(sum.optim),
        ms(sum.total())
    );
    println!(
        "  as samples/s of each part alone: forward {:.0}, backward {:.0}, optimiser {:.0}",
        batch as f64 * n / sum.forward,
        batch as f64 * n / sum.backward,
        batch as f64 * n / sum.optim
    );
}

fn threads() -> String {
    let rayon = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "default".into());
    let avail = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("RAYON_NUM_THREADS={rayon}, {avail} CPUs")
}

fn main() {
    let o = opts();
    let configs: Vec<(&str, ModelSpec, usize, usize, usize)> = match o.config.as_str() {
        "shipped" => vec![("shipped", spec(64, 128, 2, 2), 256, 2, 10)],
        "paper" => vec![("paper", spec(512, 2048, 3, 3), 256, 1, 4)],
        "both" => vec![
            ("shipped", spec(64, 128, 2, 2), 256, 2, 10),
            ("paper", spec(512, 2048, 3, 3), 256, 1, 4),
        ],
        c => panic!("--config shipped|paper|both, got `{c}`"),
    };
    let f = features(o.train, &configs[0].1);
    for (name, sp, batch, warmup, steps) in configs {
        let batch = o.batch.unwrap_or(batch).min(f.n);
        let warmup = if o.warmup > 0 { o.warmup } else { warmup };
        let steps = if o.steps > 0 { o.steps } else { steps };
        match o.backend.as_str() {
            "ndarray" => run::<egonav::train::AutodiffBackend>(
                name, "ndarray", &sp, &f, batch, warmup, steps, o.cached,
            ),
            #[cfg(feature = "train-tch")]
            "tch" => run::<egonav::train::TchAutodiff>(
                name, "tch", &sp, &f, batch, warmup, steps, o.cached,
            ),
            b => panic!("--backend `{b}`: ndarray, or tch in a build with --features train-tch"),
        }
    }
}
