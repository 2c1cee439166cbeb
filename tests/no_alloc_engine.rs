//! The learned model on the hot path allocates nothing either: 1,000+
//! predictions of an int8 CXA engine (behind its constant-velocity fallback)
//! through decode → validate → window → predict → cues.

mod common;

use std::time::Duration;

use common::counting::{Counting, drive};
use egonav::config::Config;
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
        output: egonav::model::Output::CvResidual,
    };
    let model = ModelFile::random(&spec, 4).quantized();
    let engine = Engine::new(&model, Precision::Int8, kernels::detect()).unwrap();
    let predictor = Fallback::new(Box::new(engine), Duration::from_secs(1));
    let frames = common::long_walk(540.0, 10);
    let bytes = common::encode(&common::header("engine walk"), &frames);
    drop(frames);
    let mut p = Pipeline::new(
        Window::new(&cfg.window, egonav::frame::MAX_CODE),
        Box::new(predictor),
        Guide::with_camera(&cfg.cues, &cfg.camera),
        JsonLines::new(std::io::sink()),
        Duration::from_millis(33),
        Deadline::Stage,
    );
    let c = drive(&mut p, bytes, &cfg, 20);
    let summary = p.predictor_summary();
    let counted = c.predictions;
    let (allocs, frees) = (c.allocs, c.frees);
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
