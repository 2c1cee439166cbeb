//! `cargo bench --bench kernels`: each kernel set (scalar, and AVX2 or NEON
//! where the CPU has it) on the engine's shapes, one and three tokens (a
//! stream's tokens share one pass over the weights). Throughput is reported
//! in weight bytes per second (GB/s) and in multiply-adds per second (GMAC/s).
//! Also the hand-over cost of one split step between the two cores.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use egonav::predict::engine::kernels::{self, pad_k};

fn shapes() -> [(usize, usize); 3] {
    // (rows, k): attention projections, FF up, FF down of the paper-size model.
    [(512, 512), (2048, 512), (512, 2048)]
}

fn bench(c: &mut Criterion) {
    for ks in kernels::available() {
        for &(rows, k) in &shapes() {
            let kp = pad_k(k);
            for tokens in [1usize, 3] {
                let wi: Vec<i8> = (0..rows * kp)
                    .map(|i| ((i * 31 % 255) as i32 - 127) as i8)
                    .collect();
                let xi: Vec<i8> = (0..tokens * kp)
                    .map(|i| ((i * 17 % 255) as i32 - 127) as i8)
                    .collect();
                let wf: Vec<f32> = wi.iter().map(|&v| v as f32 / 127.0).collect();
                let xf: Vec<f32> = xi.iter().map(|&v| v as f32 / 127.0).collect();
                let (mut oi, mut of) = (vec![0i32; tokens * rows], vec![0f32; tokens * rows]);
                let id = format!("{}x{}/t{}", rows, k, tokens);
                let macs = (rows * kp * tokens) as u64;
                for (unit, tp) in [("GB/s", None), ("GMAC/s", Some(macs))] {
                    let mut g = c.benchmark_group(format!("{} int8 {unit}", ks.name));
                    g.throughput(
                        tp.map_or(Throughput::Bytes((rows * kp) as u64), Throughput::Elements),
                    );
                    g.bench_function(BenchmarkId::from_parameter(&id), |b| {
                        b.iter(|| (ks.gemm_i8)(&wi, rows, kp, &xi, tokens, &mut oi))
                    });
                    g.finish();
                    let mut g = c.benchmark_group(format!("{} f32 {unit}", ks.name));
                    g.throughput(tp.map_or(
                        Throughput::Bytes((rows * kp * 4) as u64),
                        Throughput::Elements,
                    ));
                    g.bench_function(BenchmarkId::from_parameter(&id), |b| {
                        b.iter(|| (ks.gemm_f32)(&wf, rows, kp, &xf, tokens, &mut of))
                    });
                    g.finish();
                }
            }
        }
    }
}

/// The hand-over cost of a split step: an empty job over 1, 2 and 8 chunks
/// (the engine's worker on core 0, this thread on core 1 when pinnable).
fn join(c: &mut Criterion) {
    use egonav::predict::engine::split::Worker;
    egonav::cpu::pin_to(1);
    let w = Worker::start(0).expect("worker");
    let mut g = c.benchmark_group("split join (empty)");
    for chunks in [1usize, 2, 8] {
        g.bench_function(BenchmarkId::from_parameter(chunks), |b| {
            b.iter(|| {
                w.join(chunks, &|c, _| {
                    std::hint::black_box(c);
                })
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = kernels_bench;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(1)).warm_up_time(std::time::Duration::from_millis(300));
    targets = join, bench
}
criterion_main!(kernels_bench);
