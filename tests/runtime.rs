//! The two-thread loop: deterministic replays, live input over a Unix socket,
//! FAIL when a live stream goes silent, the overload policy, damaged input.

mod common;

use std::io::{Cursor, Write};
use std::os::unix::net::UnixListener;
use std::path::Path;
use std::sync::Arc;
use std::sync::mpsc;
use std::time::Duration;

use egonav::config::Config;
use egonav::frame::Camera;
use egonav::frame::codec::{RecordingReader, RecordingWriter};
use egonav::output::JsonLines;
use egonav::predict::cv::ConstantVelocity;
use egonav::predict::{ModelInput, Path as Forecast, PredictError, Predictor};
use egonav::runtime::{self, Clock, Mode, MonotonicClock, Source, VirtualClock};
use egonav::sim::scripted::{self, Script};

fn config() -> Config {
    Config::load(Path::new("firmware-config/default.toml")).unwrap()
}

fn replay_bytes(bytes: Vec<u8>, mode: Mode) -> (runtime::Report, Vec<u8>) {
    let reader = RecordingReader::open(Cursor::new(bytes)).unwrap();
    let clock: Arc<dyn Clock> = Arc::new(VirtualClock::default());
    let (report, sink) = runtime::run(
        reader,
        "mem".into(),
        &config(),
        Box::new(ConstantVelocity),
        JsonLines::new(Vec::new()),
        clock,
        mode,
    );
    (report, sink.into_inner())
}

#[test]
fn replay_on_the_recorded_clock_is_byte_for_byte_deterministic() {
    let cam = Camera::default();
    let bytes = scripted::write(Script::Corridor, &cam, Vec::new()).unwrap();
    let (r1, out1) = replay_bytes(bytes.clone(), Mode::Replay);
    let (r2, out2) = replay_bytes(bytes, Mode::Replay);
    assert!(
        r1.predict.predictions >= 30,
        "{} predictions",
        r1.predict.predictions
    );
    assert!(!out1.is_empty());
    assert_eq!(out1, out2, "two replays of the same recording differ");
    assert_eq!(r1.predict.predictions, r2.predict.predictions);
    assert_eq!(r1.ingest.dropped, 0, "a fast replay never drops frames");
    assert_eq!(r1.ingest.frames_read, 300);
    assert_eq!(r1.predict.frames, r1.ingest.accepted);
}

#[test]
fn live_frames_over_a_unix_socket_from_a_feeder_thread() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("camera.sock");
    let listener = UnixListener::bind(&sock).unwrap();
    let cam = Camera::default();
    let frames = scripted::frames(Script::Corridor, &cam);
    let n = frames.len() as u64;
    let feeder = std::thread::spawn(move || {
        let (conn, _) = listener.accept().unwrap();
        let mut w = RecordingWriter::new(conn, &scripted::header(Script::Corridor, &cam)).unwrap();
        for f in &frames {
            w.write_frame(f).unwrap();
        }
        w.finish().unwrap().flush().unwrap();
    });
    let source = Source::parse(sock.to_str().unwrap()).unwrap();
    assert!(matches!(source, Source::Socket(_)));
    let reader = RecordingReader::open(source.open().unwrap()).unwrap();
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::default());
    let (report, sink) = runtime::run(
        reader,
        source.describe(),
        &config(),
        Box::new(ConstantVelocity),
        JsonLines::new(Vec::new()),
        clock,
        Mode::Live,
    );
    feeder.join().unwrap();
    assert_eq!(report.ingest.frames_read, n);
    assert_eq!(report.ingest.accepted + report.ingest.rejected, n);
    // Every accepted frame was either processed or dropped by the newest-wins policy.
    assert_eq!(
        report.predict.frames + report.ingest.dropped,
        report.ingest.accepted
    );
    assert!(report.predict.predictions > 0);
    assert!(!sink.into_inner().is_empty(), "no cue events");
    assert!(report.damage.is_none());
}

#[test]
fn live_stream_going_silent_raises_fail_one_second_after_the_last_frame() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("camera.sock");
    let listener = UnixListener::bind(&sock).unwrap();
    let cam = Camera::default();
    let frames: Vec<_> = scripted::frames(Script::Corridor, &cam)
        .into_iter()
        .take(15 * 6)
        .collect();
    let last_t = frames.last().unwrap().t_us;
    let frame_times: Vec<u64> = frames.iter().map(|f| f.t_us).collect();
    let clock = Arc::new(VirtualClock::default());
    let (sent_tx, sent_rx) = mpsc::channel();
    let (done_tx, done_rx) = mpsc::channel::<()>();
    let feeder = std::thread::spawn(move || {
        let (conn, _) = listener.accept().unwrap();
        let mut w = RecordingWriter::new(conn, &scripted::header(Script::Corridor, &cam)).unwrap();
        for f in &frames {
            w.write_frame(f).unwrap();
        }
        let conn = w.finish().unwrap();
        sent_tx.send(()).unwrap();
        // Keep the stream open but silent until the test has seen enough.
        let _ = done_rx.recv_timeout(Duration::from_secs(10));
        drop(conn);
    });
    let reader = RecordingReader::open(Source::Socket(sock).open().unwrap()).unwrap();
    let run_clock: Arc<dyn Clock> = clock.clone();
    let runner = std::thread::spawn(move || {
        runtime::run(
            reader,
            "socket".into(),
            &config(),
            Box::new(ConstantVelocity),
            JsonLines::new(Vec::new()),
            run_clock,
            Mode::Live,
        )
    });
    sent_rx.recv().unwrap();
    // Let the predict thread drain the queue, then let 1.5 s pass on its
    // clock (wall-clock waits generous enough for a loaded machine).
    std::thread::sleep(Duration::from_millis(1500));
    clock.advance(Duration::from_millis(1500));
    std::thread::sleep(Duration::from_millis(1000));
    done_tx.send(()).unwrap();
    feeder.join().unwrap();
    let (report, sink) = runner.join().unwrap();
    let out = String::from_utf8(sink.into_inner()).unwrap();
    let last = out.lines().last().expect("cue events");
    assert!(last.contains("\"FAIL\""), "last cue should be FAIL: {out}");
    let t: f64 = last
        .split("\"t\":")
        .nth(1)
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    // FAIL comes 1.0 s after the last valid input (the last prediction, at most one
    // tick before the last frame), stamped exactly on the virtual clock.
    let us = (t * 1e6).round() as u64;
    assert!(
        us <= last_t + 1_000_000 && us + 500_000 >= last_t + 1_000_000,
        "FAIL at {t}, last frame {last_t} µs"
    );
    assert!(
        frame_times.contains(&(us - 1_000_000)),
        "FAIL at {t} is not 1 s after a frame"
    );
    assert_eq!(
        report.predict.frames + report.ingest.dropped,
        report.ingest.accepted
    );
}

/// A predictor slower than the camera: the newest frame must win.
struct Slow;
impl Predictor for Slow {
    fn name(&self) -> &'static str {
        "slow"
    }
    fn predict(&mut self, input: &ModelInput, out: &mut Forecast) -> Result<(), PredictError> {
        std::thread::sleep(Duration::from_millis(30));
        ConstantVelocity.predict(input, out)
    }
}

#[test]
fn overload_drops_the_oldest_frames_and_counts_them() {
    let cam = Camera::default();
    let bytes = scripted::write(Script::Corridor, &cam, Vec::new()).unwrap();
    let reader = RecordingReader::open(Cursor::new(bytes)).unwrap();
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::default());
    let (report, _) = runtime::run(
        reader,
        "flood".into(),
        &config(),
        Box::new(Slow),
        JsonLines::new(std::io::sink()),
        clock,
        Mode::Live,
    );
    assert_eq!(report.ingest.accepted, 300);
    assert!(
        report.ingest.dropped > 0,
        "a flood into a slow predictor must drop frames"
    );
    assert_eq!(
        report.predict.frames + report.ingest.dropped,
        report.ingest.accepted
    );
}

#[test]
fn truncated_replay_keeps_the_valid_prefix_and_reports_the_damage() {
    let cam = Camera::default();
    let bytes = scripted::write(Script::Turn, &cam, Vec::new()).unwrap();
    let cut = bytes.len() * 2 / 3;
    let (report, out) = replay_bytes(bytes[..cut].to_vec(), Mode::Replay);
    let damage = report.damage.as_ref().expect("damage reported");
    assert!(
        report.ingest.frames_read > 150 && report.ingest.frames_read < 300,
        "{}",
        report.ingest.frames_read
    );
    assert_eq!(damage.frame, Some(report.ingest.frames_read));
    assert!(!out.is_empty());
    let line = damage.to_string();
    assert!(
        line.contains(&format!("frame {}", report.ingest.frames_read)),
        "{line}"
    );
}
