//! Soak runs of the runtime with the default profile and the shipped model
//! (`docs/faults.md` has the figures):
//!
//! - `cargo run --release --example soak -- replay [MINUTES]` (default 60): a
//!   synthetic walk of that length, generated frame by frame, replayed as
//!   fast as possible twice. Passes when both runs give byte-identical cues,
//!   no prediction misses its budget, and peak RSS grows by less than 1 %
//!   after the first tenth of the run.
//! - `cargo run --release --example soak -- live [MINUTES] [RESTARTS]`
//!   (default 10 and 3): the same walk fed over a Unix socket at camera rate
//!   by a feeder that is killed (the connection closes) and restarted
//!   RESTARTS times, 1 s down each time. Passes when every restart is
//!   reconnected, FAIL comes each time and guidance resumes.

#[path = "../tests/common/mod.rs"]
mod common;

use std::io::Write;
use std::os::unix::net::UnixListener;
use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use egonav::config::Config;
use egonav::frame::codec::{RecordingReader, RecordingWriter};
use egonav::model::ModelFile;
use egonav::predict::Predictor;
use egonav::predict::engine::{Engine, Precision, kernels};
use egonav::predict::fallback::Fallback;
use egonav::runtime::{self, Clock, Mode, MonotonicClock, Source};
use egonav::sink::JsonLines;

const FPS: u32 = 30;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize, d: f32| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let ok = match args.first().map(String::as_str) {
        Some("replay") => replay(num(1, 60.0)),
        Some("live") => live(num(1, 10.0), num(2, 3.0) as u32),
        _ => {
            eprintln!("usage: soak replay [MINUTES] | soak live [MINUTES] [RESTARTS]");
            return ExitCode::from(2);
        }
    };
    println!("cpu: {}", cpu());
    if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

fn config() -> Config {
    Config::load(Path::new("firmware-config/default.toml")).expect("default profile")
}

/// The shipped model as the runtime runs it (int8 engine, constant velocity behind).
fn predictor(cfg: &Config) -> Box<dyn Predictor + Send> {
    let m = ModelFile::load(Path::new("models/cxa-int8.egm")).expect("models/cxa-int8.egm");
    let e = Engine::new(&m, Precision::Int8, kernels::detect()).expect("engine");
    Box::new(Fallback::new(
        Box::new(e),
        Duration::from_secs_f32(cfg.board.frame_budget_ms / 1000.0),
    ))
}

/// Hashes what is written (the cue log), keeping nothing.
#[derive(Default)]
struct Digest {
    crc: crc32fast::Hasher,
    bytes: u64,
}

impl Write for Digest {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.crc.update(b);
        self.bytes += b.len() as u64;
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        })
        .unwrap_or(0)
}

/// Samples RSS every 200 ms while `f` runs; returns f's value and the samples.
fn sampled<T>(f: impl FnOnce() -> T) -> (T, Vec<u64>) {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let sampler = std::thread::spawn(move || {
        let mut v = Vec::new();
        while !s.load(Ordering::Relaxed) {
            v.push(rss_kb());
            std::thread::sleep(Duration::from_millis(200));
        }
        v
    });
    let out = f();
    stop.store(true, Ordering::Relaxed);
    (out, sampler.join().unwrap())
}

/// Peak RSS over the first tenth of the samples and over the whole run, kB.
fn peaks(samples: &[u64]) -> (u64, u64) {
    let warm = (samples.len() / 10).max(1);
    let early = samples[..warm.min(samples.len())]
        .iter()
        .copied()
        .max()
        .unwrap_or(0);
    (early, samples.iter().copied().max().unwrap_or(0))
}

fn replay(minutes: f32) -> bool {
    let cfg = config();
    let mut digests = Vec::new();
    let mut ok = true;
    for run in 1..=2 {
        let start = Instant::now();
        let ((report, sink), samples) = sampled(|| {
            let reader =
                RecordingReader::open(common::WalkReader::new(minutes * 60.0, FPS)).expect("walk");
            let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::default());
            runtime::run(
                reader,
                "soak walk".into(),
                &cfg,
                predictor(&cfg),
                JsonLines::new(Digest::default()),
                clock,
                Mode::Replay,
            )
        });
        let secs = start.elapsed().as_secs_f64();
        let d = sink.into_inner();
        let (early, peak) = peaks(&samples);
        let growth = (peak as f64 - early as f64) / early.max(1) as f64 * 100.0;
        let p = &report.predict;
        println!(
            "replay run {run}: {minutes} min walk, {} frames, {} predictions in {secs:.1} s ({:.0} predictions/s), {} deadline misses, cue log {} bytes crc32 {:08x}, peak RSS {early} kB after warm-up -> {peak} kB at the end ({growth:+.2} %)",
            report.ingest.frames_read,
            p.predictions,
            p.predictions as f64 / secs,
            p.deadline_misses,
            d.bytes,
            d.crc.clone().finalize()
        );
        ok &= p.deadline_misses == 0 && growth < 1.0 && p.predictions > 0;
        digests.push((d.bytes, d.crc.finalize()));
    }
    let same = digests[0] == digests[1];
    println!(
        "replay: the two runs' cues are {}",
        if same { "byte-identical" } else { "DIFFERENT" }
    );
    ok && same
}

fn live(minutes: f32, restarts: u32) -> bool {
    let dir = std::env::temp_dir().join(format!("egonav-soak-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let sock = dir.join("camera.sock");
    let _ = std::fs::remove_file(&sock);
    let listener = UnixListener::bind(&sock).expect("bind the feeder's socket");
    let n = (minutes * 60.0 * FPS as f32) as u64;
    let sent = Arc::new(AtomicU64::new(0));
    let sent_f = sent.clone();
    let feeder = std::thread::spawn(move || {
        // Segment boundaries: the feeder dies at each and comes back 1 s later.
        let cuts: Vec<u64> = (1..=u64::from(restarts))
            .map(|i| i * n / (u64::from(restarts) + 1))
            .chain([n])
            .collect();
        let start = Instant::now();
        let mut k = 0;
        for &end in &cuts {
            let Ok((conn, _)) = listener.accept() else {
                return;
            };
            let Ok(mut w) = RecordingWriter::new(conn, &common::header("soak: live feeder")) else {
                return;
            };
            while k < end {
                let f = common::long_walk_frame(k, FPS);
                // Camera rate on the wall clock (the walk's clock keeps running while down).
                let due = Duration::from_micros(f.t_us - 5_000_000);
                if let Some(wait) = due.checked_sub(start.elapsed()) {
                    std::thread::sleep(wait);
                }
                if w.write_frame(&f).is_err() {
                    break;
                }
                k += 1;
                sent_f.fetch_add(1, Ordering::Relaxed);
            }
            drop(w);
            // Killed; restarted a second later (frames of that second are never sent).
            std::thread::sleep(Duration::from_secs(1));
            while k < n
                && common::long_walk_frame(k, FPS).t_us - 5_000_000
                    < start.elapsed().as_micros() as u64
            {
                k += 1;
            }
        }
    });
    let mut cfg = config();
    cfg.input.reconnect_give_up_s = 3.0;
    let source = Source::Socket(sock.clone());
    let reader = RecordingReader::open(source.open().expect("connect")).expect("header");
    let hooks = runtime::Hooks {
        reopen: Some(Box::new(move || source.open())),
        on_stall: None,
    };
    let start = Instant::now();
    let ((report, sink), samples) = sampled(|| {
        let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::default());
        runtime::run_with(
            reader,
            hooks,
            "soak socket".into(),
            &cfg,
            predictor(&cfg),
            JsonLines::new(Vec::new()),
            clock,
            Mode::Live,
        )
    });
    let _ = feeder.join();
    let secs = start.elapsed().as_secs_f64();
    let log = String::from_utf8(sink.into_inner()).unwrap_or_default();
    let fails = log.lines().filter(|l| l.contains("\"FAIL\"")).count();
    let (early, peak) = peaks(&samples);
    let growth = (peak as f64 - early as f64) / early.max(1) as f64 * 100.0;
    let i = &report.ingest;
    let p = &report.predict;
    println!(
        "live: {minutes} min at {FPS} Hz, {restarts} feeder restarts: {} frames sent, {} read, {} dropped, {} disconnects ({:.2} s without the source), {fails} FAIL entries, {} predictions ({:.1}/s), {} deadline misses (arrival->cues p99 {} us), peak RSS {early} kB after warm-up -> {peak} kB ({growth:+.2} %), {secs:.0} s",
        sent.load(Ordering::Relaxed),
        i.frames_read,
        i.dropped,
        i.disconnects,
        i.disconnected_us as f64 / 1e6,
        p.predictions,
        p.predictions as f64 / secs,
        p.deadline_misses,
        p.end_to_end.quantile_us(0.99)
    );
    let _ = std::fs::remove_dir_all(&dir);
    // Each restart is a disconnect, and so is the feeder's end.
    i.disconnects == restarts + 1
        && fails as u32 > restarts
        && growth < 1.0
        && p.deadline_misses == 0
        && resumed_ok(&log, restarts)
}

/// Guidance came back after each restart: a FAIL followed by a directional cue, once per restart.
fn resumed_ok(log: &str, restarts: u32) -> bool {
    let mut after_fail = 0;
    let mut seen_fail = false;
    for l in log.lines() {
        if l.contains("\"FAIL\"") {
            seen_fail = true;
        } else if seen_fail
            && ["\"ON\"", "\"BEAR\"", "\"TURN\"", "\"BACK\""]
                .iter()
                .any(|s| l.contains(s))
        {
            after_fail += 1;
            seen_fail = false;
        }
    }
    after_fail >= restarts
}

fn cpu() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}
