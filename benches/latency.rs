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
    let iters = if quick { 20 } else { 200 };
    println!(
        "machine: {} cores; kernels detected: {}",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        kernels::detect().name
    );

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
