//! The planner guide on the hot path allocates nothing either: the people
//! model, its forecasts and the rollouts, with a goal and without one
//! (warnings), and with the learned people forecaster (int8, arbitrated
//! per track), through decode → validate → window → predict → cues for
//! 1,000 predictions each. (One test per binary: the test harness's own
//! thread allocates while it reports.)

mod common;

use std::time::Duration;

use common::counting::{Counting, drive};
use egonav::config::Config;
use egonav::guide::{Guide, GuideKind};
use egonav::output::JsonLines;
use egonav::predict::cv::ConstantVelocity;
use egonav::predict::engine::kernels;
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
    // then the goal with the learned people forecaster.
    let people = egonav::model::people::random(&[64, 64], 5).quantized();
    for (goal, learned) in [
        (Some([-30.0f32, 30.0]), false),
        (None, false),
        (Some([-30.0f32, 30.0]), true),
    ] {
        let mut guide = Guide::with_camera(&cfg.cues, &cfg.camera);
        if learned {
            let f = Learned::new(&people, kernels::detect(), MIN_SCORED);
            guide = guide.with_forecast(Box::new(f), true);
        }
        let mut p = Pipeline::new(
            Window::new(&cfg.window, egonav::frame::MAX_CODE),
            Box::new(ConstantVelocity),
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
            "allocations / frees on the planner's hot path (goal {goal:?}, learned {learned})"
        );
    }
}
