//! No allocation on the hot path with every output on: the same 1,000
//! predictions as `no_alloc.rs`, with the cues played on a belt's haptic
//! scheduler (100 Hz), the audio renderer into a WAV file, speech into a log,
//! and the plot recorder, all behind the `Outputs` sink.
//! (One test per binary: the test harness's own thread allocates while it reports.)

mod common;

use common::counting::{ALLOCS, COUNTING, Counting, FREES};

use std::io::Cursor;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use egonav::config::Config;
use egonav::config::{HapticConfig, HapticLayout};
use egonav::frame::codec::RecordingReader;
use egonav::frame::validate::Validator;
use egonav::frame::{Frame, TrackState, WearerPose};
use egonav::guide::Guide;
use egonav::plot::PlotRecorder;
use egonav::predict::cv::ConstantVelocity;
use egonav::render::speech::Limits;
use egonav::render::{AudioRenderer, HapticRenderer, Speaker, Verbosity};
use egonav::runtime::{Deadline, Pipeline};
use egonav::sink::log::{MotorLog, SpeechLog};
use egonav::sink::wav::WavWriter;
use egonav::sink::{JsonLines, Outputs};
use egonav::window::Window;

#[global_allocator]
static GLOBAL: Counting = Counting;

fn config() -> Config {
    Config::load(std::path::Path::new("firmware-config/default.toml")).unwrap()
}

#[test]
fn outputs_allocate_nothing_for_1000_predictions() {
    let cfg = config();
    // 540 s at 15 Hz: 1,080 ticks.
    let frames = common::long_walk(540.0, 15);
    let bytes = common::encode(&common::header("no-alloc walk"), &frames);
    drop(frames);

    let mut reader = RecordingReader::open(Cursor::new(bytes)).unwrap();
    let code_dim = reader.header().code_dim as usize;
    let mut validator = Validator::new(&cfg.camera, &cfg.input).with_code_dim(code_dim);
    let dir = tempfile::tempdir().unwrap();
    let belt = HapticConfig {
        layout: HapticLayout::Belt,
        motors: 8,
        intensity: 1.0,
        tick_hz: 100.0,
        blend: true,
        on_tick: true,
        pwm: None,
    };
    let sink = Outputs::new()
        .with_events(JsonLines::new(std::io::sink()))
        .with_haptic(HapticRenderer::new(&belt), MotorLog::new(std::io::sink()))
        .with_audio(
            AudioRenderer::new(16_000, 0.7),
            WavWriter::create(&dir.path().join("walk.wav"), 16_000).unwrap(),
        )
        .with_speech(
            Speaker::new(Verbosity::Verbose, Limits::default()),
            SpeechLog::new(std::io::sink()),
        )
        .with_plot(PlotRecorder::with_capacity_s(600));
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
    let (stats, outs, err) = p.finish();
    assert!(err.is_none(), "{err:?}");
    let wav = std::fs::metadata(dir.path().join("walk.wav"))
        .unwrap()
        .len();
    // 540 s of 16 kHz stereo 16-bit audio, less the first frame's offset.
    assert!(wav > 500 * 16_000 * 4, "{wav} bytes of audio");
    assert!(outs.plot().unwrap().predictions().len() >= 1000);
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
