//! Faults on the live path and in replay that once left a stale direction on
//! or silenced the outputs: rejected frames at camera rate, clock resets,
//! one absurd timestamp, a socket that closes or refuses, a failing output,
//! missing helper programs, model paths that are not files, and a run that
//! makes no prediction without saying why.

mod common;

use std::io::{self, Cursor, Write};

use std::os::unix::net::UnixListener;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use egonav::config::Config;
use egonav::frame::codec::{RecordingReader, RecordingWriter};
use egonav::frame::{Camera, Frame};
use egonav::output::{HapticRenderer, MotorOut};
use egonav::output::{JsonLines, Outputs};
use egonav::predict::cv::ConstantVelocity;
use egonav::runtime::{self, Clock, Mode, MonotonicClock, Source, VirtualClock};
use egonav::sim::scripted::{self, Script};

fn config() -> Config {
    Config::load(Path::new("firmware-config/default.toml")).unwrap()
}

/// A cue event as the JSON log has it.
#[derive(Debug)]
struct Ev {
    t_us: u64,
    state: String,
}

fn events(log: &[u8]) -> Vec<Ev> {
    String::from_utf8_lossy(log)
        .lines()
        .map(|l| {
            let t: f64 = l
                .split("\"t\":")
                .nth(1)
                .unwrap()
                .split(',')
                .next()
                .unwrap()
                .parse()
                .unwrap();
            let state = l
                .split("\"state\":\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap()
                .to_string();
            Ev {
                t_us: (t * 1e6).round() as u64,
                state,
            }
        })
        .collect()
}

fn directional(s: &str) -> bool {
    matches!(s, "ON" | "BEAR" | "TURN" | "BACK")
}

fn corridor() -> Vec<Frame> {
    scripted::frames(Script::Corridor, &Camera::default())
}

fn encode(frames: &[Frame]) -> Vec<u8> {
    let cam = Camera::default();
    let mut w =
        RecordingWriter::new(Vec::new(), &scripted::header(Script::Corridor, &cam)).unwrap();
    for f in frames {
        w.write_frame(f).unwrap();
    }
    w.finish().unwrap()
}

fn replay(frames: &[Frame]) -> (runtime::Report, Vec<Ev>) {
    let reader = RecordingReader::open(Cursor::new(encode(frames))).unwrap();
    let clock: Arc<dyn Clock> = Arc::new(VirtualClock::default());
    let (report, sink) = runtime::run(
        reader,
        "mem".into(),
        &config(),
        Box::new(ConstantVelocity),
        JsonLines::new(Vec::new()),
        clock,
        Mode::Replay,
    );
    (report, events(&sink.into_inner()))
}

/// Good frames (paced at twice real time), then a stream of frames with a
/// NaN position at `hz` in real time for 1.6 s, then the socket closes.
fn rejected_stream_raises_fail_on_time(hz: u64) {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("camera.sock");
    let listener = UnixListener::bind(&sock).unwrap();
    let good: Vec<Frame> = corridor().into_iter().take(60).collect();
    let last_good = good.last().unwrap().t_us;
    let feeder = std::thread::spawn(move || {
        let (conn, _) = listener.accept().unwrap();
        let cam = Camera::default();
        let mut w = RecordingWriter::new(conn, &scripted::header(Script::Corridor, &cam)).unwrap();
        for f in &good {
            w.write_frame(f).unwrap();
            w.flush().unwrap();
            std::thread::sleep(Duration::from_micros(1_000_000 / scripted::FPS / 2));
        }
        let mut bad = good.last().unwrap().clone();
        for k in 1..=(hz * 16 / 10) {
            bad.t_us = last_good + k * 1_000_000 / hz;
            bad.pose.position[0] = f32::NAN;
            w.write_frame(&bad).unwrap();
            w.flush().unwrap();
            std::thread::sleep(Duration::from_micros(1_000_000 / hz));
        }
    });
    let reader = RecordingReader::open(Source::Socket(sock).open().unwrap()).unwrap();
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::default());
    let (report, sink) = runtime::run(
        reader,
        "socket".into(),
        &config(),
        Box::new(ConstantVelocity),
        JsonLines::new(Vec::new()),
        clock,
        Mode::Live,
    );
    feeder.join().unwrap();
    let evs = events(&sink.into_inner());
    assert!(
        report.ingest.rejected >= hz,
        "{} rejected",
        report.ingest.rejected
    );
    assert!(
        evs.iter()
            .any(|e| directional(&e.state) && e.t_us <= last_good),
        "guidance never started: {evs:?}"
    );
    let fail = evs
        .iter()
        .find(|e| e.state == "FAIL" && e.t_us > last_good - 500_000)
        .unwrap_or_else(|| panic!("no FAIL under {hz} Hz of rejected frames: {evs:?}"));
    // FAIL comes fail_after_s (1 s) after the last accepted frame or the
    // last prediction (at most one 0.5 s tick before it).
    assert!(
        fail.t_us <= last_good + 1_000_000 && fail.t_us + 500_000 >= last_good + 1_000_000,
        "FAIL at {} µs, last accepted frame at {last_good} µs",
        fail.t_us
    );
    let stale: Vec<_> = evs
        .iter()
        .filter(|e| e.t_us > fail.t_us && directional(&e.state))
        .collect();
    assert!(stale.is_empty(), "directional cues after FAIL: {stale:?}");
}

#[test]
fn rejected_frames_at_30_hz_raise_fail_one_second_after_the_last_accepted_frame() {
    rejected_stream_raises_fail_on_time(30);
}

#[test]
fn rejected_frames_at_60_hz_raise_fail_one_second_after_the_last_accepted_frame() {
    rejected_stream_raises_fail_on_time(60);
}

#[test]
fn rejected_frames_at_120_hz_raise_fail_one_second_after_the_last_accepted_frame() {
    rejected_stream_raises_fail_on_time(120);
}

#[test]
fn rejected_frames_move_the_recorded_clock_in_replay() {
    let mut frames = corridor();
    // 2 s of NaN positions from 6 s on.
    for f in frames
        .iter_mut()
        .filter(|f| (6_000_000..8_000_000).contains(&f.t_us))
    {
        f.pose.position[2] = f32::NAN;
    }
    let (report, evs) = replay(&frames);
    assert_eq!(report.ingest.rejected, 30);
    let fail = evs
        .iter()
        .find(|e| e.state == "FAIL" && e.t_us > 6_000_000)
        .unwrap_or_else(|| panic!("no FAIL during 2 s of rejected frames: {evs:?}"));
    assert!(fail.t_us <= 7_000_000, "FAIL at {} µs", fail.t_us);
    assert!(
        evs.iter()
            .any(|e| directional(&e.state) && e.t_us > 8_000_000),
        "guidance did not resume: {evs:?}"
    );
}

#[test]
fn a_camera_clock_reset_fails_then_resumes_on_the_new_timeline() {
    let mut frames = corridor();
    // From 8 s on, the camera clock starts again at 0.
    let at = frames.iter().position(|f| f.t_us >= 8_000_000).unwrap();
    let base = frames[at].t_us;
    for f in &mut frames[at..] {
        f.t_us -= base;
    }
    let (report, evs) = replay(&frames);
    assert_eq!(report.ingest.clock_resets, 1, "{report}");
    // The frames before the reset is confirmed are rejected, no more.
    assert_eq!(report.ingest.rejected, 2, "{report}");
    assert!(
        evs.iter()
            .any(|e| directional(&e.state) && e.t_us < 8_000_000),
        "{evs:?}"
    );
    let fail = evs
        .iter()
        .find(|e| e.t_us >= 8_000_000)
        .expect("an event after the reset");
    assert_eq!(fail.state, "FAIL", "{evs:?}");
    assert!(
        evs.iter()
            .any(|e| directional(&e.state) && e.t_us > fail.t_us),
        "guidance did not resume after the reset: {evs:?}"
    );
    // Time never runs backwards in the log.
    assert!(evs.windows(2).all(|w| w[0].t_us <= w[1].t_us), "{evs:?}");
}

#[test]
fn one_absurd_timestamp_is_rejected_without_becoming_the_reference() {
    let mut frames = corridor();
    frames[100].t_us = u64::MAX;
    let (report, evs) = replay(&frames);
    assert_eq!(report.ingest.rejected, 1, "{report}");
    assert_eq!(report.ingest.clock_resets, 0);
    assert_eq!(report.ingest.accepted, frames.len() as u64 - 1);
    let (clean, clean_evs) = replay(&corridor());
    assert!(report.predict.predictions + 1 >= clean.predict.predictions);
    let fails = |evs: &[Ev]| evs.iter().filter(|e| e.state == "FAIL").count();
    assert_eq!(fails(&evs), fails(&clean_evs), "{evs:?}");
}

/// A writer that fails every write (like `/dev/full`).
struct Full;
impl Write for Full {
    fn write(&mut self, _: &[u8]) -> io::Result<usize> {
        Err(io::Error::new(
            io::ErrorKind::StorageFull,
            "no space left on device",
        ))
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// Motor levels as they were set: (time, levels).
type Levels = Vec<(u64, Vec<f32>)>;
#[derive(Clone, Default)]
struct Motors(Arc<Mutex<Levels>>);
impl MotorOut for Motors {
    fn set(&mut self, t_us: u64, levels: &[f32]) -> io::Result<()> {
        self.0.lock().unwrap().push((t_us, levels.to_vec()));
        Ok(())
    }
}

#[test]
fn a_failing_cue_log_silences_no_other_output() {
    let cfg = config();
    let motors = Motors::default();
    let outs = Outputs::new()
        .with_events(JsonLines::new(Full))
        .with_haptic(
            HapticRenderer::new(cfg.output.haptic.as_ref().unwrap()),
            motors.clone(),
        );
    let reader = RecordingReader::open(Cursor::new(encode(&corridor()))).unwrap();
    let clock: Arc<dyn Clock> = Arc::new(VirtualClock::default());
    let (report, outs) = runtime::run(
        reader,
        "mem".into(),
        &cfg,
        Box::new(ConstantVelocity),
        outs,
        clock,
        Mode::Replay,
    );
    let err = report
        .sink_error
        .as_ref()
        .expect("the failed log is reported");
    assert!(err.to_string().contains("cue log"), "{err}");
    let summary = outs.summary();
    assert_eq!(summary.failed.len(), 1, "{:?}", summary.failed);
    // Every state entry still reached the outputs, and the motors played to the end.
    assert!(summary.entries.iter().sum::<u32>() > 3);
    let set = motors.0.lock().unwrap();
    let last = set.last().expect("the motors were driven").0;
    assert!(last > 15_000_000, "motors stopped at {last} µs");
}

#[test]
fn a_closed_socket_raises_fail_and_the_run_reconnects() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("camera.sock");
    let listener = UnixListener::bind(&sock).unwrap();
    let frames = corridor();
    let (first, second): (Vec<Frame>, Vec<Frame>) =
        frames.into_iter().partition(|f| f.t_us < 6_000_000);
    let first_end = first.last().unwrap().t_us;
    let feeder = std::thread::spawn(move || {
        let cam = Camera::default();
        for (part, pause) in [(first, 600), (second, 0)] {
            let (conn, _) = listener.accept().unwrap();
            let mut w =
                RecordingWriter::new(conn, &scripted::header(Script::Corridor, &cam)).unwrap();
            for f in &part {
                w.write_frame(f).unwrap();
                w.flush().unwrap();
                std::thread::sleep(Duration::from_micros(1_000_000 / scripted::FPS / 2));
            }
            drop(w);
            // Down for a while: the camera stack restarting.
            std::thread::sleep(Duration::from_millis(pause));
        }
    });
    let mut cfg = config();
    cfg.input.reconnect_give_up_s = 1.0;
    let source = Source::Socket(sock.clone());
    let reader = RecordingReader::open(source.open().unwrap()).unwrap();
    let reopen = Box::new(move || source.open());
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::default());
    let hooks = runtime::Hooks {
        reopen: Some(reopen),
        on_stall: None,
        goals: None,
        notify: None,
        controls: None,
    };
    let (report, sink) = runtime::run_with(
        reader,
        hooks,
        "socket".into(),
        &cfg,
        Box::new(ConstantVelocity),
        JsonLines::new(Vec::new()),
        clock,
        Mode::Live,
    );
    feeder.join().unwrap();
    let evs = events(&sink.into_inner());
    assert_eq!(report.ingest.disconnects, 2, "{report}");
    assert!(report.ingest.gave_up);
    assert!(report.ingest.disconnected_us >= 600_000, "{report}");
    let fail = evs
        .iter()
        .find(|e| e.state == "FAIL" && e.t_us > first_end - 500_000)
        .unwrap_or_else(|| panic!("no FAIL after the socket closed: {evs:?}"));
    assert!(
        fail.t_us <= first_end + 1_000_000,
        "FAIL at {} µs",
        fail.t_us
    );
    assert!(
        evs.iter()
            .any(|e| directional(&e.state) && e.t_us > fail.t_us),
        "guidance did not resume after reconnecting: {evs:?}"
    );
    assert!(report.predict.frames > 200, "{report}");
}

fn egonav(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_egonav"));
    c.args(args);
    c
}

#[test]
fn a_socket_that_refuses_at_start_is_retried_until_the_camera_comes() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("camera.sock");
    // A stale socket file: nothing listens yet.
    drop(UnixListener::bind(&sock).unwrap());
    let cfg = dir.path().join("cfg.toml");
    let text = std::fs::read_to_string("firmware-config/default.toml")
        .unwrap()
        .replace(
            "path = \"../models/cxa-int8.egm\"",
            &format!(
                "path = \"{}/models/cxa-int8.egm\"",
                env!("CARGO_MANIFEST_DIR")
            ),
        )
        .replace(
            "quaternion_tolerance = 0.01",
            "quaternion_tolerance = 0.01\nreconnect_give_up_s = 0.5",
        );
    std::fs::write(&cfg, text).unwrap();
    let child = egonav(&[
        "run",
        "--input",
        sock.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ])
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    std::thread::sleep(Duration::from_millis(400));
    std::fs::remove_file(&sock).unwrap();
    let listener = UnixListener::bind(&sock).unwrap();
    let (conn, _) = listener.accept().unwrap();
    let cam = Camera::default();
    let mut w = RecordingWriter::new(conn, &scripted::header(Script::Corridor, &cam)).unwrap();
    for f in corridor().iter().take(90) {
        w.write_frame(f).unwrap();
        w.flush().unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    drop(w);
    drop(listener);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cannot connect"), "{err}");
    assert!(err.contains("source lost 1 time"), "{err}");
    assert!(err.contains("did not come back"), "{err}");
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        events(&out.stdout).iter().any(|e| directional(&e.state)),
        "{err}"
    );
}

#[test]
fn quantize_refuses_to_overwrite_its_input_and_writes_whole_files() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("m.egm");
    std::fs::copy("models/cxa-f32.egm", &m).unwrap();
    let before = std::fs::read(&m).unwrap();
    let o = egonav(&["quantize", m.to_str().unwrap(), m.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("must not be the input"));
    assert_eq!(std::fs::read(&m).unwrap(), before, "the input changed");
    // An output that cannot be written leaves no partial file behind.
    let blocked = dir.path().join("out.egm");
    std::fs::create_dir(&blocked).unwrap();
    let o = egonav(&["quantize", m.to_str().unwrap(), blocked.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), 2, "temporary files left: {left:?}");
}

#[test]
fn atomic_write_keeps_the_old_file_when_the_new_one_cannot_be_written() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("f");
    egonav::file::write_atomic(&p, b"old").unwrap();
    // A directory where the temporary file would go makes the write fail.
    std::fs::create_dir(dir.path().join(format!(".f.{}.tmp", std::process::id()))).unwrap();
    assert!(egonav::file::write_atomic(&p, b"new").is_err());
    assert_eq!(std::fs::read(&p).unwrap(), b"old");
}

#[test]
fn model_paths_that_are_not_regular_files_are_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("model.fifo");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let (tx, rx) = std::sync::mpsc::channel();
    for p in [fifo.clone(), "/dev/zero".into()] {
        let tx = tx.clone();
        std::thread::spawn(move || {
            let r = egonav::model::ModelFile::load(&p)
                .map(|_| ())
                .map_err(|e| e.to_string());
            tx.send((p, r)).unwrap();
        });
    }
    for _ in 0..2 {
        let (p, r) = rx
            .recv_timeout(Duration::from_secs(10))
            .expect("a model load hung");
        let e = r.expect_err("loaded a model from a non-file");
        assert!(e.contains("not a regular file"), "{}: {e}", p.display());
    }
}

fn config_with(dir: &Path, extra: &str) -> std::path::PathBuf {
    let cfg = dir.join("cfg.toml");
    let text = std::fs::read_to_string("firmware-config/default.toml")
        .unwrap()
        .replace(
            "path = \"../models/cxa-int8.egm\"",
            &format!(
                "path = \"{}/models/cxa-int8.egm\"",
                env!("CARGO_MANIFEST_DIR")
            ),
        )
        + extra;
    std::fs::write(&cfg, text).unwrap();
    cfg
}

#[test]
fn a_missing_tts_or_player_is_one_warning_and_the_other_outputs_run() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(config_with(dir.path(), ""))
        .unwrap()
        .replace(
            "[output.speech]\n",
            "[output.speech]\ncommand = \"no-such-tts-egonav\"\n",
        )
        + "\n[output.audio]\nsample_rate = 16000\nvolume = 0.7\nplayer = [\"no-such-player-egonav\", \"-q\"]\n";
    let cfg = dir.path().join("missing.toml");
    std::fs::write(&cfg, text).unwrap();
    let mut child = egonav(&["run", "--input", "-", "--config", cfg.to_str().unwrap()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Paced, so the newest-wins policy keeps the frames.
    let cam = Camera::default();
    let mut w = RecordingWriter::new(
        child.stdin.take().unwrap(),
        &scripted::header(Script::Corridor, &cam),
    )
    .unwrap();
    for f in &corridor() {
        w.write_frame(f).unwrap();
        w.flush().unwrap();
        std::thread::sleep(Duration::from_millis(8));
    }
    drop(w);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let warn: Vec<_> = err
        .lines()
        .filter(|l| l.contains("not found; running without"))
        .collect();
    assert_eq!(warn.len(), 2, "{err}");
    assert!(
        warn.iter().any(|l| l.contains("no-such-tts-egonav")),
        "{err}"
    );
    assert!(
        warn.iter().any(|l| l.contains("no-such-player-egonav")),
        "{err}"
    );
    assert!(err.contains("output off: speech"), "{err}");
    assert!(err.contains("output off: audio"), "{err}");
    assert!(
        !err.contains(" phrases):"),
        "phrases listed as spoken: {err}"
    );
    assert!(
        events(&out.stdout).iter().any(|e| directional(&e.state)),
        "{err}"
    );
}

#[test]
fn a_run_without_predictions_says_why() {
    // A tracker that relocalises on every frame: each pose 10 m from the last.
    let mut frames = corridor();
    for (k, f) in frames.iter_mut().enumerate() {
        f.pose.position[0] += 10.0 * (k % 2) as f32;
    }
    let (report, _) = replay(&frames);
    assert_eq!(report.predict.predictions, 0);
    let text = report.to_string();
    assert!(text.contains("no prediction made:"), "{text}");
    assert!(text.contains("pose jump"), "{text}");
}

#[test]
fn a_stalled_predict_stage_is_caught_by_the_watchdog_and_turned_into_fail() {
    let frames: Vec<Frame> = corridor().into_iter().take(105).collect();
    let t0 = frames[0].t_us;
    let reader = RecordingReader::open(Cursor::new(encode(&frames))).unwrap();
    // One prediction, at about 4 s, takes 150 ms: past the 33 ms frame budget.
    let faults = egonav::runtime::faults::Faults::parse("overrun@4+0.45:150").unwrap();
    let predictor = faults.wrap_predictor(Box::new(ConstantVelocity), t0);
    let stalls = Arc::new(Mutex::new(Vec::new()));
    let seen = stalls.clone();
    let hooks = runtime::Hooks {
        reopen: None,
        on_stall: Some(Box::new(move |stage, busy| {
            seen.lock().unwrap().push((stage, busy))
        })),
        goals: None,
        notify: None,
        controls: None,
    };
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::default());
    let (report, sink) = runtime::run_with(
        reader,
        hooks,
        "mem".into(),
        &config(),
        predictor,
        JsonLines::new(Vec::new()),
        clock,
        Mode::RealtimeReplay,
    );
    let evs = events(&sink.into_inner());
    let stalls = stalls.lock().unwrap();
    assert_eq!(report.stalls[1], 1, "{report}");
    assert_eq!(stalls.len(), 1);
    assert_eq!(stalls[0].0, "predict");
    assert!(stalls[0].1 > Duration::from_millis(33));
    let fail = evs
        .iter()
        .find(|e| e.state == "FAIL" && e.t_us > t0 + 3_000_000)
        .unwrap_or_else(|| panic!("no FAIL after the stall: {evs:?}"));
    assert!(fail.t_us < t0 + 4_700_000, "FAIL at {} µs", fail.t_us - t0);
    // Held for fail_recover_s (1 s) of good input, then guidance resumes.
    assert!(
        !evs.iter()
            .any(|e| directional(&e.state) && e.t_us > fail.t_us && e.t_us < fail.t_us + 1_000_000),
        "{evs:?}"
    );
    assert!(
        evs.iter()
            .any(|e| directional(&e.state) && e.t_us > fail.t_us),
        "{evs:?}"
    );
}

/// The default profile with the shipped model's path made absolute and
/// `[input]` lines added (`key = value`, newline separated).
fn live_config(dir: &Path, input: &str) -> std::path::PathBuf {
    let cfg = dir.join("cfg.toml");
    let text = std::fs::read_to_string("firmware-config/default.toml")
        .unwrap()
        .replace(
            "path = \"../models/cxa-int8.egm\"",
            &format!(
                "path = \"{}/models/cxa-int8.egm\"",
                env!("CARGO_MANIFEST_DIR")
            ),
        )
        .replace(
            "quaternion_tolerance = 0.01",
            &format!("quaternion_tolerance = 0.01\n{input}"),
        );
    std::fs::write(&cfg, text).unwrap();
    cfg
}

#[test]
fn a_stopped_process_drains_its_backlog_fail_first_then_recovers() {
    // egonav live on a socket fed at 30 Hz; stopped (SIGSTOP) for 3 s at 6 s
    // while the camera goes on writing, then continued.
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("camera.sock");
    let listener = UnixListener::bind(&sock).unwrap();
    let cfg = live_config(dir.path(), "reconnect_give_up_s = 0.5");
    let child = egonav(&[
        "run",
        "--input",
        sock.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ])
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let pid = child.id() as i32;
    let (conn, _) = listener.accept().unwrap();
    let mut w = RecordingWriter::new(conn, &common::header("freeze")).unwrap();
    let fps = 30u32;
    let (stop_k, n) = (6 * fps as u64, 14 * fps as u64);
    let t_of = |k: u64| common::long_walk_frame(k, fps).t_us;
    let start = std::time::Instant::now();
    // The camera's clock when the continue is sent, as measured: on a loaded
    // machine the thread that sends it wakes late.
    let mut continuer = None;
    for k in 0..n {
        let due = Duration::from_micros(t_of(k) - t_of(0));
        if let Some(wait) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
        if k == stop_k {
            // Stopped before frame `stop_k` is written: every frame from it
            // on is captured while egonav is stopped.
            // SAFETY: a signal to our own child, by its pid.
            unsafe { libc::kill(pid, libc::SIGSTOP) };
            continuer = Some(std::thread::spawn(move || {
                std::thread::sleep(Duration::from_secs(3));
                let at = start.elapsed();
                // SAFETY: as above.
                unsafe { libc::kill(pid, libc::SIGCONT) };
                at
            }));
        }
        // A full socket buffer blocks the camera while egonav is stopped;
        // the frames it then writes late are older still.
        if w.write_frame(&common::long_walk_frame(k, fps)).is_err() {
            break;
        }
        let _ = w.flush();
    }
    let cont_at = continuer.unwrap().join().unwrap();
    drop(w);
    drop(listener);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let evs = events(&out.stdout);
    let (t_stop, t_cont) = (t_of(stop_k), t_of(0) + cont_at.as_micros() as u64);
    // Input captured between the stop and half a second (max_gap_ms) before
    // the continue was read after the continue: no direction may come from it.
    let stale: Vec<&Ev> = evs
        .iter()
        .filter(|e| directional(&e.state) && e.t_us > t_stop + 100_000 && e.t_us < t_cont - 500_000)
        .collect();
    assert!(
        stale.is_empty(),
        "directions from stale input {stale:?}: {evs:?}\n{err}"
    );
    let after: Vec<&Ev> = evs.iter().filter(|e| e.t_us > t_stop + 100_000).collect();
    // A direction held (no event) while stale frames were taken as fresh
    // shows in the FAIL's time: timed out 1 s after the newest frame used,
    // it falls between the stop + 1.1 s and the continue only when a frame
    // captured during the stop was used (the unused backlog gives FAIL 1 s
    // after the last frame before the stop, or at the continue).
    let fail = after
        .iter()
        .find(|e| e.state == "FAIL")
        .expect("a FAIL after the stop");
    assert!(
        !(fail.t_us > t_stop + 1_100_000 && fail.t_us < t_cont - 500_000),
        "FAIL at +{:.2} s: frames captured during the stop were used: {evs:?}\n{err}",
        (fail.t_us - t_stop) as f64 / 1e6
    );
    assert_eq!(
        after.first().map(|e| e.state.as_str()),
        Some("FAIL"),
        "{evs:?}\n{err}"
    );
    assert!(
        after
            .iter()
            .any(|e| directional(&e.state) && e.t_us > t_cont),
        "guidance did not recover: {evs:?}\n{err}"
    );
    assert!(err.contains("input older than [input] max_gap_ms"), "{err}");
    let back = after
        .iter()
        .find(|e| directional(&e.state) && e.t_us > t_cont)
        .map_or(0, |e| e.t_us - t_cont);
    let line = err
        .lines()
        .find(|l| l.contains("input older than"))
        .unwrap_or("");
    let around: Vec<String> = evs
        .iter()
        .filter(|e| e.t_us + 1_000_000 > t_stop && e.t_us < t_cont + 3_000_000)
        .map(|e| format!("{} {:+.2}", e.state, (e.t_us as f64 - t_stop as f64) / 1e6))
        .collect();
    eprintln!("events around the stop (s from it): {around:?}");
    eprintln!(
        "freeze 3 s at 6 s: first event after the stop {} at +{:.2} s; guidance back {:.2} s after the continue;{line}",
        after[0].state,
        (after[0].t_us - t_stop) as f64 / 1e6,
        back as f64 / 1e6
    );
}

/// The corridor walk at `fps`, replayed with `cfg`: the person STOPs (times).
fn person_stops(fps: u64, cfg: &Config) -> Vec<u64> {
    let cam = Camera::default();
    let frames = scripted::frames_at(Script::Corridor, &cam, fps);
    let mut w =
        RecordingWriter::new(Vec::new(), &scripted::header(Script::Corridor, &cam)).unwrap();
    for f in &frames {
        w.write_frame(f).unwrap();
    }
    let reader = RecordingReader::open(Cursor::new(w.finish().unwrap())).unwrap();
    let clock: Arc<dyn Clock> = Arc::new(VirtualClock::default());
    let (_, sink) = runtime::run(
        reader,
        "mem".into(),
        cfg,
        Box::new(ConstantVelocity),
        JsonLines::new(Vec::new()),
        clock,
        Mode::Replay,
    );
    let log = sink.into_inner();
    String::from_utf8_lossy(&log)
        .lines()
        .zip(events(&log))
        .filter(|(l, e)| e.state == "STOP" && l.contains("person approaching"))
        .map(|(_, e)| e.t_us)
        .collect()
}

#[test]
fn a_person_on_a_collision_course_is_stopped_for_at_any_camera_rate() {
    let cfg = config();
    let at30 = person_stops(30, &cfg);
    assert!(!at30.is_empty(), "no STOP at 30 Hz");
    for fps in [15, 60, 120, 240] {
        let stops = person_stops(fps, &cfg);
        assert_eq!(
            stops.len(),
            at30.len(),
            "{fps} Hz: {stops:?} vs {at30:?} at 30 Hz"
        );
        eprintln!("{fps} Hz: person STOPs at {stops:?} µs (30 Hz: {at30:?})");
        for (a, b) in stops.iter().zip(&at30) {
            // Within about a frame interval of the 30 Hz walk's (15 Hz frames are 67 ms apart).
            assert!(
                a.abs_diff(*b) <= 100_000,
                "{fps} Hz: STOP at {a} vs {b} at 30 Hz"
            );
        }
    }
}

#[test]
fn the_longest_looming_window_the_checker_accepts_is_filled() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cfg.toml");
    let text = std::fs::read_to_string("firmware-config/default.toml").unwrap();
    let with = |cues: &str, input: &str| {
        let t = text.replace("[cues]", &format!("[cues]\n{cues}")).replace(
            "quaternion_tolerance = 0.01",
            &format!("quaternion_tolerance = 0.01\n{input}"),
        );
        std::fs::write(&path, t).unwrap();
        Config::load(&path)
    };
    let long = "ttc_window_s = 2.0\nttc_min_span_s = 1.2";
    let cfg = with(long, "").expect("2 s window at the default 60 Hz");
    assert!(
        !person_stops(30, &cfg).is_empty(),
        "no STOP with a 2 s window at 30 Hz"
    );
    assert!(
        !person_stops(60, &cfg).is_empty(),
        "no STOP with a 2 s window at 60 Hz"
    );
    let e = with(long, "max_fps = 240").expect_err("a 2 s window cannot be filled at 240 Hz");
    assert!(e.to_string().contains("ttc_window_s"), "{e}");
    with("", "max_fps = 240").expect("the default window at 240 Hz");
}

/// Opens a FIFO for writing without waiting for a reader, retrying for 5 s
/// (ENXIO while none has it open), and writes `line`.
fn write_fifo(path: &Path, line: &str) -> io::Result<()> {
    use std::os::unix::fs::OpenOptionsExt;
    let until = std::time::Instant::now() + Duration::from_secs(5);
    loop {
        match std::fs::OpenOptions::new()
            .write(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(path)
        {
            Ok(mut f) => return f.write_all(line.as_bytes()),
            Err(e) if std::time::Instant::now() < until => {
                let _ = e;
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => return Err(e),
        }
    }
}

#[test]
fn a_goals_fifo_blocks_no_start_up_and_is_read_again_after_each_writer() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("goals");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let args = egonav::runtime::goals::GoalArgs {
        goal: None,
        goals: Some(fifo.clone()),
    };
    // No writer yet: opening must not wait for one.
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || tx.send(args.open()).unwrap());
    let goals = rx
        .recv_timeout(Duration::from_secs(5))
        .expect("opening the goals FIFO waited for a writer")
        .unwrap()
        .unwrap();
    for (line, want) in [("1 2\n", [1.0, 2.0]), ("3,4\n", [3.0, 4.0])] {
        write_fifo(&fifo, line).unwrap_or_else(|e| panic!("writing {line:?}: {e}"));
        let got = goals
            .recv_timeout(Duration::from_secs(5))
            .expect("the goal came");
        assert_eq!(got, Some(want));
    }
}

#[test]
fn replay_judges_frozen_zero_and_absurd_clocks_as_live_does() {
    let frames = corridor();
    let k = frames.len() / 2;
    let t_k = frames[k].t_us;
    for (name, t) in [("frozen", t_k), ("zero", 0), ("u64::MAX", u64::MAX)] {
        let mut f = frames.clone();
        for g in &mut f[k + 1..] {
            g.t_us = t;
        }
        let (report, evs) = replay(&f);
        let last = evs.last().unwrap_or_else(|| panic!("{name}: no events"));
        assert_eq!(last.state, "FAIL", "{name}: {evs:?}\n{report}");
        // Within fail_after_s (1 s) of frames after the last sound one, as live.
        assert!(
            last.t_us <= t_k + 1_100_000,
            "{name}: FAIL at {} µs after the clock stopped",
            last.t_us.saturating_sub(t_k)
        );
    }
}

#[test]
fn a_position_far_beyond_any_walk_is_rejected() {
    let mut frames = corridor();
    let k = frames.len() / 2;
    let t_k = frames[k].t_us;
    for f in &mut frames[k..] {
        f.pose.position[1] = 1e30;
    }
    let (report, evs) = replay(&frames);
    assert!(
        report.ingest.rejected >= (frames.len() - k) as u64,
        "{report}"
    );
    assert!(report.to_string().contains("pose.position[1]"), "{report}");
    assert!(
        !evs.iter()
            .any(|e| directional(&e.state) && e.t_us > t_k + 100_000),
        "{evs:?}"
    );
}

#[test]
fn a_paced_replay_writes_each_cue_as_it_happens_into_a_pipe() {
    use std::io::BufRead;
    let mut child = egonav(&["replay", "--realtime", "sim-inputs/corridor.egr"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let out = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let _ = io::BufReader::new(out).read_line(&mut line);
        let _ = tx.send(line);
    });
    // The walk takes 20 s: its first cue must not wait for the end.
    let first = rx.recv_timeout(Duration::from_secs(8));
    let _ = child.kill();
    let _ = child.wait();
    let first = first.expect("no cue within 8 s of a 20 s paced replay");
    assert!(first.contains("\"state\""), "{first}");
}

#[test]
fn outputs_never_overwrite_inputs_or_each_other() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("r.egr");
    std::fs::copy("sim-inputs/corridor.egr", &rec).unwrap();
    let model = dir.path().join("m.egm");
    std::fs::copy("models/cxa-int8.egm", &model).unwrap();
    let cfg = dir.path().join("cfg.toml");
    let text = std::fs::read_to_string("firmware-config/default.toml")
        .unwrap()
        .replace(
            "path = \"../models/cxa-int8.egm\"",
            &format!("path = \"{}\"", model.display()),
        );
    std::fs::write(&cfg, text).unwrap();
    let (rec_s, cfg_s, model_s) = (
        rec.to_str().unwrap(),
        cfg.to_str().unwrap(),
        model.to_str().unwrap(),
    );
    let before = (std::fs::read(&rec).unwrap(), std::fs::read(&model).unwrap());
    let other = dir.path().join("o.svg");
    let other_s = other.to_str().unwrap();
    for args in [
        vec!["--plot", rec_s],
        vec!["--score-json", rec_s],
        vec!["--cues-out", rec_s],
        vec!["--audio-out", rec_s],
        vec!["--score-json", model_s],
        vec!["--plot", cfg_s],
        vec!["--plot", other_s, "--score-json", other_s],
    ] {
        let mut all = vec!["replay", rec_s, "--config", cfg_s];
        all.extend(&args);
        let out = egonav(&all).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("would"), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
    }
    assert!(before == (std::fs::read(&rec).unwrap(), std::fs::read(&model).unwrap()));
    assert!(!other.exists());
    // A device takes several outputs (the null device's numbers, made here).
    let null = dir.path().join("null");
    let c = std::ffi::CString::new(null.to_str().unwrap()).unwrap();
    // SAFETY: a NUL-terminated path.
    if unsafe { libc::mknod(c.as_ptr(), libc::S_IFCHR | 0o666, libc::makedev(1, 3)) } == 0 {
        let n = null.to_str().unwrap();
        let out = egonav(&[
            "replay",
            rec_s,
            "--config",
            cfg_s,
            "--plot",
            n,
            "--score-json",
            n,
            "--cues-out",
            n,
        ])
        .output()
        .unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        use std::os::unix::fs::FileTypeExt;
        assert!(
            std::fs::metadata(&null)
                .unwrap()
                .file_type()
                .is_char_device()
        );
    }
}

fn run_live(sock: &Path, cfg: &Path) -> std::process::Child {
    egonav(&[
        "run",
        "--input",
        sock.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ])
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap()
}

/// Waits up to `secs` for `child`; kills it if it is still running.
fn wait_for(mut child: std::process::Child, secs: f32) -> (Option<i32>, f32, String) {
    let start = std::time::Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let out = child.wait_with_output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr).into_owned();
            return (status.code(), start.elapsed().as_secs_f32(), err);
        }
        if start.elapsed().as_secs_f32() > secs {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr).into_owned();
            return (None, start.elapsed().as_secs_f32(), err);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_peer_that_accepts_and_never_sends_is_given_up_on_time() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("camera.sock");
    // Bound and listening: connections are accepted by the kernel, and nothing is sent.
    let _listener = UnixListener::bind(&sock).unwrap();
    let cfg = live_config(dir.path(), "reconnect_give_up_s = 1.0");
    let (code, secs, err) = wait_for(run_live(&sock, &cfg), 6.0);
    assert_eq!(code, Some(2), "after {secs:.1} s: {err}");
    // The deadline, plus at most a quarter of it for the silent read.
    assert!(secs < 2.0, "gave up after {secs:.1} s: {err}");
}

#[test]
fn reconnect_give_up_must_be_never_or_a_real_time() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = live_config(dir.path(), "reconnect_give_up_s = 1e-9");
    let out = egonav(&["run", "--input", "-", "--config", cfg.to_str().unwrap()])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("reconnect_give_up_s"), "{err}");
}

#[test]
fn a_socket_path_not_there_yet_is_waited_for_like_a_refusal() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("later.sock");
    let cfg = live_config(dir.path(), "reconnect_give_up_s = 3.0");
    let child = run_live(&sock, &cfg);
    std::thread::sleep(Duration::from_millis(500));
    let listener = UnixListener::bind(&sock).unwrap();
    listener.set_nonblocking(true).unwrap();
    let until = std::time::Instant::now() + Duration::from_secs(10);
    let conn = loop {
        match listener.accept() {
            Ok((c, _)) => break c,
            Err(_) if std::time::Instant::now() < until => {
                std::thread::sleep(Duration::from_millis(20))
            }
            Err(e) => panic!("egonav never connected: {e}"),
        }
    };
    conn.set_nonblocking(false).unwrap();
    let mut w = RecordingWriter::new(conn, &common::header("later")).unwrap();
    for f in corridor().iter().take(60) {
        w.write_frame(f).unwrap();
        w.flush().unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    drop(w);
    drop(listener);
    let (code, _, err) = wait_for(child, 20.0);
    assert!(err.contains("cannot connect"), "{err}");
    assert!(err.contains("60 read"), "{err}");
    assert_eq!(code, Some(2), "{err}");
}

#[test]
fn a_reconnected_stream_whose_header_is_refused_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("camera.sock");
    let listener = UnixListener::bind(&sock).unwrap();
    let cfg = live_config(dir.path(), "reconnect_give_up_s = 1.0");
    let child = run_live(&sock, &cfg);
    let (conn, _) = listener.accept().unwrap();
    let mut w = RecordingWriter::new(conn, &common::header("first")).unwrap();
    for f in corridor().iter().take(30) {
        w.write_frame(f).unwrap();
    }
    w.flush().unwrap();
    drop(w);
    // The camera stack comes back with another scene code size.
    let mut h = common::header("second");
    h.code_dim = 3;
    let (conn, _) = listener.accept().unwrap();
    let _w = RecordingWriter::new(conn, &h).unwrap();
    let (code, _, err) = wait_for(child, 10.0);
    assert!(err.contains("scene code dim 3"), "{err}");
    assert_eq!(code, Some(2), "{err}");
}

#[test]
fn a_header_refused_after_another_failure_is_still_said() {
    // The camera stack goes away (its socket removed while the stream is
    // still open), then comes back with another scene code size: the first
    // reconnect finds no socket, a later one a header that is refused. Each
    // reason is said, not only the first (a_reconnected_stream_whose_header_
    // is_refused_says_why has the header as the first reason).
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("camera.sock");
    let listener = UnixListener::bind(&sock).unwrap();
    let cfg = live_config(dir.path(), "reconnect_give_up_s = 3.0");
    let child = run_live(&sock, &cfg);
    let (conn, _) = listener.accept().unwrap();
    let mut w = RecordingWriter::new(conn, &common::header("first")).unwrap();
    for f in corridor().iter().take(30) {
        w.write_frame(f).unwrap();
    }
    w.flush().unwrap();
    drop(listener);
    std::fs::remove_file(&sock).unwrap();
    drop(w);
    std::thread::sleep(Duration::from_millis(400));
    let listener = UnixListener::bind(&sock).unwrap();
    let mut h = common::header("second");
    h.code_dim = 3;
    let (conn, _) = listener.accept().unwrap();
    let _w = RecordingWriter::new(conn, &h).unwrap();
    let (code, _, err) = wait_for(child, 10.0);
    assert!(err.contains("No such file"), "the first reason: {err}");
    assert!(
        err.contains("scene code dim 3"),
        "the header's reason: {err}"
    );
    assert_eq!(code, Some(2), "{err}");
}
