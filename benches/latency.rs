//! `cargo bench --bench latency`: per-prediction latency of the CXA engine
//! against the machine's own limit. In one run it measures the read bandwidth
//! of this machine on one core and on both (a streaming read of a buffer the
//! size of each model's weights, through the engine's own worker), the bytes a
//! prediction reads, and the floor they give; then, for the shipped model and
//! a paper-size model with seeded weights, f32 and int8, on one core and on
//! both: p50 / p99 / max, effective GB/s, the ratio to the floor and the
//! encoder / decoder split. Exits non-zero when the paper-size int8 p99 is
//! over 1.5x its floor (both cores when the profile has two) or the shipped
//! model's p99 is over 1 ms. `--quick` runs fewer iterations.

use std::path::Path;
use std::time::Instant;

use egonav::config::Config;
use egonav::model::{ModelFile, ModelSpec};
use egonav::predict::engine::split::Worker;
use egonav::predict::engine::{Engine, Precision, kernels};
use egonav::predict::{ModelInput, Path as Forecast, Predictor};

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

/// Sums a buffer with the widest loads this CPU has (a read stream only).
fn read_sum(b: &[u64]) -> u64 {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx512f") {
        // SAFETY: avx512f detected just above.
        return unsafe { read_sum_512(b) };
    }
    let mut acc = [0u64; 8];
    for c in b.chunks_exact(8) {
        for (a, v) in acc.iter_mut().zip(c) {
            *a = a.wrapping_add(*v);
        }
    }
    acc.iter().fold(0, |a, v| a.wrapping_add(*v))
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn read_sum_512(b: &[u64]) -> u64 {
    use std::arch::x86_64::*;
    let mut acc = [_mm512_setzero_si512(); 4];
    let p = b.as_ptr();
    let mut i = 0;
    while i + 32 <= b.len() {
        for (j, a) in acc.iter_mut().enumerate() {
            let v = unsafe { _mm512_loadu_si512(p.add(i + 8 * j) as *const _) };
            *a = _mm512_add_epi64(*a, v);
        }
        i += 32;
    }
    let s = _mm512_add_epi64(
        _mm512_add_epi64(acc[0], acc[1]),
        _mm512_add_epi64(acc[2], acc[3]),
    );
    _mm512_reduce_add_epi64(s) as u64
}

/// Read bandwidth (GB/s, best of `reps`) over a buffer of `bytes`, on this
/// core alone and on both (the engine's worker reading the second half).
fn bandwidth(bytes: usize, worker: Option<&Worker>, reps: usize) -> (f64, Option<f64>) {
    let buf: Vec<u64> = (0..bytes.div_ceil(8).max(64) as u64).collect();
    let n = buf.len() * 8;
    let best = |f: &dyn Fn()| {
        f();
        (0..reps)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let one = n as f64
        / best(&|| {
            std::hint::black_box(read_sum(&buf));
        })
        / 1e9;
    let two = worker.map(|w| {
        n as f64
            / best(&|| {
                w.join(8, &|c, _| {
                    let (a, b) = egonav::predict::engine::split::range(buf.len(), 8, c, 8);
                    std::hint::black_box(read_sum(&buf[a..b]));
                });
            })
            / 1e9
    });
    (one, two)
}

#[derive(Clone, Copy)]
struct Row {
    p50: f64,
    p99: f64,
}

/// Latency of `engine` (ms percentiles of `iters` predictions) and one line
/// of report; the floor is the bytes per prediction at `bw_gbs`, the read
/// bandwidth of a buffer the size of all the weights.
fn measure(label: &str, engine: &mut Engine, input: &ModelInput, iters: usize, bw_gbs: f64) -> Row {
    let mut out = Forecast::default();
    for _ in 0..5 {
        engine.predict(input, &mut out).expect("prediction");
    }
    let late0 = engine.split_fallbacks();
    let mut ts = Vec::with_capacity(iters);
    let (mut enc, mut dec) = (0f64, 0f64);
    for _ in 0..iters {
        let t = Instant::now();
        engine.predict(input, &mut out).expect("prediction");
        ts.push(t.elapsed().as_secs_f64() * 1e3);
        let s = engine.timing();
        enc += s.encoder.as_secs_f64();
        dec += s.decoder.as_secs_f64();
    }
    ts.sort_by(f64::total_cmp);
    let q = |f: f64| ts[((f * iters as f64).ceil() as usize).clamp(1, iters) - 1];
    let (p50, p99, max) = (q(0.5), q(0.99), ts[iters - 1]);
    let bytes = engine.bytes_per_prediction() as f64;
    let floor = bytes / (bw_gbs * 1e9) * 1e3;
    let cores = if engine.split().is_some() { 2 } else { 1 };
    println!(
        "{label:<18} {cores}c  p50 {p50:8.3}  p99 {p99:8.3}  max {max:8.3} ms  {:6.2} GB/s  floor {floor:7.3} ms  p50/floor {:5.2}  p99/floor {:5.2}  encoder {:4.1} % / decoder steps {:4.1} %",
        bytes / (p50 * 1e-3) / 1e9,
        p50 / floor,
        p99 / floor,
        100.0 * enc / (enc + dec),
        100.0 * dec / (enc + dec),
    );
    let late = engine.split_fallbacks() - late0;
    if late > 0 {
        println!(
            "{:<18}     the worker fell behind {late} times: one core for {:?} after each (a loaded machine)",
            "",
            egonav::predict::engine::split::BENCH
        );
    }
    Row { p50, p99 }
}

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}

/// Each model at both precisions, on one core and (profile permitting) on two.
struct Case<'a> {
    label: &'a str,
    file: &'a ModelFile,
    prec: Precision,
    iters: usize,
}

fn main() {
    let cfg = Config::load(Path::new("firmware-config/default.toml")).expect("default config");
    let quick = std::env::args().any(|a| a == "--quick");
    // Inference runs on the predict thread's core, the last the profile
    // names; the split worker on the first.
    let core = *cfg.board.cores.last().unwrap_or(&0);
    let other = (cfg.board.cores.len() == 2).then(|| cfg.board.cores[0]);
    let pinned = egonav::cpu::pin_to(core);
    let iters = if quick { 20 } else { 200 };
    println!(
        "CPU: {}; kernels available {:?}, chosen {}; predict on core {core} (pinned: {pinned}), worker on {other:?}; load {}",
        cpu_model(),
        kernels::available()
            .iter()
            .map(|k| k.name)
            .collect::<Vec<_>>(),
        kernels::detect().name,
        load()
    );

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
    let paper = ModelFile::random(&spec, 7);
    let paper_q = paper.quantized();
    let shipped_path = cfg
        .model_path(Path::new("firmware-config/default.toml"))
        .filter(|p| p.exists());
    let shipped = shipped_path
        .as_ref()
        .map(|p| ModelFile::load(p).expect("shipped model"));
    let mut cases = Vec::new();
    if let Some(m) = &shipped {
        for prec in [Precision::F32, Precision::Int8] {
            cases.push(Case {
                label: if prec == Precision::F32 {
                    "shipped f32"
                } else {
                    "shipped int8"
                },
                file: m,
                prec,
                iters: iters * 10,
            });
        }
    } else {
        println!("shipped model: none in models/ (skipped)");
    }
    cases.push(Case {
        label: "paper-size f32",
        file: &paper,
        prec: Precision::F32,
        iters: iters / 4,
    });
    cases.push(Case {
        label: "paper-size int8",
        file: &paper_q,
        prec: Precision::Int8,
        iters,
    });

    let probe = other.map(|c| Worker::start(c).expect("bandwidth worker"));
    let mut paper_int8: Option<(f64, f64)> = None;
    let mut shipped_p99: Option<f64> = None;
    for c in &cases {
        let mut e = Engine::new(c.file, c.prec, kernels::detect()).expect("engine");
        let inp = input(&c.file.spec, 2);
        // The bandwidth of a buffer the size of these weights, right before
        // their latency (same cache regime, same load).
        let reps = if quick { 3 } else { 8 };
        let (bw1, bw2) = bandwidth(e.weight_bytes(), probe.as_ref(), reps);
        println!(
            "{}: {:.2} MB of weights, {:.2} MB read per prediction; read bandwidth {bw1:.1} GB/s on one core{}",
            c.label,
            e.weight_bytes() as f64 / 1e6,
            e.bytes_per_prediction() as f64 / 1e6,
            bw2.map_or(String::new(), |b| format!(", {b:.1} GB/s on both"))
        );
        // The decoder re-reads one step's weights T_pred - 1 more times; from
        // a buffer that size they may come from a nearer cache. Shown, not gated.
        let (step, again) = (
            e.decoder_step_bytes(),
            e.bytes_per_prediction() - e.weight_bytes(),
        );
        let (sb1, sb2) = bandwidth(step, probe.as_ref(), reps);
        let cache_floor =
            |bw: f64, sbw: f64| (e.weight_bytes() as f64 / bw + again as f64 / sbw) / 1e9 * 1e3;
        println!(
            "{:<18}     a decoder step's {:.2} MB read at {sb1:.1} GB/s on one core{}: cache-aware floor {:.3} ms on one core{}",
            "",
            step as f64 / 1e6,
            sb2.map_or(String::new(), |b| format!(", {b:.1} on both")),
            cache_floor(bw1, sb1),
            bw2.zip(sb2).map_or(String::new(), |(b, sb)| format!(
                ", {:.3} ms on both",
                cache_floor(b, sb)
            ))
        );
        let r1 = measure(c.label, &mut e, &inp, c.iters, bw1);
        let mut best = r1;
        if let (Some(core), Some(bw2)) = (other, bw2) {
            e.split_onto(Some(core)).expect("engine worker");
            if e.split().is_none() {
                println!("{:<18}     {}", "", e.describe());
            } else {
                best = measure(c.label, &mut e, &inp, c.iters, bw2);
                println!(
                    "{:<18}     two cores / one (p50): {:.2}x",
                    "",
                    r1.p50 / best.p50
                );
            }
            let floor2 = e.bytes_per_prediction() as f64 / (bw2 * 1e9) * 1e3;
            e.split_onto(None).expect("one core");
            if c.label == "paper-size int8" {
                paper_int8 = Some((best.p99, floor2));
            }
        } else if c.label == "paper-size int8" {
            paper_int8 = Some((r1.p99, e.bytes_per_prediction() as f64 / (bw1 * 1e9) * 1e3));
        }
        // The shipped model as the runtime runs it: its file's precision, the profile's cores.
        if c.label.starts_with("shipped") && c.prec == Precision::of(c.file) {
            shipped_p99 = Some(best.p99);
        }
    }
    println!(
        "peak resident memory: {:.1} MB; load after {}",
        peak_rss_kb() as f64 / 1024.0,
        load()
    );
    let mut fail = false;
    if let Some((p99, floor)) = paper_int8 {
        let ok = p99 <= 1.5 * floor;
        fail |= !ok;
        println!(
            "{}: paper-size int8 p99 {p99:.3} ms is {:.2}x its floor {floor:.3} ms (limit 1.5x)",
            if ok { "ok" } else { "FAIL" },
            p99 / floor
        );
    }
    if let Some(p99) = shipped_p99 {
        let ok = p99 <= 1.0;
        fail |= !ok;
        println!(
            "{}: shipped model p99 {p99:.3} ms (limit 1 ms)",
            if ok { "ok" } else { "FAIL" }
        );
    }
    if fail {
        std::process::exit(1);
    }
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
    let norms: Vec<Norm> = spec
        .modalities
        .iter()
        .map(|m| Norm::identity(m.dim(spec.code_dim as usize)))
        .collect();
    let file = egonav::train::export::export(
        &model,
        spec,
        Norm::identity(7),
        norms,
        "random burn init".into(),
    )
    .expect("export");
    let inp = input(spec, 3);
    let mut xs = vec![Tensor::<Backend, 3>::from_data(
        TensorData::new(
            inp.y[..3].iter().flatten().copied().collect::<Vec<f32>>(),
            [1, 3, 7],
        ),
        &dev,
    )];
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
        xs.push(Tensor::<Backend, 3>::from_data(
            TensorData::new(rows, [1, 3, d]),
            &dev,
        ));
    }
    let iters = if quick { 3 } else { 10 };
    let _ = model.forward(&xs).into_data();
    let mut h = egonav::runtime::Histogram::default();
    for _ in 0..iters {
        let t = Instant::now();
        let _ = model.forward(&xs).into_data();
        h.record(t.elapsed());
    }
    println!("{:<28} {:>5}  {}", "paper-size burn ndarray f32", "-", h);
    for prec in [Precision::F32, Precision::Int8] {
        let m = if prec == Precision::Int8 {
            file.quantized()
        } else {
            file.clone()
        };
        let mut e = Engine::new(&m, prec, kernels::detect()).expect("engine");
        let bw = bandwidth(e.weight_bytes(), None, 3).0;
        let he = measure(
            &format!("  same weights, engine {prec:?}"),
            &mut e,
            &inp,
            iters * 5,
            bw,
        );
        println!(
            "  burn / engine {prec:?} (p50): {:.1}x",
            h.quantile_us(0.5) as f64 / 1e3 / he.p50
        );
    }
}
