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
//!   by a feeder process (this program, `soak feed ...`) that is killed and
//!   started again RESTARTS times, 1 s down each time. Passes when every
//!   restart is reconnected, FAIL comes each time, guidance resumes, no
//!   prediction misses its budget, and egonav's peak RSS grows by less than
//!   1 % after the first tenth.
//! - `... soak -- live MINUTES RESTARTS FREEZE_EVERY_S`: the same, and every
//!   FREEZE_EVERY_S seconds a helper process (`soak freeze ...`) stops this
//!   whole process (SIGSTOP) for 1.5 or 3 s, alternately, and continues it,
//!   while the feeder goes on writing. Passes, besides the above, when no
//!   direction was shown (emitted or held) from input older than
//!   `[input] max_gap_ms` by the camera's clock, FAIL came at each freeze,
//!   and guidance resumed after each.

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
use egonav::guide::{CueEvent, CueState};
use egonav::model::ModelFile;
use egonav::output::{CueSink, JsonLines};
use egonav::predict::Forecaster;
use egonav::predict::engine::{Engine, Precision, kernels};
use egonav::predict::fallback::Fallback;
use egonav::runtime::{self, Clock, Mode, MonotonicClock, Source};

const FPS: u32 = 30;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize, d: f32| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let ok = match args.first().map(String::as_str) {
        Some("replay") => replay(num(1, 60.0)),
        Some("live") => live(num(1, 10.0), num(2, 3.0) as u32, num(3, 0.0)),
        Some("freeze") if args.len() == 4 => {
            let n = |i: usize| args[i].parse::<u64>().unwrap_or(0);
            freeze(n(1) as i32, n(2), n(3));
            return ExitCode::SUCCESS;
        }
        Some("feed") if args.len() == 5 => {
            let n = |i: usize| args[i].parse::<u64>().unwrap_or(0);
            feed(&args[1], n(2), n(3), n(4));
            return ExitCode::SUCCESS;
        }
        _ => {
            eprintln!(
                "usage: soak replay [MINUTES] | soak live [MINUTES] [RESTARTS] [FREEZE_EVERY_S]"
            );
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
fn predictor(cfg: &Config) -> Forecaster {
    let m = ModelFile::load(Path::new("models/cxa-int8.egm")).expect("models/cxa-int8.egm");
    let e = Engine::new(&m, Precision::Int8, kernels::detect()).expect("engine");
    Forecaster {
        predictor: Box::new(Fallback::new(
            Box::new(e),
            Duration::from_secs_f32(cfg.board.frame_budget_ms / 1000.0),
        )),
        scene: m.scene,
        people: None,
    }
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

/// Resident memory now, kB: all of it, anonymous (heap, stacks) and file-backed
/// (the program's own pages, faulted in the first time a path runs).
fn rss_kb() -> [u64; 3] {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
            .unwrap_or(0)
    };
    [field("VmRSS:"), field("RssAnon:"), field("RssFile:")]
}

/// Samples RSS every 200 ms while `f` runs (about `expect_s` seconds);
/// returns f's value and the samples. Their buffer is sized before `f`
/// starts, so the sampling adds nothing to the memory it measures.
fn sampled<T>(expect_s: f64, f: impl FnOnce() -> T) -> (T, Vec<[u64; 3]>) {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let mut v = Vec::with_capacity((expect_s * 5.0 * 1.5) as usize + 1000);
    v.push(rss_kb());
    let sampler = std::thread::spawn(move || {
        while !s.load(Ordering::Relaxed) {
            if v.len() < v.capacity() {
                v.push(rss_kb());
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        v
    });
    let out = f();
    stop.store(true, Ordering::Relaxed);
    (out, sampler.join().unwrap())
}

/// Peak RSS over the first tenth of the samples and over the whole run, kB,
/// of each of the three figures of `rss_kb`.
fn peaks(samples: &[[u64; 3]]) -> [(u64, u64); 3] {
    let warm = (samples.len() / 10).max(1).min(samples.len());
    let max = |s: &[[u64; 3]], i: usize| s.iter().map(|r| r[i]).max().unwrap_or(0);
    [0, 1, 2].map(|i| (max(&samples[..warm], i), max(samples, i)))
}

/// "peak RSS E kB after warm-up -> P kB (+G %; anonymous +A kB, file-backed +F kB)".
fn rss_line(samples: &[[u64; 3]]) -> (String, f64) {
    let [(early, peak), (a0, a1), (f0, f1)] = peaks(samples);
    let growth = (peak as f64 - early as f64) / early.max(1) as f64 * 100.0;
    let d = |a: u64, b: u64| b as i64 - a as i64;
    (
        format!(
            "peak RSS {early} kB after warm-up -> {peak} kB ({growth:+.2} %; anonymous {:+} kB, file-backed {:+} kB)",
            d(a0, a1),
            d(f0, f1)
        ),
        growth,
    )
}

fn replay(minutes: f32) -> bool {
    let cfg = config();
    let mut digests = Vec::new();
    let mut ok = true;
    for run in 1..=2 {
        let start = Instant::now();
        let ((report, sink), samples) = sampled(minutes as f64 * 60.0, || {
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
        let (rss, growth) = rss_line(&samples);
        let p = &report.predict;
        println!(
            "replay run {run}: {minutes} min walk, {} frames, {} predictions in {secs:.1} s ({:.0} predictions/s), {} deadline misses, cue log {} bytes crc32 {:08x}, {rss}",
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

/// The feeder process: binds `sock`, waits for egonav, and sends the walk
/// at camera rate from frame `from` to `to`, timed from `epoch_us` (the
/// walk's start on the realtime clock, so a restarted feeder goes on where
/// the camera would be).
fn feed(sock: &str, epoch_us: u64, from: u64, to: u64) {
    let _ = std::fs::remove_file(sock);
    let listener = UnixListener::bind(sock).expect("bind the feeder's socket");
    let Ok((conn, _)) = listener.accept() else {
        return;
    };
    let Ok(mut w) = RecordingWriter::new(conn, &common::header("soak: live feeder")) else {
        return;
    };
    let now_us = || {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as u64)
    };
    let mut k = from;
    // The frames of the time it was down are never sent.
    while k < to && common::long_walk_frame(k, FPS).t_us - 5_000_000 + epoch_us < now_us() {
        k += 1;
    }
    while k < to {
        let f = common::long_walk_frame(k, FPS);
        let due = epoch_us + f.t_us - 5_000_000;
        let now = now_us();
        if due > now {
            std::thread::sleep(Duration::from_micros(due - now));
        }
        if w.write_frame(&f).is_err() {
            return;
        }
        k += 1;
    }
    // Then it waits to be killed, like a camera stack that is still up.
    std::thread::sleep(Duration::from_secs(3600));
}

/// How long the `k`th freeze stops the process, ms.
fn freeze_ms(k: u64) -> u64 {
    if k.is_multiple_of(2) { 1500 } else { 3000 }
}

/// The freezer process: every `every_s` seconds stops `pid` (SIGSTOP) for
/// `freeze_ms`, then continues it (SIGCONT), `count` times.
fn freeze(pid: i32, every_s: u64, count: u64) {
    for k in 0..count {
        std::thread::sleep(Duration::from_secs(every_s));
        // SAFETY: signals to the soak process that started this one.
        if unsafe { libc::kill(pid, libc::SIGSTOP) } != 0 {
            return;
        }
        std::thread::sleep(Duration::from_millis(freeze_ms(k)));
        unsafe { libc::kill(pid, libc::SIGCONT) };
    }
}

fn wall_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

fn live(minutes: f32, restarts: u32, freeze_every_s: f32) -> bool {
    let dir = std::env::temp_dir().join(format!("egonav-soak-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let sock = dir.join("camera.sock");
    let n = (minutes * 60.0 * FPS as f32) as u64;
    let epoch_us = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
        + 300_000;
    let me = std::env::current_exe().expect("this program");
    let feeder_sock = sock.clone();
    let spawn = move |from: u64, to: u64| {
        let sock = &feeder_sock;
        std::process::Command::new(&me)
            .args([
                "feed",
                sock.to_str().unwrap(),
                &epoch_us.to_string(),
                &from.to_string(),
                &to.to_string(),
            ])
            .spawn()
            .expect("start the feeder")
    };
    let sent = Arc::new(AtomicU64::new(0));
    let sent_f = sent.clone();
    let feeder = {
        let sock = sock.clone();
        std::thread::spawn(move || {
            // The feeder is killed at each cut and started again 1 s later.
            let cuts: Vec<u64> = (0..=u64::from(restarts) + 1)
                .map(|i| i * n / (u64::from(restarts) + 1))
                .collect();
            for seg in cuts.windows(2) {
                let mut child = spawn(seg[0], seg[1]);
                let end = Duration::from_micros(epoch_us + seg[1] * 1_000_000 / u64::from(FPS));
                loop {
                    let now = std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .unwrap_or_default();
                    if now >= end {
                        break;
                    }
                    std::thread::sleep((end - now).min(Duration::from_millis(100)));
                }
                let _ = child.kill();
                let _ = child.wait();
                sent_f.fetch_add(seg[1] - seg[0], Ordering::Relaxed);
                let _ = std::fs::remove_file(&sock);
                std::thread::sleep(Duration::from_secs(1));
            }
        })
    };
    // The first feeder binds the socket: wait for it.
    while !sock.exists() {
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut cfg = config();
    cfg.input.reconnect_give_up_s = 3.0;
    let freezes = if freeze_every_s >= 1.0 {
        ((minutes * 60.0 - 10.0) / freeze_every_s).max(0.0) as u64
    } else {
        0
    };
    let freezer = (freezes > 0).then(|| {
        std::process::Command::new(std::env::current_exe().expect("this program"))
            .args([
                "freeze",
                &std::process::id().to_string(),
                &(freeze_every_s as u64).to_string(),
                &freezes.to_string(),
            ])
            .spawn()
            .expect("start the freezer")
    });
    let sink = Transitions {
        epoch_us,
        max_gap_us: u64::from(cfg.input.max_gap_ms) * 1000,
        ..Transitions::default()
    };
    let source = Source::Socket(sock.clone());
    let reader = RecordingReader::open(source.open().expect("connect")).expect("header");
    let hooks = runtime::Hooks {
        reopen: Some(Box::new(move || source.open())),
        on_stall: None,
        goals: None,
        notify: None,
        controls: None,
    };
    let start = Instant::now();
    let ((report, sink), samples) = sampled(minutes as f64 * 60.0 + 30.0, || {
        let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::default());
        runtime::run_with(
            reader,
            hooks,
            "soak socket".into(),
            &cfg,
            predictor(&cfg),
            sink,
            clock,
            Mode::Live,
        )
    });
    let _ = feeder.join();
    if let Some(mut f) = freezer {
        let _ = f.kill();
        let _ = f.wait();
    }
    let secs = start.elapsed().as_secs_f64();
    let (fails, back) = (sink.fails, sink.back);
    let (stale, oldest) = (sink.stale, sink.oldest_us);
    let (rss, growth) = rss_line(&samples);
    let i = &report.ingest;
    let p = &report.predict;
    println!(
        "live: {minutes} min at {FPS} Hz, {restarts} feeder restarts: {} frames sent, {} read, {} dropped, {} disconnects ({:.2} s without the source), {fails} FAIL entries, {} predictions ({:.1}/s), {} deadline misses (arrival->cues p99 {} us), {rss}, {secs:.0} s",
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
    println!(
        "live: {freezes} freezes (SIGSTOP 1.5/3 s every {freeze_every_s} s): {stale} directions shown from input older than {} ms (oldest input behind a direction {:.0} ms), {} stale frames not used, {} directions turned into FAIL",
        cfg.input.max_gap_ms,
        oldest as f64 / 1e3,
        p.stale_frames,
        p.stale_directions
    );
    let _ = std::fs::remove_dir_all(&dir);
    // Each restart is a disconnect, and so is the feeder's end.
    // A prediction under way when the process is stopped misses its
    // deadline, however the runtime is built: at most one per freeze.
    i.disconnects == restarts + 1
        && fails > restarts + freezes as u32
        && growth < 1.0
        && p.deadline_misses <= freezes
        && back >= restarts + freezes as u32
        && stale == 0
}

/// Counts FAIL entries, and FAILs followed by a directional cue (guidance
/// came back), keeping nothing: a log kept in memory would grow the RSS
/// being measured.
/// Also judges every direction emitted or held by the age of the newest
/// input frame, by the feeder's schedule (`epoch_us`, the camera's clock).
#[derive(Default)]
struct Transitions {
    fails: u32,
    back: u32,
    failed: bool,
    epoch_us: u64,
    max_gap_us: u64,
    /// Frame clock of the newest frame the pipeline used.
    newest_t: Option<u64>,
    /// Directions shown from input older than `max_gap_us`.
    stale: u32,
    /// The oldest input a direction was shown from, µs.
    oldest_us: u64,
}

impl Transitions {
    fn judge(&mut self) {
        if let Some(t) = self.newest_t {
            let age = wall_us().saturating_sub(self.epoch_us + t - 5_000_000);
            self.oldest_us = self.oldest_us.max(age);
            if age > self.max_gap_us {
                self.stale += 1;
            }
        }
    }
}

impl CueSink for Transitions {
    fn on_frame(&mut self, frame: &egonav::frame::Frame) {
        self.newest_t = Some(frame.t_us);
    }
    fn advance(&mut self, _now: u64, guide: &egonav::guide::Guide) -> std::io::Result<()> {
        if guide.state().is_directional() {
            self.judge();
        }
        Ok(())
    }
    fn emit(&mut self, ev: &CueEvent) -> std::io::Result<()> {
        if ev.state.is_directional() {
            self.judge();
        }
        if ev.state == CueState::Fail {
            self.fails += 1;
            self.failed = true;
        } else if self.failed && ev.state.is_directional() {
            self.back += 1;
            self.failed = false;
        }
        Ok(())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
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
