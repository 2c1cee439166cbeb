//! The planner guide (`[cues] guide = "planner"`) on scripted frames with a
//! virtual clock: the people model under a SLAM scale error, a standing
//! wearer held rather than cued into people, STOP from frames alone in FAIL,
//! the looming backstop for a frame without a usable pose, and the warnings
//! without a goal.

use egonav::frame::validate::Quality;
use egonav::frame::{Camera, Frame, KEYPOINTS, Keypoint, Person, TrackState, WearerPose};
use egonav::geom::yaw_rotation;
use egonav::guide::{CueConfig, CueState, Events, Guide, GuideKind};
use egonav::predict::{ModelInput, Path};

const CAM_H: f32 = 1.3;
const PERSON_H: f32 = 1.7;
/// 15 Hz frames.
const FRAME_US: u64 = 66_667;

fn planner() -> CueConfig {
    CueConfig {
        guide: GuideKind::Planner,
        ..CueConfig::default()
    }
}

/// A pose at SLAM position (x, z) facing world yaw `yaw_deg`.
fn pose(x: f32, z: f32, yaw_deg: f32) -> WearerPose {
    let q = yaw_rotation(yaw_deg.to_radians());
    WearerPose {
        position: [x, 0.0, z],
        orientation: [q.i, q.j, q.k, q.w],
        state: TrackState::Tracking,
    }
}

/// The box the default camera at metric ground point `w` facing yaw 0 draws
/// of a person at `p` (None out of view).
fn seen(id: u32, w: [f32; 2], p: [f32; 2]) -> Option<Person> {
    let cam = Camera::default();
    let (x, z) = (p[0] - w[0], p[1] - w[1]);
    if z < 0.6 {
        return None;
    }
    let u = cam.cx + cam.fx * x / z;
    let feet = cam.cy + cam.fy * CAM_H / z;
    let head = cam.cy - cam.fy * (PERSON_H - CAM_H) / z;
    let half = 0.5 * cam.fx * 0.45 / z;
    if u - half < 2.0 || u + half > cam.width as f32 - 2.0 {
        return None;
    }
    Some(Person {
        track_id: id,
        center: [u, 0.5 * (feet + head)],
        bbox: [
            u - half,
            head.max(0.0),
            u + half,
            feet.min(cam.height as f32),
        ],
        keypoints: [Keypoint {
            x: 0.0,
            y: 0.0,
            conf: 0.0,
        }; KEYPOINTS],
    })
}

/// A frame at step `k` with the wearer at metric `w` (the pose scaled by
/// `scale`, as a monocular SLAM map would be) and people at `ps`.
fn frame(k: u64, w: [f32; 2], scale: f32, ps: &[(u32, [f32; 2])]) -> Frame {
    let mut f = Frame::bare(
        1_000_000 + k * FRAME_US,
        pose(scale * w[0], scale * w[1], 0.0),
    );
    for &(id, p) in ps {
        if let Some(s) = seen(id, w, p) {
            let _ = f.people.push(s);
        }
    }
    f
}

/// The wearer walking at 1.2 m/s along z past a person standing at
/// (1.2, 9), poses scaled by `scale`: the people model's view of them after 4 s.
fn standing_person_seen_walking_past(scale: f32) -> egonav::forecast::TrackEstimate {
    let mut g = Guide::new(&planner()).with_goal([0.0, scale * 40.0]);
    let mut out = Events::new();
    for k in 0..60u64 {
        let w = [0.0, 1.2 * k as f32 * FRAME_US as f32 * 1e-6];
        let f = frame(k, w, scale, &[(7, [1.2, 9.0])]);
        g.on_frame(f.t_us, &f, Quality::GOOD, &mut out);
    }
    let all: Vec<_> = g.people().collect();
    assert_eq!(all.len(), 1, "{all:?}");
    all[0]
}

/// Before issue 24 a person's ground position was the metric ray added to
/// the SLAM position, so under a scale error s a standing person moved at
/// (s − 1) × the wearer's speed (0.42 m/s at 1.35 and 1.2 m/s). The people
/// model works relative to the wearer: the same walk under 1.35× gives the
/// same estimate as a metric one, and the person stands.
#[test]
fn a_standing_person_stands_under_a_slam_scale_error_of_1_35() {
    let metric = standing_person_seen_walking_past(1.0);
    let scaled = standing_person_seen_walking_past(1.35);
    for e in [metric, scaled] {
        let v = e.vel[0].hypot(e.vel[1]);
        assert!(
            v < 0.15,
            "a standing person appears to move at {v:.2} m/s: {e:?}"
        );
    }
    let d = (metric.pos[0] - scaled.pos[0]).hypot(metric.pos[1] - scaled.pos[1]);
    assert!(
        d < 0.02,
        "scale moved the estimate by {d} m: {metric:?} / {scaled:?}"
    );
    // Where they are: 9 − 4.7 m ahead, 1.2 m right.
    assert!(
        (scaled.pos[0] - 1.2).abs() < 0.3 && (scaled.pos[1] - 4.3).abs() < 0.5,
        "{scaled:?}"
    );
}

/// Three observed ticks walking straight ahead at 1 m/s (the forecast only
/// judges the input with a goal).
fn walk_input(t0: u64) -> ModelInput {
    let mut i = ModelInput::zeroed(3, 7, 0.5);
    i.t0_us = t0;
    for k in 0..3 {
        i.y[k] = [0.0, 0.0, 0.5 * k as f32, 0.0, 0.0, 0.0, 1.0];
    }
    i
}

/// A path on at 1 m/s from the last tick.
fn path_ahead() -> Path {
    let mut p = Path {
        len: 7,
        ..Path::default()
    };
    for k in 0..7 {
        p.poses[k] = [0.0, 0.0, 1.0 + 0.5 * (k + 1) as f32, 0.0, 0.0, 0.0, 1.0];
    }
    p
}

/// A standing wearer, the goal straight ahead, a row of people standing
/// 1.2 m in front across the whole fan of directions: WAIT, never a
/// direction into them; once they have gone, a direction again.
#[test]
fn a_standing_wearer_is_held_not_cued_into_people() {
    let mut out = Events::new();
    let row: Vec<(u32, [f32; 2])> = (0..5).map(|i| (i, [-1.0 + 0.5 * i as f32, 1.4])).collect();
    let mut g = Guide::new(&planner()).with_goal([0.0, 30.0]);
    let mut waited = false;
    for k in 0..100u64 {
        let ps: &[(u32, [f32; 2])] = if k < 50 { &row } else { &[] };
        let f = frame(k, [0.0, 0.0], 1.0, ps);
        g.on_frame(f.t_us, &f, Quality::GOOD, &mut out);
        if k % 7 == 0 {
            // Good predictions, so nothing but the planner keeps a direction off.
            g.on_prediction(f.t_us, &walk_input(f.t_us), Some(&path_ahead()), &mut out);
        }
        let s = g.state();
        if (25..50).contains(&k) {
            assert!(
                !s.is_directional(),
                "frame {k}: cued {s:?} at {:?}° into the row",
                g.bearing_deg()
            );
            waited |= s == CueState::Wait;
        }
        // They coast for 2 s after leaving the view.
        if k >= 95 {
            assert!(
                s.is_directional() || s == CueState::Uncertain,
                "frame {k}: {s:?}"
            );
        }
    }
    assert!(waited, "the standing wearer must be held (WAIT)");
}

/// A wearer walking at a row of people standing across their way, with no
/// prediction ever (the guide is in FAIL; no bend off the goal, so no
/// direction is a way round): the planner's STOP comes from the frames
/// alone and is shown in FAIL.
#[test]
fn stop_comes_from_frames_alone_in_fail() {
    let cfg = CueConfig {
        goal_bend_deg: 0.0,
        ..planner()
    };
    let mut g = Guide::new(&cfg).with_goal([0.0, 30.0]);
    let mut out = Events::new();
    let row: Vec<(u32, [f32; 2])> = (0..5).map(|i| (i, [-2.0 + 1.0 * i as f32, 6.0])).collect();
    let mut stopped = None;
    for k in 0..60u64 {
        let w = [0.0, 1.2 * k as f32 * FRAME_US as f32 * 1e-6];
        let f = frame(k, w, 1.0, &row);
        g.on_frame(f.t_us, &f, Quality::GOOD, &mut out);
        if g.state() == CueState::Stop {
            stopped = Some(w[1]);
            break;
        }
        assert_eq!(g.state(), CueState::Fail, "frame {k}");
    }
    let z = stopped.expect("STOP before reaching the row");
    // Reaction (0.7 s) and braking (0.36 m) at 1.2 m/s still end clear of
    // the row: bodies touch at 0.5 m.
    assert!(
        6.0 - z - 0.84 - 0.36 > 0.5,
        "STOP at {z:.2} m, too late for a row at 6 m"
    );
}

/// A frame whose pose is unusable places nobody on the ground: the
/// looming still STOPs for a person approaching fast.
#[test]
fn looming_stops_for_a_person_without_a_ground_position() {
    let mut g = Guide::new(&planner()).with_goal([0.0, 30.0]);
    let mut out = Events::new();
    let mut stopped = false;
    for k in 0..30u64 {
        let t = k as f32 * FRAME_US as f32 * 1e-6;
        // Someone walking at the standing wearer at 1.5 m/s from 5 m.
        let f = frame(k, [0.0, 0.0], 1.0, &[(3, [0.0, 5.0 - 1.5 * t])]);
        g.on_frame(f.t_us, &f, Quality(Quality::LOST), &mut out);
        stopped |= g.state() == CueState::Stop;
    }
    assert!(stopped, "looming must STOP without a usable pose");
}

/// Without a goal the planner watches the wearer's own walk: walking on
/// into someone standing ahead is warned of (STOP or BEAR), walking past
/// someone well to the side is not.
#[test]
fn without_a_goal_a_walk_into_someone_is_warned_of() {
    let run = |p: [f32; 2]| {
        let mut g = Guide::new(&planner());
        let mut out = Events::new();
        let mut warned = false;
        for k in 0..60u64 {
            let w = [0.0, 1.2 * k as f32 * FRAME_US as f32 * 1e-6];
            let f = frame(k, w, 1.0, &[(5, p)]);
            g.on_frame(f.t_us, &f, Quality::GOOD, &mut out);
            if k % 7 == 0 {
                // The forecast: straight on, as the wearer walks.
                g.on_prediction(f.t_us, &walk_input(f.t_us), Some(&path_ahead()), &mut out);
            }
            warned |= matches!(g.state(), CueState::Stop | CueState::Bear | CueState::Turn);
        }
        warned
    };
    assert!(run([0.0, 7.0]), "walking into someone standing ahead");
    assert!(
        !run([3.0, 7.0]),
        "a person 3 m to the side is no reason to warn"
    );
}

/// The warning mode gives no direction of its own: with nobody around, a
/// wearer walking on their own intent, or standing still, feels silence
/// (ON), never a hold (WAIT "standing still", UNCERTAIN "no direction")
/// that would keep them standing, nor a BEAR along the forecast.
#[test]
fn without_a_goal_and_nobody_near_the_planner_is_silent() {
    for speed in [1.2f32, 0.0] {
        let mut g = Guide::new(&planner());
        let mut out = Events::new();
        for k in 0..90u64 {
            let w = [0.0, speed * k as f32 * FRAME_US as f32 * 1e-6];
            let f = frame(k, w, 1.0, &[]);
            g.on_frame(f.t_us, &f, Quality::GOOD, &mut out);
            if k % 7 == 0 {
                let mut input = walk_input(f.t_us);
                let mut path = path_ahead();
                if speed == 0.0 {
                    input.y.iter_mut().for_each(|y| y[2] = 0.0);
                    path.poses.iter_mut().for_each(|p| p[2] = 0.0);
                }
                g.on_prediction(f.t_us, &input, Some(&path), &mut out);
            }
            if k >= 45 {
                assert_eq!(g.state(), CueState::On, "speed {speed}, frame {k}");
            }
        }
    }
}

/// A path on at 1 m/s from the last tick, `theta` radians right of straight on.
fn path_towards(theta: f32) -> Path {
    let mut p = path_ahead();
    for k in 0..7 {
        let d = 0.5 * (k + 1) as f32;
        p.poses[k][0] = d * theta.sin();
        p.poses[k][2] = 1.0 + d * theta.cos();
    }
    p
}

/// Without a goal the warning mode checks the way the forecast says the
/// wearer is walking, not only the way the frame poses moved: walking on
/// into someone standing 11 m ahead is warned of while the forecast goes
/// straight on, and not when the forecast turns the wearer 50° away from
/// them. (So a forecaster that knows where the wearer turns changes the
/// warnings.) The rollout keeps the wearer on the poses' way for the
/// reaction delay before the turn, so the person stands far enough ahead
/// for a turn begun that late to pass them.
#[test]
fn without_a_goal_the_forecast_way_is_the_one_checked() {
    let run = |theta_deg: f32| {
        let mut g = Guide::new(&planner());
        let mut out = Events::new();
        let mut warned = false;
        for k in 0..90u64 {
            let w = [0.0, 1.2 * k as f32 * FRAME_US as f32 * 1e-6];
            let f = frame(k, w, 1.0, &[(5, [0.0, 11.0])]);
            g.on_frame(f.t_us, &f, Quality::GOOD, &mut out);
            if k % 7 == 0 {
                let path = path_towards(theta_deg.to_radians());
                g.on_prediction(f.t_us, &walk_input(f.t_us), Some(&path), &mut out);
            }
            warned |= matches!(g.state(), CueState::Stop | CueState::Bear | CueState::Turn);
        }
        warned
    };
    assert!(run(0.0), "the forecast walks on into them");
    assert!(!run(-50.0), "the forecast turns away from them");
}

/// With a goal, a goal-aware forecast's way is one more candidate: a person
/// standing in the way 9 m ahead, the goal beyond them (the test in
/// `guide::planner` judges the candidate itself). Of the directions
/// round them, the forecast's (20° left, off the 15° steps) is taken when
/// the path says it was made towards the goal, and never when the same path
/// comes from a forecaster that knows no goal.
#[test]
fn with_a_goal_the_way_a_goal_aware_forecast_takes_is_walked_where_clear() {
    let run = |toward_goal: bool| {
        let mut g = Guide::new(&planner()).with_goal([0.0, 40.0]);
        let mut out = Events::new();
        let mut bearings = Vec::new();
        for k in 0..45u64 {
            let w = [0.0, 1.2 * k as f32 * FRAME_US as f32 * 1e-6];
            let f = frame(k, w, 1.0, &[(5, [0.0, 9.0])]);
            g.on_frame(f.t_us, &f, Quality::GOOD, &mut out);
            if k % 7 == 0 {
                let mut path = path_towards(-20f32.to_radians());
                path.toward_goal = toward_goal;
                g.on_prediction(f.t_us, &walk_input(f.t_us), Some(&path), &mut out);
            }
            // Once the planner has a direction, and before the person is
            // so near that 20° passes them too closely (then 30° is taken).
            if (28..40).contains(&k) {
                bearings.push(g.bearing_deg());
            }
        }
        bearings
    };
    let near = |b: &Option<f32>| b.is_some_and(|b| (b + 20.0).abs() < 2.0);
    let sighted = run(true);
    assert!(sighted.iter().all(near), "{sighted:?}");
    let plain = run(false);
    assert!(!plain.iter().any(near), "{plain:?}");
}
