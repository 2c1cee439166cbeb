//! Short versions of the soak runs of `examples/soak.rs` (the full ones,
//! an hour of replay and ten minutes live, are documented commands in
//! `docs/faults.md`): a long walk replayed twice gives byte-identical cues
//! with no deadline miss, and a live feeder killed and restarted mid-walk is
//! reconnected each time, with FAIL while it is down and guidance after.

mod common;

use std::os::unix::net::UnixListener;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use egonav::config::Config;
use egonav::frame::codec::{RecordingReader, RecordingWriter};
use egonav::output::JsonLines;
use egonav::predict::cv::ConstantVelocity;
use egonav::runtime::{self, Clock, Mode, MonotonicClock, Source};

fn config() -> Config {
    Config::load(Path::new("firmware-config/default.toml")).unwrap()
}

#[test]
fn a_long_walk_replays_byte_identically_without_deadline_misses() {
    let cfg = config();
    let run = || {
        let reader = RecordingReader::open(common::WalkReader::new(300.0, 30)).unwrap();
        let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::default());
        let (report, sink) = runtime::run(
            reader,
            "walk".into(),
            &cfg,
            Box::new(ConstantVelocity),
            JsonLines::new(Vec::new()),
            clock,
            Mode::Replay,
        );
        (report, sink.into_inner())
    };
    let (a, log_a) = run();
    let (b, log_b) = run();
    assert_eq!(a.ingest.frames_read, 9000);
    assert!(a.predict.predictions >= 590, "{a}");
    assert_eq!(a.predict.deadline_misses, 0, "{a}");
    assert_eq!(b.predict.deadline_misses, 0, "{b}");
    assert!(!log_a.is_empty());
    assert_eq!(log_a, log_b, "two replays of the same walk differ");
}

#[test]
fn a_live_feeder_killed_and_restarted_twice_is_followed_each_time() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("camera.sock");
    let listener = UnixListener::bind(&sock).unwrap();
    let fps = 30;
    let n = 14 * fps as u64;
    let feeder = std::thread::spawn(move || {
        let start = Instant::now();
        let mut k = 0;
        for end in [n / 3, 2 * n / 3, n] {
            let (conn, _) = listener.accept().unwrap();
            let mut w = RecordingWriter::new(conn, &common::header("feeder")).unwrap();
            while k < end {
                let f = common::long_walk_frame(k, fps);
                let due = Duration::from_micros(f.t_us - 5_000_000);
                if let Some(wait) = due.checked_sub(start.elapsed()) {
                    std::thread::sleep(wait);
                }
                w.write_frame(&f).unwrap();
                k += 1;
            }
            drop(w);
            std::thread::sleep(Duration::from_millis(800));
            // The frames of the time down are never sent.
            while k < n
                && common::long_walk_frame(k, fps).t_us - 5_000_000
                    < start.elapsed().as_micros() as u64
            {
                k += 1;
            }
        }
    });
    let mut cfg = config();
    cfg.input.reconnect_give_up_s = 1.5;
    let source = Source::Socket(sock);
    let reader = RecordingReader::open(source.open().unwrap()).unwrap();
    let hooks = runtime::Hooks {
        reopen: Some(Box::new(move || source.open())),
        on_stall: None,
        goals: None,
        notify: None,
        controls: None,
    };
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::default());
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
    let log = String::from_utf8(sink.into_inner()).unwrap();
    assert_eq!(report.ingest.disconnects, 3, "{report}");
    assert!(report.ingest.gave_up);
    // FAIL, then guidance, after each of the two restarts.
    let states: Vec<&str> = log
        .lines()
        .map(|l| {
            l.split("\"state\":\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap()
        })
        .collect();
    let mut back = 0;
    let mut failed = false;
    for s in &states {
        match *s {
            "FAIL" => failed = true,
            "ON" | "BEAR" | "TURN" | "BACK" if failed => {
                back += 1;
                failed = false;
            }
            _ => {}
        }
    }
    assert!(back >= 2, "guidance came back {back} times: {states:?}");
    assert_eq!(states.last(), Some(&"FAIL"), "{states:?}");
}
