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
            "path = \"models/cxa-int8.egm\"",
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
            "path = \"models/cxa-int8.egm\"",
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
