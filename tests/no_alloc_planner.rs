//! The planner guide on the hot path allocates nothing either: the people
//! model, its forecasts and the rollouts, with a goal and without one
//! (warnings), with the learned people forecaster (int8, arbitrated per
//! track), and with a goal-aware wearer model (int8, its way a candidate),
//! through decode → validate → window → predict → cues for
//! 1,000 predictions each. (One test per binary: the test harness's own
//! thread allocates while it reports.)

mod common;

use std::time::Duration;

use common::counting::{Counting, drive};
use egonav::config::Config;
use egonav::guide::{Guide, GuideKind};
use egonav::model::{Modality, ModelFile, ModelSpec, Output};
use egonav::output::JsonLines;
use egonav::predict::Predictor;
use egonav::predict::cv::ConstantVelocity;
use egonav::predict::engine::{Engine, Precision, kernels};
use egonav::predict::people::{Learned, MIN_SCORED};
use egonav::runtime::{Deadline, Pipeline};
use egonav::window::Window;

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn planner_hot_path_allocates_nothing_for_1000_predictions() {
    let mut cfg = Config::load(std::path::Path::new("firmware-config/default.toml")).unwrap();
    cfg.cues.guide = GuideKind::Planner;
    // 540 s at 15 Hz: 1,080 ticks, two people walking alongside ahead.
    let frames = common::long_walk(540.0, 15);
    let bytes = common::encode(&common::header("no-alloc planner walk"), &frames);
    drop(frames);
    // A goal across the loop the walk goes round, then none (warnings),
    // then the goal with the learned people forecaster, then with a
    // goal-aware wearer model.
    let people = egonav::model::people::random(&[64, 64], 5).quantized();
    let spec = ModelSpec {
        d_model: 32,
        ff: 64,
        heads: 2,
        enc_layers: 1,
        dec_layers: 1,
        modalities: vec![Modality::Pose, Modality::Goal],
        output: Output::CvResidual,
        ..ModelSpec::paper()
    };
    let wearer = ModelFile::random(&spec, 3).quantized();
    for (goal, learned, toward) in [
        (Some([-30.0f32, 30.0]), false, false),
        (None, false, false),
        (Some([-30.0f32, 30.0]), true, false),
        (Some([-30.0f32, 30.0]), false, true),
    ] {
        let mut guide = Guide::with_camera(&cfg.cues, &cfg.camera);
        if learned {
            let f = Learned::new(&people, kernels::detect(), MIN_SCORED);
            guide = guide.with_forecast(Box::new(f), true);
        }
        let predictor: Box<dyn Predictor + Send> = if toward {
            Box::new(Engine::new(&wearer, Precision::Int8, kernels::detect()).unwrap())
        } else {
            Box::new(ConstantVelocity)
        };
        let mut p = Pipeline::new(
            Window::new(&cfg.window, egonav::frame::MAX_CODE),
            predictor,
            guide,
            JsonLines::new(std::io::sink()),
            Duration::from_millis(33),
            Deadline::Stage,
        );
        p.set_goal(goal);
        let c = drive(&mut p, bytes.clone(), &cfg, 20);
        let (stats, _, err) = p.finish();
        assert!(err.is_none());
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
            "allocations / frees on the planner's hot path (goal {goal:?}, learned {learned}, goal-aware {toward})"
        );
    }
}
