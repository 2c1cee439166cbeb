//! The two-thread loop allocates only at start-up: a run twice as long
//! allocates exactly as often. (One test per binary: the harness's own thread
//! allocates while it reports other tests.)

mod common;

use common::counting::{ALLOCS, COUNTING, Counting};

use std::io::Cursor;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use egonav::config::Config;
use egonav::frame::codec::RecordingReader;
use egonav::output::JsonLines;
use egonav::predict::cv::ConstantVelocity;
use egonav::runtime::{self, Mode, VirtualClock};

#[global_allocator]
static GLOBAL: Counting = Counting;

fn config() -> Config {
    Config::load(std::path::Path::new("firmware-config/default.toml")).unwrap()
}

/// The threaded loop allocates only at start-up: a run twice as long allocates
/// exactly as often as a short one.
#[test]
fn threaded_loop_allocations_do_not_grow_with_frames() {
    let cfg = config();
    let frames = common::long_walk(240.0, 15);
    let short = common::encode(&common::header("short"), &frames[..frames.len() / 2]);
    let long = common::encode(&common::header("short"), &frames);
    drop(frames);
    let count = |bytes: Vec<u8>| {
        let reader = RecordingReader::open(Cursor::new(bytes)).unwrap();
        let clock = Arc::new(VirtualClock::default());
        ALLOCS.store(0, Ordering::SeqCst);
        COUNTING.store(true, Ordering::SeqCst);
        let (report, _) = runtime::run(
            reader,
            "test".into(),
            &cfg,
            Box::new(ConstantVelocity),
            JsonLines::new(std::io::sink()),
            clock,
            Mode::Replay,
        );
        COUNTING.store(false, Ordering::SeqCst);
        assert!(
            report.predict.predictions > 100,
            "{} predictions",
            report.predict.predictions
        );
        (ALLOCS.load(Ordering::SeqCst), report.predict.predictions)
    };
    // Prime lazily-initialised process state (thread names, stdio) once.
    let _ = count(short.clone());
    let (a_short, p_short) = count(short);
    let (a_long, p_long) = count(long);
    assert!(p_long > p_short + 200);
    assert_eq!(
        a_short, a_long,
        "allocations grew with the number of frames ({p_short} vs {p_long} predictions)"
    );
}
