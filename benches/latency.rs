//! `cargo bench --bench latency`: per-prediction latency of the CXA engine, f32
//! and int8, for the shipped model (when there is one) and a paper-size model
//! with seeded random weights. Prints p50/p99/max, weight bytes and peak
//! resident memory; exits non-zero when the paper-size int8 p99 exceeds the
//! default board's frame budget.

use std::path::Path;
use std::time::Instant;

use egonav::config::Config;
use egonav::model::{ModelFile, ModelSpec};
use egonav::predict::engine::{Engine, Precision, kernels};
use egonav::predict::{ModelInput, Path as Forecast, Predictor};
use egonav::runtime::Histogram;

fn input(spec: &ModelSpec, seed: u64) -> ModelInput {
    let mut rng = egonav::model::random::SplitMix(seed);
    let mut m = ModelInput::zeroed(spec.t_obs as usize, spec.t_pred as usize, 0.5);
    for t in 0..m.t_obs {
        m.y[t] = [0.05 * t as f32, 0.0, 0.6 * t as f32, 0.0, 0.0, 0.0, 1.0];
        m.keypoints[t]
            .iter_mut()
            .for_each(|v| *v = 240.0 + 100.0 * rng.unit());
        m.centers[t]
            .iter_mut()
            .for_each(|v| *v = 240.0 + 100.0 * rng.unit());
        m.boxes[t]
            .iter_mut()
            .for_each(|v| *v = 240.0 + 100.0 * rng.unit());
    }
    let mut codes = [[0f32; egonav::frame::MAX_CODE]; egonav::predict::MAX_OBS];
    codes.iter_mut().flatten().for_each(|v| *v = rng.unit());
    m.semantics = Some(codes);
    m.depth = Some(codes);
    m.code_dim = spec.code_dim as usize;
    m.people = 5;
    m
}

fn peak_rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0)
}

fn measure(label: &str, engine: &mut Engine, input: &ModelInput, iters: usize) -> Histogram {
    let mut out = Forecast::default();
    for _ in 0..5 {
        engine.predict(input, &mut out).expect("prediction");
    }
    let mut h = Histogram::default();
    for _ in 0..iters {
        let t = Instant::now();
        engine.predict(input, &mut out).expect("prediction");
        h.record(t.elapsed());
    }
    println!(
        "{label:<28} {:>5}  {}  weights {:>7.2} MB",
        engine.kernels(),
        h,
        engine.weight_bytes() as f64 / 1e6
    );
    h
}

fn main() {
    let cfg = Config::load(Path::new("firmware-config/default.toml")).expect("default config");
    let budget_us = (cfg.board.frame_budget_ms * 1000.0) as u64;
    let quick = std::env::args().any(|a| a == "--quick");
    // Inference runs on the predict thread's core: the last one the profile names.
    let core = *cfg.board.cores.last().unwrap_or(&0);
    let pinned = egonav::runtime::pin_to(core);
    let iters = if quick { 20 } else { 200 };
    println!("kernels detected: {}; measuring on core {core} of the profile's {:?} (pinned: {pinned})", kernels::detect().name, cfg.board.cores);

    let shipped = cfg.model_path(Path::new("firmware-config/default.toml"));
    if let Some(p) = shipped.filter(|p| p.exists()) {
        let m = ModelFile::load(&p).expect("shipped model");
        let inp = input(&m.spec, 1);
        for prec in [Precision::F32, Precision::Int8] {
            let mut e = Engine::new(&m, prec, kernels::detect()).expect("engine");
            measure(&format!("shipped {:?}", prec), &mut e, &inp, iters * 5);
        }
    } else {
        println!("shipped model: none in models/ (skipped)");
    }

    let spec = ModelSpec::paper();
    #[cfg(feature = "train")]
    burn_comparison(&spec, quick);
    println!(
        "paper-size spec: d {} ff {} heads {} enc {}x{} dec {} ({} parameters)",
        spec.d_model,
        spec.ff,
        spec.heads,
        1 + spec.modalities.len(),
        spec.enc_layers,
        spec.dec_layers,
        spec.parameters()
    );
    let m = ModelFile::random(&spec, 7);
    let inp = input(&spec, 2);
    let mut f32e = Engine::new(&m, Precision::F32, kernels::detect()).expect("engine");
    measure("paper-size f32", &mut f32e, &inp, iters / 4);
    drop(f32e);
    let q = m.quantized();
    drop(m);
    let mut i8e = Engine::new(&q, Precision::Int8, kernels::detect()).expect("engine");
    let h = measure("paper-size int8", &mut i8e, &inp, iters);
    println!(
        "peak resident memory: {:.1} MB",
        peak_rss_kb() as f64 / 1024.0
    );
    let p99 = h.quantile_us(0.99);
    if p99 > budget_us {
        println!(
            "FAIL: paper-size int8 p99 {:.3} ms exceeds the frame budget {:.1} ms",
            p99 as f64 / 1e3,
            budget_us as f64 / 1e3
        );
        std::process::exit(1);
    }
    println!(
        "ok: paper-size int8 p99 {:.3} ms within the frame budget {:.1} ms",
        p99 as f64 / 1e3,
        budget_us as f64 / 1e3
    );
}

/// The same paper-size weights in burn's ndarray backend (batch 1, no autodiff)
/// against the engine: the ratio is what the on-device engine buys.
#[cfg(feature = "train")]
fn burn_comparison(spec: &ModelSpec, quick: bool) {
    use burn::tensor::{Tensor, TensorData};
    use egonav::model::Norm;
    use egonav::train::Backend;
    use egonav::train::model::Cxa;
    let dev = burn::tensor::Device::<Backend>::default();
    let model = Cxa::<Backend>::new(spec, &dev);
    let norms: Vec<Norm> = spec.modalities.iter().map(|m| Norm::identity(m.dim(spec.code_dim as usize))).collect();
    let file = egonav::train::export::export(&model, spec, Norm::identity(7), norms, "random burn init".into()).expect("export");
    let inp = input(spec, 3);
    let mut xs = vec![Tensor::<Backend, 3>::from_data(TensorData::new(inp.y[..3].iter().flatten().copied().collect::<Vec<f32>>(), [1, 3, 7]), &dev)];
    for m in &spec.modalities {
        let rows: Vec<f32> = (0..3)
            .flat_map(|t| match m {
                egonav::model::Modality::Pose => inp.keypoints[t].to_vec(),
                egonav::model::Modality::Box => inp.boxes[t].to_vec(),
                egonav::model::Modality::Center => inp.centers[t].to_vec(),
                _ => inp.semantics.as_ref().unwrap()[t][..spec.code_dim as usize].to_vec(),
            })
            .collect();
        let d = rows.len() / 3;
        xs.push(Tensor::<Backend, 3>::from_data(TensorData::new(rows, [1, 3, d]), &dev));
    }
    let iters = if quick { 3 } else { 10 };
    let _ = model.forward(&xs).into_data();
    let mut h = Histogram::default();
    for _ in 0..iters {
        let t = Instant::now();
        let _ = model.forward(&xs).into_data();
        h.record(t.elapsed());
    }
    println!("{:<28} {:>5}  {}", "paper-size burn ndarray f32", "-", h);
    for prec in [Precision::F32, Precision::Int8] {
        let m = if prec == Precision::Int8 { file.quantized() } else { file.clone() };
        let mut e = Engine::new(&m, prec, kernels::detect()).expect("engine");
        let he = measure(&format!("  same weights, engine {prec:?}"), &mut e, &inp, iters * 5);
        println!("  burn / engine {prec:?} (p50): {:.1}x", h.quantile_us(0.5) as f64 / he.quantile_us(0.5).max(1) as f64);
    }
}
