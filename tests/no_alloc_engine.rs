//! The learned model on the hot path allocates nothing either: 1,000+
//! predictions of an int8 CXA engine (behind its constant-velocity fallback)
//! through decode → validate → window → predict → cues.

mod common;

use std::io::Cursor;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use common::counting::{ALLOCS, COUNTING, Counting, FREES};
use egonav::config::Config;
use egonav::frame::codec::RecordingReader;
use egonav::frame::validate::Validator;
use egonav::frame::{Frame, TrackState, WearerPose};
use egonav::guide::Guide;
use egonav::model::{Fusion, Modality, ModelFile, ModelSpec, PosEncoding};
use egonav::predict::engine::{Engine, Precision, kernels};
use egonav::predict::fallback::Fallback;
use egonav::runtime::{Deadline, Pipeline};
use egonav::sink::JsonLines;
use egonav::window::Window;

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn engine_hot_path_allocates_nothing_for_1000_predictions() {
    let cfg = Config::load(std::path::Path::new("firmware-config/default.toml")).unwrap();
    let spec = ModelSpec {
        d_model: 64,
        ff: 128,
        heads: 4,
        enc_layers: 2,
        dec_layers: 2,
        t_obs: 3,
        t_pred: 7,
        modalities: vec![Modality::Pose, Modality::Box],
        fusion: Fusion::Cxa,
        pos: PosEncoding::Sinusoidal,
        code_dim: 648,
    };
    let model = ModelFile::random(&spec, 4).quantized();
    let engine = Engine::new(&model, Precision::Int8, kernels::detect()).unwrap();
    let predictor = Fallback::new(Box::new(engine), Duration::from_secs(1));
    let frames = common::long_walk(540.0, 10);
    let bytes = common::encode(&common::header("engine walk"), &frames);
    drop(frames);
    let mut reader = RecordingReader::open(Cursor::new(bytes)).unwrap();
    let code_dim = reader.header().code_dim as usize;
    let mut validator = Validator::new(&cfg.camera, &cfg.input).with_code_dim(code_dim);
    let mut p = Pipeline::new(
        Window::new(&cfg.window, code_dim),
        Box::new(predictor),
        Guide::with_camera(&cfg.cues, &cfg.camera),
        JsonLines::new(std::io::sink()),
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
    let (mut index, mut start) = (0u64, None);
    while reader.next_frame(&mut frame).expect("valid recording") {
        let q = validator.check(index, &mut frame).expect("valid frame");
        index += 1;
        p.on_frame(&frame, q, Instant::now());
        if start.is_none() && p.stats().predictions >= 20 {
            start = Some(p.stats().predictions);
            COUNTING.store(true, Ordering::SeqCst);
        }
    }
    COUNTING.store(false, Ordering::SeqCst);
    let (allocs, frees) = (ALLOCS.load(Ordering::SeqCst), FREES.load(Ordering::SeqCst));
    let summary = p.predictor_summary();
    let (stats, _, _) = p.finish();
    let counted = stats.predictions - start.unwrap();
    assert!(counted >= 1000, "{counted} predictions counted");
    assert!(
        summary.contains(" 0 by constant velocity"),
        "the model must have made every prediction: {summary}"
    );
    assert_eq!(
        (allocs, frees),
        (0, 0),
        "allocations / frees on the engine's hot path"
    );
}
