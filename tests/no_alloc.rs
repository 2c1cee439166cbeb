//! No allocation on the hot path after start-up: a counting global allocator
//! watches decode → validate → window → predict → cues for 1,000 predictions,
//! and the two-thread loop is shown not to allocate per frame.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Cursor;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use egonav::config::Config;
use egonav::frame::codec::RecordingReader;
use egonav::frame::validate::Validator;
use egonav::frame::{Frame, TrackState, WearerPose};
use egonav::guide::Guide;
use egonav::predict::cv::ConstantVelocity;
use egonav::runtime::{self, Deadline, Mode, Pipeline, VirtualClock};
use egonav::sink::JsonLines;
use egonav::window::Window;

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCS: AtomicU64 = AtomicU64::new(0);
static FREES: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        if COUNTING.load(Ordering::Relaxed) {
            FREES.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn config() -> Config {
    Config::load(std::path::Path::new("firmware-config/default.toml")).unwrap()
}

#[test]
fn hot_path_allocates_nothing_for_1000_predictions() {
    let cfg = config();
    // 540 s at 15 Hz: 1,080 ticks.
    let frames = common::long_walk(540.0, 15);
    let bytes = common::encode(&common::header("no-alloc walk"), &frames);
    drop(frames);

    let mut reader = RecordingReader::open(Cursor::new(bytes)).unwrap();
    let code_dim = reader.header().code_dim as usize;
    let mut validator = Validator::new(&cfg.camera, &cfg.input).with_code_dim(code_dim);
    let sink = JsonLines::new(std::io::sink());
    let mut p = Pipeline::new(
        Window::new(&cfg.window, code_dim),
        Box::new(ConstantVelocity),
        Guide::new(&cfg.cues),
        sink,
        Duration::from_millis(33),
        Deadline::Stage,
    );
    let mut frame = Frame::bare(0, WearerPose { position: [0.0; 3], orientation: [0.0, 0.0, 0.0, 1.0], state: TrackState::Lost });
    let mut index = 0u64;
    let mut predictions_at_start = None;
    let mut counted_frames = 0u64;
    while reader.next_frame(&mut frame).expect("valid recording") {
        let q = validator.check(index, &mut frame).expect("valid frame");
        index += 1;
        p.on_frame(&frame, q, Instant::now());
        p.on_time(frame.t_us + 10_000);
        let preds = pipeline_predictions(&p);
        if predictions_at_start.is_none() && preds >= 20 {
            // Warm-up over: from here on nothing may allocate or free.
            predictions_at_start = Some(preds);
            COUNTING.store(true, Ordering::SeqCst);
        } else if predictions_at_start.is_some() {
            counted_frames += 1;
        }
    }
    COUNTING.store(false, Ordering::SeqCst);
    let start = predictions_at_start.expect("warm-up finished");
    let (stats, _, err) = p.finish();
    assert!(err.is_none());
    let counted = stats.predictions - start;
    assert!(counted >= 1000, "only {counted} predictions counted");
    assert!(counted_frames > 10_000, "{counted_frames} frames counted");
    assert!(stats.cues.events > 0, "the cue machine must have run");
    assert_eq!(ALLOCS.load(Ordering::SeqCst), 0, "allocations on the hot path");
    assert_eq!(FREES.load(Ordering::SeqCst), 0, "deallocations on the hot path");
}

fn pipeline_predictions<S: egonav::sink::CueSink>(p: &Pipeline<S>) -> u64 {
    p.stats().predictions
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
        let (report, _) =
            runtime::run(reader, "test".into(), &cfg, Box::new(ConstantVelocity), JsonLines::new(std::io::sink()), clock, Mode::Replay);
        COUNTING.store(false, Ordering::SeqCst);
        assert!(report.predict.predictions > 100, "{} predictions", report.predict.predictions);
        (ALLOCS.load(Ordering::SeqCst), report.predict.predictions)
    };
    // Prime lazily-initialised process state (thread names, stdio) once.
    let _ = count(short.clone());
    let (a_short, p_short) = count(short);
    let (a_long, p_long) = count(long);
    assert!(p_long > p_short + 200);
    assert_eq!(a_short, a_long, "allocations grew with the number of frames ({p_short} vs {p_long} predictions)");
}
