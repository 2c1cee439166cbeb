//! `egonav-train train` with a semantics stream on map data: the scene
//! autoencoder is trained first, the model file embeds its encoder, and the
//! runtime then runs that model on a recording that carries maps (without
//! the encoder the same model cannot predict and every forecast falls back).
#![cfg(feature = "train")]

mod common;

use std::io::Cursor;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use egonav::config::Config;
use egonav::data::synth::{GenConfig, generate};
use egonav::frame::codec::RecordingReader;
use egonav::model::scene::MapKind;
use egonav::model::{Modality, ModelFile};
use egonav::output::JsonLines;
use egonav::predict::Forecaster;
use egonav::predict::arbiter::ArbiterConfig;
use egonav::predict::engine::{Engine, Precision, kernels};
use egonav::predict::fallback::Fallback;
use egonav::runtime::{self, Clock, Mode, VirtualClock};
use egonav::train::cli::{DataArg, TrainCmd, train};

/// Predictions by the model in a replay of `recording` (panics if any failed).
/// The arbiter is off: whether a one-epoch model beats constant velocity on
/// this walk is not what is tested, only that it can predict from the maps.
fn by_model(model: &ModelFile, recording: &[u8]) -> (u64, String) {
    let cfg = Config::load(Path::new("firmware-config/default.toml")).unwrap();
    let engine = Engine::new(model, Precision::F32, kernels::detect()).unwrap();
    let no_arbiter = ArbiterConfig {
        enabled: false,
        ..ArbiterConfig::default()
    };
    let predictor =
        Fallback::new(Box::new(engine), Duration::from_secs(5)).with_arbiter(&no_arbiter);
    let reader = RecordingReader::open(Cursor::new(recording.to_vec())).unwrap();
    let clock: Arc<dyn Clock> = Arc::new(VirtualClock::default());
    let forecaster = Forecaster {
        predictor: Box::new(predictor),
        scene: model.scene.clone(),
        people: None,
    };
    let (report, _) = runtime::run(
        reader,
        "mem".into(),
        &cfg,
        forecaster,
        JsonLines::new(Vec::new()),
        clock,
        Mode::Replay,
    );
    let s = report.predictor_summary;
    let n = s
        .split(": ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("summary: {s}"));
    (n, s)
}

#[test]
fn a_semantics_model_embeds_its_encoder_and_runs_on_maps() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("synth");
    generate(
        &GenConfig {
            seed: 4,
            train: 100,
            test: 30,
            ..GenConfig::default()
        },
        &data,
        &mut |_, _, _| {},
    )
    .unwrap();
    let run = dir.path().join("run");
    let args = TrainCmd {
        data: vec![DataArg::from(data.as_path())],
        run: run.clone(),
        init: None,
        modalities: vec!["pose".into(), "semantics".into()],
        fusion: "cxa".into(),
        model: common::tiny_model_args(),
        limit: 0,
        scene_epochs: 1,
    };
    train(&args).unwrap();
    assert!(run.join("scene-encoders.postcard").exists());
    let model = ModelFile::load(&run.join("model.egm")).unwrap();
    assert_eq!(
        model.spec.modalities,
        vec![Modality::Pose, Modality::Semantics]
    );
    assert!(model.encoder(MapKind::Semantics).is_some());
    assert!(
        model.encoder(MapKind::Depth).is_none(),
        "no depth stream, no depth encoder"
    );

    let rec = std::fs::read("sim-inputs/crowd-plaza.egr").unwrap();
    let (n, summary) = by_model(&model, &rec);
    assert!(
        n >= 30 && summary.contains("(0 model failures"),
        "{summary}"
    );
    let mut bare = model.clone();
    bare.scene.clear();
    let (n, summary) = by_model(&bare, &rec);
    assert_eq!(
        n, 0,
        "without its encoder the model has no scene codes: {summary}"
    );
}
