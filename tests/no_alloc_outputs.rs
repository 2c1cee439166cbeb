//! No allocation on the hot path with every output on: the same 1,000
//! predictions as `no_alloc.rs`, with the cues played on a belt's haptic
//! scheduler (100 Hz), the audio renderer into a WAV file, speech into a log,
//! and the plot recorder, all behind the `Outputs` sink.
//! (One test per binary: the test harness's own thread allocates while it reports.)

mod common;

use common::counting::{Counting, drive};

use std::time::Duration;

use egonav::config::Config;
use egonav::guide::Guide;
use egonav::output::log::{MotorLog, SpeechLog};
use egonav::output::plot::PlotRecorder;
use egonav::output::speech::Limits;
use egonav::output::wav::WavWriter;
use egonav::output::{AudioRenderer, HapticRenderer, Speaker, Verbosity};
use egonav::output::{HapticConfig, HapticLayout};
use egonav::output::{JsonLines, Outputs, Tee};
use egonav::predict::cv::ConstantVelocity;
use egonav::runtime::{Deadline, Pipeline};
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

    let code_dim = egonav::frame::MAX_CODE;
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
    let outputs = Outputs::new()
        .with_events(JsonLines::new(std::io::sink()))
        .with_haptic(HapticRenderer::new(&belt), MotorLog::new(std::io::sink()))
        .with_audio(
            AudioRenderer::new(16_000, 0.7),
            WavWriter::create(&dir.path().join("walk.wav"), 16_000).unwrap(),
        )
        .with_speech(
            Speaker::new(Verbosity::Verbose, Limits::default()),
            SpeechLog::new(std::io::sink()),
        );
    // The plot as the binary has it: a tee sink beside the wearer's outputs.
    let sink = Tee(outputs, PlotRecorder::with_capacity_s(600));
    let mut p = Pipeline::new(
        Window::new(&cfg.window, code_dim),
        Box::new(ConstantVelocity),
        Guide::with_camera(&cfg.cues, &cfg.camera),
        sink,
        Duration::from_millis(33),
        Deadline::Stage,
    );
    let c = drive(&mut p, bytes, &cfg, 20);
    let (stats, outs, err) = p.finish();
    assert!(err.is_none(), "{err:?}");
    let wav = std::fs::metadata(dir.path().join("walk.wav"))
        .unwrap()
        .len();
    // 540 s of 16 kHz stereo 16-bit audio, less the first frame's offset.
    assert!(wav > 500 * 16_000 * 4, "{wav} bytes of audio");
    assert!(outs.1.predictions().len() >= 1000);
    assert!(
        c.predictions >= 1000,
        "only {} predictions counted",
        c.predictions
    );
    assert!(c.frames > 7_500, "{} frames counted", c.frames);
    assert!(stats.cues.events > 0, "the cue machine must have run");
    assert_eq!(
        (c.allocs, c.frees),
        (0, 0),
        "allocations / frees on the hot path"
    );
}
