//! No allocation applying the wearer's controls on the predict thread: the
//! walk of `no_alloc_outputs.rs` with every output on (haptic belt and audio
//! with the heartbeat, speech with the callout budget, the change budget),
//! and every action, live from the channel and timed, applied between frames.
//! (One test per binary: the test harness's own thread allocates while it reports.)

mod common;

use common::counting::{ALLOCS, COUNTING, Counting, FREES, settle};

use std::sync::atomic::Ordering;
use std::time::Duration;

use egonav::config::Config;
use egonav::frame::Frame;
use egonav::guide::Guide;
use egonav::output::log::{MotorLog, SpeechLog};
use egonav::output::speech::Limits;
use egonav::output::wav::WavWriter;
use egonav::output::{Action, AudioRenderer, ControlConfig, HapticRenderer, Speaker, Verbosity};
use egonav::output::{HapticConfig, HapticLayout};
use egonav::output::{JsonLines, Outputs};
use egonav::predict::cv::ConstantVelocity;
use egonav::runtime::controls::Controls;
use egonav::runtime::{Deadline, Pipeline};
use egonav::window::Window;

#[global_allocator]
static GLOBAL: Counting = Counting;

const ALL: [Action; 12] = [
    Action::Pause,
    Action::Repeat,
    Action::Resume,
    Action::Mute,
    Action::Heading,
    Action::Unmute,
    Action::IntensityDown,
    Action::IntensityUp,
    Action::Verbosity(None),
    Action::Verbosity(Some(Verbosity::Verbose)),
    Action::TogglePause,
    Action::ToggleMute,
];

#[test]
fn applying_controls_allocates_nothing() {
    let cfg = Config::load(std::path::Path::new("firmware-config/default.toml")).unwrap();
    let frames = common::long_walk(300.0, 15);
    let bytes = common::encode(&common::header("no-alloc controls"), &frames);
    drop(frames);
    let dir = tempfile::tempdir().unwrap();
    let belt = HapticConfig {
        layout: HapticLayout::Belt,
        motors: 8,
        intensity: 1.0,
        tick_hz: 100.0,
        blend: true,
        on_tick: false,
        pwm: None,
    };
    let outputs = Outputs::new()
        .with_events(JsonLines::new(std::io::sink()))
        .with_haptic(
            HapticRenderer::new(&belt).with_heartbeat(2_000_000),
            MotorLog::new(std::io::sink()),
        )
        .with_audio(
            AudioRenderer::new(16_000, 0.7).with_heartbeat(2_000_000),
            WavWriter::create(&dir.path().join("walk.wav"), 16_000).unwrap(),
        )
        .with_speech(
            Speaker::new(Verbosity::Normal, Limits::default()).with_budget(3),
            SpeechLog::new(std::io::sink()),
        )
        .with_controls(&ControlConfig::default(), 1.0, true)
        .with_change_budget(4);
    let mut p = Pipeline::new(
        Window::new(&cfg.window, egonav::frame::MAX_CODE),
        Box::new(ConstantVelocity),
        Guide::with_camera(&cfg.cues, &cfg.camera),
        outputs,
        Duration::from_millis(33),
        Deadline::Stage,
    );
    // Timed actions (a replay's `--controls`) every 3 s from 60 s on, and
    // live ones through the channel, as the socket sends them.
    let timed: Vec<_> = (0..60)
        .map(|i| (60_000_000 + i * 3_000_000, ALL[i as usize % ALL.len()]))
        .collect();
    let mut controls = Controls::timed(timed);
    let (tx, rx) = crossbeam_channel::bounded(16);
    let live = Controls::live(rx);

    let mut reader =
        egonav::frame::codec::RecordingReader::open(std::io::Cursor::new(bytes)).unwrap();
    let mut validator = egonav::frame::validate::Validator::new(&cfg.camera, &cfg.input)
        .with_code_dim(reader.header().code_dim as usize);
    let mut frame = Frame::empty();
    let (mut index, mut counting, mut applied) = (0u64, false, 0u64);
    while reader.next_frame(&mut frame).expect("valid recording") {
        let q = validator.check(index, &mut frame).expect("valid frame");
        index += 1;
        controls.apply_due(&mut p, frame.t_us);
        if index % 11 == 0 {
            // Sent by the test (the socket's thread, off the hot path) before counting resumes.
            COUNTING.store(false, Ordering::SeqCst);
            let _ = tx.try_send(ALL[(index / 11) as usize % ALL.len()]);
            COUNTING.store(counting, Ordering::SeqCst);
            live.apply_live(&mut p, frame.t_us);
            applied += 1;
        }
        p.on_frame(&frame, q, std::time::Instant::now());
        p.on_time(frame.t_us + 10_000);
        if !counting && p.stats().predictions >= 20 {
            settle();
            ALLOCS.store(0, Ordering::SeqCst);
            FREES.store(0, Ordering::SeqCst);
            COUNTING.store(true, Ordering::SeqCst);
            counting = true;
        }
    }
    COUNTING.store(false, Ordering::SeqCst);
    let (allocs, frees) = (ALLOCS.load(Ordering::SeqCst), FREES.load(Ordering::SeqCst));
    let (stats, _outs, err) = p.finish();
    assert!(err.is_none(), "{err:?}");
    assert_eq!(controls.left(), 0, "every timed action applied");
    assert!(applied > 300, "{applied} live actions");
    assert!(
        stats.predictions >= 500,
        "{} predictions",
        stats.predictions
    );
    assert_eq!(
        (allocs, frees),
        (0, 0),
        "allocations / frees applying controls"
    );
}
