//! No allocation on the hot path after start-up: a counting global allocator
//! watches decode → validate → window → predict → cues for 1,000 predictions.
//! (One test per binary: the test harness's own thread allocates while it reports.)

mod common;

use common::counting::{ALLOCS, COUNTING, Counting, FREES};

use std::io::Cursor;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use egonav::config::Config;
use egonav::frame::codec::RecordingReader;
use egonav::frame::validate::Validator;
use egonav::frame::{Frame, TrackState, WearerPose};
use egonav::guide::Guide;
use egonav::predict::cv::ConstantVelocity;
use egonav::runtime::{Deadline, Pipeline};
use egonav::sink::JsonLines;
use egonav::window::Window;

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
        Guide::with_camera(&cfg.cues, &cfg.camera),
        sink,
        Duration::from_millis(33),
        Deadline::Stage,
    );
    let mut frame = Frame::bare(
        0,
        WearerPose {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
            state: TrackState::Lost,
        },
    );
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
    let (allocs, frees) = (
        ALLOCS.swap(0, Ordering::SeqCst),
        FREES.swap(0, Ordering::SeqCst),
    );
    let start = predictions_at_start.expect("warm-up finished");
    let (stats, _, err) = p.finish();
    assert!(err.is_none());
    let counted = stats.predictions - start;
    assert!(counted >= 1000, "only {counted} predictions counted");
    assert!(counted_frames > 7_500, "{counted_frames} frames counted");
    assert!(stats.cues.events > 0, "the cue machine must have run");
    assert_eq!(allocs, 0, "allocations on the hot path");
    assert_eq!(frees, 0, "deallocations on the hot path");
}

fn pipeline_predictions<S: egonav::sink::CueSink>(p: &Pipeline<S>) -> u64 {
    p.stats().predictions
}
