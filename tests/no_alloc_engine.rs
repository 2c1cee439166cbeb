//! The learned model on the hot path allocates nothing either: 1,000+
//! predictions of an int8 CXA engine (behind its constant-velocity fallback,
//! with online arbitration scoring every prediction against the walk's
//! future) through decode → validate → window (scene encoders included) →
//! predict → cues; and the same with the prediction split over two cores
//! (the worker thread allocates nothing either, waking or spinning).

mod common;

use std::time::Duration;

use common::counting::{Counting, drive};
use egonav::config::Config;
use egonav::guide::Guide;
use egonav::model::scene::{DEFAULT_CHANNELS, DEFAULT_DEPTH_SCALE, Input, NoReturn};
use egonav::model::{Fusion, Modality, ModelFile, ModelSpec, PosEncoding, SceneEncoder};
use egonav::output::JsonLines;
use egonav::predict::Predictor;
use egonav::predict::engine::{Engine, Precision, kernels};
use egonav::predict::fallback::Fallback;
use egonav::runtime::{Deadline, Pipeline};
use egonav::window::Window;

#[global_allocator]
static GLOBAL: Counting = Counting;

fn spec(modalities: Vec<Modality>) -> ModelSpec {
    ModelSpec {
        d_model: 64,
        ff: 128,
        heads: 4,
        enc_layers: 2,
        dec_layers: 2,
        t_obs: 3,
        t_pred: 7,
        modalities,
        fusion: Fusion::Cxa,
        pos: PosEncoding::Sinusoidal,
        code_dim: 648,
        output: egonav::model::Output::CvResidual,
    }
}

/// 1,000+ predictions of `model` on a recorded walk (whose frames carry
/// 48×27 maps) behind the fallback: every one by the model, nothing allocated.
/// The counter is global: one test at a time counts.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn assert_model_path_allocates_nothing(model: ModelFile, split: bool) {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let cfg = Config::load(std::path::Path::new("firmware-config/default.toml")).unwrap();
    let mut engine = Engine::new(&model, Precision::Int8, kernels::detect()).unwrap();
    if split {
        engine.split_onto(Some(cfg.board.cores[0])).unwrap();
        engine.split_strict();
    }
    let predictor = Fallback::new(Box::new(engine), Duration::from_secs(1));
    let frames = common::long_walk(540.0, 10);
    let bytes = common::encode(&common::header("engine walk"), &frames);
    drop(frames);
    let window =
        Window::new(&cfg.window, egonav::frame::MAX_CODE).with_scene_encoders(model.scene.clone());
    let mut p = Pipeline::new(
        window,
        Box::new(predictor),
        Guide::with_camera(&cfg.cues, &cfg.camera),
        JsonLines::new(std::io::sink()),
        Duration::from_millis(33),
        Deadline::Stage,
    );
    let c = drive(&mut p, bytes, &cfg, 20);
    let summary = p.predictor_summary();
    let scored = p.predictor_score().map_or(0, |s| s.n);
    let counted = c.predictions;
    let (allocs, frees) = (c.allocs, c.frees);
    assert!(counted >= 1000, "{counted} predictions counted");
    assert!(
        summary.contains("(0 model failures, 0 over"),
        "the model must have made every prediction: {summary}"
    );
    assert!(scored >= 1000, "the arbiter scored {scored} predictions");
    assert_eq!(
        (allocs, frees),
        (0, 0),
        "allocations / frees on the engine's hot path"
    );
    // Freed before the lock is: a parameter is dropped after the locals, so
    // the next test would take the lock and count while it is freed.
    drop(model);
}

#[test]
fn engine_hot_path_allocates_nothing_for_1000_predictions() {
    let model = ModelFile::random(&spec(vec![Modality::Pose, Modality::Box]), 4).quantized();
    assert_model_path_allocates_nothing(model, false);
}

/// The scene streams from maps: the window encodes the frames' maps with the
/// model file's encoders (the model cannot predict without the codes: with
/// no encoders every prediction falls back).
#[test]
fn scene_encoders_on_the_hot_path_allocate_nothing() {
    let mut model = ModelFile::random(
        &spec(vec![Modality::Pose, Modality::Semantics, Modality::Depth]),
        5,
    )
    .quantized();
    let (w, h, ch) = (48, 27, &DEFAULT_CHANNELS);
    let classes = egonav::frame::SemanticClass::COUNT;
    model.scene = vec![
        SceneEncoder::random(Input::OneHot { classes }, w, h, ch, 648, 6),
        SceneEncoder::random(
            Input::Depth {
                scale: DEFAULT_DEPTH_SCALE,
                no_return: NoReturn::Channel,
            },
            w,
            h,
            ch,
            648,
            7,
        ),
    ];
    model.validate().unwrap();
    assert_model_path_allocates_nothing(model, false);
}

/// Wide enough (d 512) that the matrices and the encoder's attention heads
/// are shared with the worker.
fn wide() -> ModelFile {
    let s = ModelSpec {
        d_model: 512,
        ff: 512,
        enc_layers: 1,
        dec_layers: 1,
        ..spec(vec![Modality::Pose, Modality::Box])
    };
    ModelFile::random(&s, 8).quantized()
}

#[test]
fn two_core_hot_path_allocates_nothing_for_1000_predictions() {
    assert_model_path_allocates_nothing(wide(), true);
}

/// Between predictions the worker parks; waking it allocates nothing.
#[test]
fn two_core_engine_allocates_nothing_parking_and_waking() {
    use common::counting::{ALLOCS, COUNTING, FREES};
    use std::sync::atomic::Ordering::SeqCst;
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let m = wide();
    let mut e = Engine::new(&m, Precision::Int8, kernels::detect()).unwrap();
    e.split_onto(Some(0)).unwrap();
    e.split_strict();
    let mut inp = egonav::predict::ModelInput::zeroed(3, 7, 0.5);
    for t in 0..3 {
        inp.y[t] = [0.1 * t as f32, 0.0, 0.5 * t as f32, 0.0, 0.0, 0.0, 1.0];
    }
    let mut out = egonav::predict::Path::default();
    e.predict(&inp, &mut out).unwrap();
    common::counting::settle();
    let (a0, f0) = (ALLOCS.load(SeqCst), FREES.load(SeqCst));
    COUNTING.store(true, SeqCst);
    for i in 0..40 {
        e.predict(&inp, &mut out).unwrap();
        assert_eq!(out.len, 7);
        // Longer than the worker spins: it parks, and the next step wakes it.
        std::thread::sleep(Duration::from_millis(if i % 2 == 0 { 2 } else { 0 }));
    }
    COUNTING.store(false, SeqCst);
    let counted = (ALLOCS.load(SeqCst) - a0, FREES.load(SeqCst) - f0);
    assert_eq!(
        counted,
        (0, 0),
        "allocations / frees predicting on two cores"
    );
}
