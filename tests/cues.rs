//! The cue state machine on scripted inputs with a virtual clock: every
//! transition of `docs/cues.md`, its hysteresis and timing, and the
//! JSON lines format. Timestamps are chosen so expected event times are exact.

use egonav::frame::validate::Quality;
use egonav::frame::{
    DEPTH_NONE, Frame, KEYPOINTS, Keypoint, Person, Scene, SceneMap, SemanticClass, TrackState,
    WearerPose,
};
use egonav::geom::yaw_rotation;
use egonav::guide::{CueConfig, CueEvent, CueState, Events, Guide};
use egonav::output::{CueSink, JsonLines};
use egonav::predict::{ModelInput, Path};

const S: u64 = 1_000_000;
/// Frame period of the scripts (10 Hz) and prediction period (2 Hz).
const FRAME: u64 = 100_000;
const PRED: u64 = 500_000;

fn ms(x: u64) -> u64 {
    x * 1000
}

/// No smoothing, so a scripted bearing is the bearing the guide sees.
fn cfg() -> CueConfig {
    CueConfig {
        bearing_smoothing: 1.0,
        ..CueConfig::default()
    }
}

fn pose(yaw_deg: f32) -> WearerPose {
    let q = yaw_rotation(yaw_deg.to_radians());
    WearerPose {
        position: [0.0; 3],
        orientation: [q.i, q.j, q.k, q.w],
        state: TrackState::Tracking,
    }
}

fn bare(t: u64) -> Frame {
    Frame::bare(t, pose(0.0))
}

/// Three observed ticks walking straight ahead at 1 m/s.
fn walk_input(t0: u64) -> ModelInput {
    let mut i = ModelInput::zeroed(3, 7, 0.5);
    i.t0_us = t0;
    for k in 0..3 {
        i.y[k] = [0.0, 0.0, 0.5 * k as f32, 0.0, 0.0, 0.0, 1.0];
    }
    i
}

/// A straight path from the wearer now (z = 1 in the first pose's frame)
/// towards `bearing_deg` at `speed` m/s.
fn path_toward(bearing_deg: f32, speed: f32) -> Path {
    let b = bearing_deg.to_radians();
    let mut p = Path {
        len: 7,
        ..Path::default()
    };
    for k in 0..7 {
        let d = speed * 0.5 * (k + 1) as f32;
        p.poses[k] = [d * b.sin(), 0.0, 1.0 + d * b.cos(), 0.0, 0.0, 0.0, 1.0];
    }
    p
}

fn person(id: u32, cx: f32, h: f32) -> Person {
    let w = h / 3.0;
    Person {
        track_id: id,
        center: [cx, 135.0],
        bbox: [cx - w / 2.0, 135.0 - h / 2.0, cx + w / 2.0, 135.0 + h / 2.0],
        keypoints: [Keypoint {
            x: 0.0,
            y: 0.0,
            conf: 0.0,
        }; KEYPOINTS],
    }
}

/// A 48 × 27 depth map with no returns except `depth_m` at the given columns
/// of the lower half.
fn depth_map(cols: core::ops::Range<usize>, depth_m: f32) -> Scene {
    let (w, h) = (48usize, 27usize);
    let mut cells = heapless::Vec::new();
    for row in 0..h {
        for col in 0..w {
            let v = if row >= h / 2 && cols.contains(&col) {
                (depth_m / 0.1).round() as u8
            } else {
                DEPTH_NONE
            };
            cells.push(v).unwrap();
        }
    }
    Scene::Map(SceneMap {
        width: w as u8,
        height: h as u8,
        cells,
    })
}

/// A guide with the events it emitted.
struct Rig {
    g: Guide,
    ev: Vec<CueEvent>,
}

impl Rig {
    fn new(cfg: &CueConfig) -> Self {
        Rig {
            g: Guide::new(cfg),
            ev: Vec::new(),
        }
    }
    fn take(&mut self, out: Events) {
        for e in out {
            // Only the bearing states point anywhere, in every test.
            assert_eq!(
                e.state.is_directional(),
                e.bearing_deg.is_some(),
                "bearing rule broken by {e:?}"
            );
            self.ev.push(e);
        }
    }
    fn frame_q(&mut self, f: &Frame, q: Quality) {
        let mut out = Events::new();
        self.g.on_frame(f.t_us, f, q, &mut out);
        self.take(out);
    }
    fn frame(&mut self, f: &Frame) {
        self.frame_q(f, Quality::GOOD);
    }
    fn pred_with(&mut self, t: u64, input: &ModelInput, path: Option<&Path>) {
        let mut out = Events::new();
        self.g.on_prediction(t, input, path, &mut out);
        self.take(out);
    }
    fn pred(&mut self, t: u64, bearing_deg: f32) {
        self.pred_with(t, &walk_input(t), Some(&path_toward(bearing_deg, 1.0)));
    }
    fn tick(&mut self, t: u64) {
        let mut out = Events::new();
        self.g.on_time(t, &mut out);
        self.take(out);
    }
    /// Frames at 10 Hz and predictions at 2 Hz over `[from, to)`.
    fn script(
        &mut self,
        from: u64,
        to: u64,
        mut frame: impl FnMut(u64) -> Frame,
        mut pred: impl FnMut(&mut Rig, u64),
    ) {
        let mut t = from;
        while t < to {
            let f = frame(t);
            self.frame(&f);
            if t.is_multiple_of(PRED) {
                pred(self, t);
            }
            t += FRAME;
        }
    }
    /// Walking with a scripted bearing and nothing else in view.
    fn walk(&mut self, from: u64, to: u64, bearing: impl Fn(u64) -> f32) {
        self.script(from, to, bare, |r, t| r.pred(t, bearing(t)));
    }
    fn after(&self, t: u64) -> Vec<CueEvent> {
        self.ev.iter().copied().filter(|e| e.t_us >= t).collect()
    }
}

/// Walking straight from t = 0: leaves FAIL at exactly 1 s into ON.
fn booted(cfg: &CueConfig) -> Rig {
    let mut r = Rig::new(cfg);
    r.walk(0, S, |_| 0.0);
    r.tick(S);
    assert_eq!(r.g.state(), CueState::On, "boot: {:?}", r.ev);
    assert_eq!(r.ev.len(), 1);
    assert_eq!(r.ev[0].t_us, S);
    r
}

// ---- FAIL ----

#[test]
fn starts_in_fail_and_frames_alone_do_not_leave_it() {
    let mut r = Rig::new(&cfg());
    assert_eq!(r.g.state(), CueState::Fail);
    assert_eq!(r.g.bearing_deg(), None);
    r.script(0, 3 * S, bare, |_, _| {});
    r.tick(3 * S);
    assert!(r.ev.is_empty(), "{:?}", r.ev);
    assert_eq!(r.g.state(), CueState::Fail);
}

#[test]
fn leaving_fail_needs_one_second_of_valid_input() {
    let mut r = Rig::new(&cfg());
    r.walk(0, ms(900) + 1, |_| 0.0);
    r.tick(ms(999));
    assert!(r.ev.is_empty(), "left FAIL early: {:?}", r.ev);
    r.tick(5 * S / 4);
    assert_eq!(r.ev.len(), 1);
    assert_eq!(r.ev[0].t_us, S, "left FAIL at {}", r.ev[0].t_us);
    assert_eq!(r.ev[0].state, CueState::On);
}

#[test]
fn fail_exactly_one_second_after_the_last_input() {
    let mut r = booted(&cfg());
    r.walk(S, 5 * S, |_| 0.0);
    r.frame(&bare(5 * S));
    r.pred(5 * S, 0.0);
    r.tick(6 * S - 1);
    assert!(r.after(2 * S).is_empty(), "{:?}", r.ev);
    // Called late: the event still carries the exact expiry time.
    r.tick(7 * S + ms(300));
    let ev = r.after(2 * S);
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!(ev[0].state, CueState::Fail);
    assert_eq!(ev[0].t_us, 6 * S);
    assert_eq!(ev[0].reason, "no input");
    assert_eq!(ev[0].bearing_deg, None);
}

#[test]
fn fail_when_predictions_stop_even_though_frames_continue() {
    let mut r = booted(&cfg());
    r.walk(S, 3 * S + 1, |_| 0.0); // last prediction at 3.0 s
    r.script(3 * S + FRAME, 6 * S, bare, |_, _| {});
    let ev = r.after(2 * S);
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!((ev[0].state, ev[0].t_us), (CueState::Fail, 4 * S));
    assert_eq!(ev[0].reason, "no predictions");
}

#[test]
fn recovery_from_fail_restarts_when_input_stalls_again() {
    let mut r = booted(&cfg());
    r.walk(S, 2 * S, |_| 0.0);
    r.tick(4 * S); // FAIL at 2.5 s (last prediction 1.5 s)
    assert_eq!(r.g.state(), CueState::Fail);
    // Frames resume with a single prediction: never 1 s of valid input.
    r.pred(5 * S, 0.0);
    r.script(5 * S, 8 * S, bare, |_, _| {});
    assert_eq!(r.g.state(), CueState::Fail, "{:?}", r.ev);
    // Both streams for 1 s: leaves at exactly 9.0 s.
    r.walk(8 * S, 10 * S, |_| 0.0);
    let ev = r.after(3 * S);
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!((ev[0].state, ev[0].t_us), (CueState::On, 9 * S));
}

// ---- Zones and hysteresis ----

#[test]
fn on_zone_enter_below_10_leave_above_20() {
    let mut r = booted(&cfg());
    r.walk(S, 3 * S, |_| 15.0);
    r.walk(3 * S, 5 * S, |_| -19.5);
    assert!(r.after(2 * S).is_empty(), "ON left inside 20°: {:?}", r.ev);
    // 21° leaves ON; 5.0 s is a pulse boundary of ON (entered at 1.0 s).
    r.walk(5 * S, 8 * S, |t| if t < 6 * S { 21.0 } else { 15.0 });
    let ev = r.after(2 * S);
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!((ev[0].state, ev[0].t_us), (CueState::Bear, 5 * S));
    assert!(ev[0].bearing_deg.unwrap() > 20.0);
    // 15° is inside the hysteresis band: still BEAR. Below 10° re-enters ON,
    // after the 1 s lowering hold, on a BEAR pulse boundary.
    r.walk(8 * S, 11 * S, |_| 9.0);
    let ev = r.after(6 * S);
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!((ev[0].state, ev[0].t_us), (CueState::On, 9 * S));
}

#[test]
fn bear_turn_back_zones_and_back_hysteresis() {
    let mut r = booted(&cfg());
    r.walk(S, 3 * S, |_| -30.0);
    r.walk(3 * S, 5 * S, |_| -60.0);
    r.walk(5 * S, 7 * S, |_| -120.0);
    let states: Vec<_> = r.ev[1..].iter().map(|e| e.state).collect();
    assert_eq!(
        states,
        [CueState::Bear, CueState::Turn, CueState::Back],
        "{:?}",
        r.ev
    );
    assert!(r.ev[1..].iter().all(|e| e.bearing_deg.unwrap() < 0.0));
    // 105° is above the BACK leave edge (100°): no change for 3 s.
    r.walk(7 * S, 10 * S, |_| -105.0);
    assert!(r.after(7 * S).is_empty(), "{:?}", r.after(7 * S));
    // 95° leaves BACK for TURN after the hold, on a 2 s BACK boundary:
    // BACK entered at 5.0 s, lowering since 10.0 s, due 11.0 s -> 11.0 s.
    r.walk(10 * S, 13 * S, |_| -95.0);
    let ev = r.after(7 * S);
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!((ev[0].state, ev[0].t_us), (CueState::Turn, 11 * S));
}

#[test]
fn raising_urgency_lands_on_the_next_pulse_not_later() {
    let mut r = booted(&cfg());
    r.walk(S, 3 * S, |_| 30.0); // BEAR from 2.0 s: boundaries on whole seconds
    r.walk(3 * S, ms(3500), |_| 30.0);
    r.walk(ms(3500), 6 * S, |_| 60.0);
    let ev = r.after(ms(3500));
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!(ev[0].state, CueState::Turn);
    assert_eq!(
        ev[0].t_us,
        4 * S,
        "a raise waits only for the pulse boundary"
    );
}

#[test]
fn lowering_urgency_needs_one_second_in_the_new_zone() {
    let mut r = booted(&cfg());
    r.walk(S, 3 * S, |_| 60.0); // TURN from 2.0 s (the first ON pulse ends)
    // A 0.5 s dip into BEAR is ignored.
    r.walk(3 * S, ms(3500), |_| 30.0);
    r.walk(ms(3500), 5 * S, |_| 60.0);
    assert!(r.after(2 * S + 1).is_empty(), "{:?}", r.after(2 * S + 1));
    // Sustained BEAR from 5.5 s: not before 6.5 s, then at the boundary 7.0 s.
    r.walk(5 * S, ms(5500), |_| 60.0);
    r.walk(ms(5500), 9 * S, |_| 30.0);
    let ev = r.after(2 * S + 1);
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!(ev[0].state, CueState::Bear);
    assert!(ev[0].t_us >= ms(6500));
    assert_eq!(ev[0].t_us, 7 * S);
}

#[test]
fn no_flapping_when_the_bearing_dithers_around_20() {
    let mut r = booted(&cfg());
    let mut flip = false;
    r.script(S, 12 * S, bare, |r, t| {
        flip = !flip;
        r.pred(t, if flip { 19.0 } else { 21.0 });
    });
    let ev = r.after(2 * S);
    assert!(ev.len() <= 1, "flapping: {ev:?}");
    assert!(ev.iter().all(|e| e.state == CueState::Bear));
}

#[test]
fn no_flapping_when_the_bearing_dithers_around_45() {
    let mut r = booted(&cfg());
    r.walk(S, 2 * S, |_| 30.0);
    let mut flip = false;
    r.script(2 * S, 12 * S, bare, |r, t| {
        flip = !flip;
        r.pred(t, if flip { 44.0 } else { 46.0 });
    });
    let ev = r.after(2 * S + 1);
    assert!(ev.len() <= 1, "flapping: {ev:?}");
}

#[test]
fn side_change_within_bear_is_an_event() {
    let mut r = booted(&cfg());
    r.walk(S, 3 * S, |_| -30.0);
    r.walk(3 * S, 5 * S, |_| 30.0);
    let ev = r.after(ms(2500));
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!(ev[0].state, CueState::Bear);
    assert_eq!(ev[0].t_us, 3 * S);
    assert!(ev[0].bearing_deg.unwrap() > 0.0);
    assert_eq!(ev[0].reason, "bearing side changed");
}

#[test]
fn a_target_straight_behind_does_not_flip_sides() {
    let mut r = booted(&cfg());
    r.walk(S, 3 * S, |_| 170.0);
    let n = r.ev.len();
    let mut flip = false;
    r.script(3 * S, 10 * S, bare, |r, t| {
        flip = !flip;
        r.pred(t, if flip { 178.0 } else { -178.0 });
    });
    assert_eq!(r.ev.len(), n, "{:?}", r.ev);
    assert_eq!(r.g.state(), CueState::Back);
}

#[test]
fn smoothing_averages_bearings_on_the_circle() {
    let mut r = Rig::new(&CueConfig {
        bearing_smoothing: 0.5,
        ..CueConfig::default()
    });
    r.walk(0, S, |_| 170.0);
    r.tick(S);
    r.pred(S, -170.0);
    // A linear average of 170 and -170 would be 0 (straight ahead).
    let b = r.g.bearing_deg().unwrap();
    assert!(b.abs() > 179.0, "bearing {b}");
}

#[test]
fn wearer_rotation_between_predictions_is_subtracted() {
    let mut r = booted(&cfg());
    r.walk(S, 2 * S, |_| 30.0);
    assert!((r.g.bearing_deg().unwrap() - 30.0).abs() < 0.1);
    let mut f = bare(2 * S);
    f.pose = pose(25.0);
    r.frame(&f);
    let b = r.g.bearing_deg().unwrap();
    assert!((b - 5.0).abs() < 0.1, "bearing {b}");
}

// ---- STOP ----

/// A person walking towards the wearer at 1.5 m/s from 6 m, starting at 2 s:
/// box height 200 px / distance, so time to contact drops below 2 s at 4 s.
fn approaching(cx: f32) -> impl FnMut(u64) -> Frame {
    move |t| {
        let mut f = bare(t);
        if t >= 2 * S {
            let d = 6.0 - 1.5 * (t - 2 * S) as f32 * 1e-6;
            f.people.push(person(7, cx, 200.0 / d.max(0.5))).unwrap();
        }
        f
    }
}

#[test]
fn stop_for_a_person_on_a_collision_course() {
    let mut r = booted(&cfg());
    r.script(S, 5 * S, approaching(240.0), |r, t| r.pred(t, 0.0));
    let ev = r.after(2 * S);
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!(ev[0].state, CueState::Stop);
    assert_eq!(ev[0].reason, "person approaching");
    assert_eq!(ev[0].bearing_deg, None);
    assert!(
        ev[0].t_us >= ms(3800) && ev[0].t_us <= ms(4200),
        "STOP at {}",
        ev[0].t_us
    );
}

/// A person approaching at 1.5 m/s from 6 m whose path is `lateral_m` to the
/// side of the wearer's (pinhole at fx 138.6, the default camera).
fn passing(lateral_m: f32) -> impl FnMut(u64) -> Frame {
    move |t| {
        let mut f = bare(t);
        if t >= 2 * S {
            let d = (6.0 - 1.5 * (t - 2 * S) as f32 * 1e-6).max(0.5);
            f.people
                .push(person(7, 240.0 + 138.6 * lateral_m / d, 200.0 / d))
                .unwrap();
        }
        f
    }
}

#[test]
fn no_stop_for_a_person_passing_at_one_and_a_half_metres() {
    for side in [-1.5, 1.5] {
        let mut r = booted(&cfg());
        // Until 4.9 s: the person is 0.9 m away, still in view, and about to pass.
        r.script(S, 4_900_000, passing(side), |r, t| r.pred(t, 0.0));
        assert!(r.after(2 * S).is_empty(), "{side}: {:?}", r.after(2 * S));
    }
}

#[test]
fn stop_at_least_two_seconds_before_contact_at_any_walking_closing_speed() {
    // Closing speeds from a slow approach to both walking briskly at each other.
    for closing in [1.0f32, 1.5, 2.0, 2.7] {
        let start = 2 * S;
        let d0 = 8.0f32;
        let contact = start + (d0 / closing * 1e6) as u64;
        let frames = move |t: u64| {
            let mut f = bare(t);
            if t >= start {
                let d = d0 - closing * (t - start) as f32 * 1e-6;
                f.people.push(person(7, 240.0, 200.0 / d.max(0.3))).unwrap();
            }
            f
        };
        let mut r = booted(&cfg());
        r.script(S, contact, frames, |r, t| r.pred(t, 0.0));
        let stop = r
            .after(2 * S)
            .into_iter()
            .find(|e| e.state == CueState::Stop)
            .unwrap_or_else(|| panic!("{closing} m/s: no STOP"));
        assert!(
            stop.t_us + 2 * S <= contact,
            "{closing} m/s: STOP at {} for contact at {contact}",
            stop.t_us
        );
    }
}

#[test]
fn a_path_that_jumps_away_from_constant_velocity_is_uncertain() {
    let mut r = booted(&cfg());
    // Walking ahead at 1 m/s, the path reverses at once at 2.5 m/s: a
    // plausible speed, but its first step is 1.75 m from the momentum's.
    let jump = path_toward(180.0, 2.5);
    r.script(S, 2 * S + 1, bare, |r, t| {
        r.pred_with(t, &walk_input(t), Some(&jump))
    });
    let ev = r.after(S + PRED);
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!(ev[0].state, CueState::Uncertain);
    assert_eq!(ev[0].reason, "disagrees with constant velocity");
    assert_eq!(ev[0].bearing_deg, None);
    // The same turn made gradually is trusted.
    let mut r = booted(&cfg());
    r.walk(S, 3 * S, |_| 40.0);
    assert!(r.after(S).iter().all(|e| e.state != CueState::Uncertain));
}

#[test]
fn stop_for_a_person_converging_at_a_constant_bearing_off_centre() {
    // Constant bearing, decreasing range: a collision course even at the image edge.
    let mut r = booted(&cfg());
    r.script(S, 5 * S, approaching(30.0), |r, t| r.pred(t, 0.0));
    let ev = r.after(2 * S);
    assert!(ev.iter().any(|e| e.state == CueState::Stop), "{ev:?}");
}

#[test]
fn no_stop_for_a_centred_person_who_is_not_approaching() {
    let mut r = booted(&cfg());
    let mut k = 0u32;
    let jitter = move |t: u64| {
        k += 1;
        let mut f = bare(t);
        let h = 120.0 + if k.is_multiple_of(2) { 3.0 } else { -3.0 };
        f.people.push(person(3, 240.0, h)).unwrap();
        f
    };
    r.script(S, 6 * S, jitter, |r, t| r.pred(t, 0.0));
    assert!(r.after(2 * S).is_empty(), "{:?}", r.after(2 * S));
}

#[test]
fn stop_for_an_obstacle_at_one_metre_and_clear_after_one_second() {
    let mut r = booted(&cfg());
    let obstacle = |t: u64| {
        let mut f = bare(t);
        if (2 * S..=3 * S).contains(&t) {
            f.depth = depth_map(20..28, 1.0);
        } else {
            f.depth = depth_map(20..28, 4.0);
        }
        f
    };
    r.script(S, 6 * S, obstacle, |r, t| r.pred(t, 0.0));
    let ev = r.after(2 * S);
    assert_eq!(ev.len(), 2, "{ev:?}");
    assert_eq!((ev[0].state, ev[0].t_us), (CueState::Stop, 2 * S));
    assert_eq!(ev[0].reason, "obstacle ahead");
    assert_eq!(ev[0].bearing_deg, None);
    // Last hazard frame at 3.0 s: clear for 1 s.
    assert_eq!((ev[1].state, ev[1].t_us), (CueState::On, 4 * S));
}

#[test]
fn no_stop_for_depth_off_centre_far_or_on_the_floor() {
    let mut r = booted(&cfg());
    let scene = |t: u64| {
        let mut f = bare(t);
        f.depth = match (t / S) % 3 {
            0 => depth_map(0..6, 1.0),   // close, but at the side
            1 => depth_map(18..30, 2.0), // ahead, but beyond 1.5 m
            _ => {
                // Close ahead, but the semantic map says it is floor.
                let Scene::Map(mut sem) = depth_map(0..48, 0.0) else {
                    unreachable!()
                };
                for c in sem.cells.iter_mut() {
                    *c = SemanticClass::Floor as u8;
                }
                f.semantics = Scene::Map(sem);
                depth_map(0..48, 1.0)
            }
        };
        f
    };
    r.script(S, 7 * S, scene, |r, t| r.pred(t, 0.0));
    assert!(r.after(2 * S).is_empty(), "{:?}", r.after(2 * S));
}

#[test]
fn stop_shows_through_a_fail_of_predictions_but_not_of_frames() {
    let mut r = booted(&cfg());
    let mut f = bare(2 * S);
    f.depth = depth_map(20..28, 0.5);
    r.walk(S, 2 * S, |_| 0.0);
    r.frame(&f);
    assert_eq!(r.g.state(), CueState::Stop);
    r.tick(10 * S);
    assert_eq!(r.g.state(), CueState::Fail);
    // Predictions stop at 1.5 s, so the guide fails at 2.5 s; the frame of
    // 2.0 s is still fresh and its hazard holds STOP until 3.0 s, when the
    // frames too are 1 s old: then FAIL, and nothing before.
    let ev = r.after(ms(2001));
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!((ev[0].state, ev[0].t_us), (CueState::Fail, ms(3000)));
}

#[test]
fn a_stop_is_shown_before_the_first_prediction() {
    // Frames with an obstacle ahead from the start: no prediction yet (FAIL),
    // but the hazard comes from the frames and is shown at once.
    let mut r = Rig::new(&cfg());
    let mut f = bare(S / 2);
    f.depth = depth_map(20..28, 0.5);
    r.frame(&f);
    assert_eq!(r.g.state(), CueState::Stop);
}

// ---- UNCERTAIN ----

#[test]
fn uncertain_after_two_bad_predictions_not_one_and_back_after_two_good() {
    let mut r = booted(&cfg());
    let plan = |t: u64| match t / PRED {
        4 => false,     // 2.0 s: one bad
        6 | 7 => false, // 3.0, 3.5 s: two bad
        _ => true,
    };
    r.script(S, 6 * S, bare, |r, t| {
        let p = path_toward(0.0, 1.0);
        r.pred_with(t, &walk_input(t), plan(t).then_some(&p));
    });
    let ev = r.after(2 * S);
    assert_eq!(ev.len(), 2, "{ev:?}");
    assert_eq!((ev[0].state, ev[0].t_us), (CueState::Uncertain, ms(3500)));
    assert_eq!(ev[0].reason, "prediction failed");
    assert_eq!(ev[0].bearing_deg, None);
    assert_eq!((ev[1].state, ev[1].t_us), (CueState::On, ms(4500)));
}

#[test]
fn degraded_input_makes_uncertain() {
    let mut r = booted(&cfg());
    r.script(S, 3 * S, bare, |r, t| {
        let mut i = walk_input(t);
        i.degraded_ticks = usize::from(t >= 2 * S);
        r.pred_with(t, &i, Some(&path_toward(0.0, 1.0)));
    });
    let ev = r.after(2 * S);
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!((ev[0].state, ev[0].t_us), (CueState::Uncertain, ms(2500)));
    assert_eq!(ev[0].reason, "degraded input");
}

#[test]
fn frames_with_an_unusable_pose_make_uncertain() {
    let mut r = booted(&cfg());
    r.walk(S, 2 * S, |_| 0.0);
    for k in 0..10 {
        let t = 2 * S + k * FRAME;
        r.frame_q(&bare(t), Quality(Quality::LOST));
        if t.is_multiple_of(PRED) {
            r.pred(t, 0.0);
        }
    }
    r.frame(&bare(3 * S));
    r.pred(3 * S, 0.0);
    assert_eq!(r.g.state(), CueState::Uncertain, "{:?}", r.ev);
}

#[test]
fn nan_and_absurd_paths_make_uncertain_without_panic() {
    let bad_paths: [fn() -> Path; 4] = [
        || {
            let mut p = path_toward(0.0, 1.0);
            p.poses[3][2] = f32::NAN;
            p
        },
        || {
            let mut p = path_toward(0.0, 1.0);
            p.poses[0][0] = f32::INFINITY;
            p
        },
        || path_toward(0.0, 8.0), // 8 m/s walking
        || Path {
            len: 99,
            ..Path::default()
        },
    ];
    for (k, bad) in bad_paths.iter().enumerate() {
        let mut r = booted(&cfg());
        r.script(S, 3 * S, bare, |r, t| {
            r.pred_with(t, &walk_input(t), Some(&bad()))
        });
        let ev = r.after(S + 1);
        assert_eq!(ev.len(), 1, "path {k}: {ev:?}");
        assert_eq!(ev[0].state, CueState::Uncertain, "path {k}");
        assert_eq!(ev[0].t_us, ms(1500), "path {k}");
    }
    // A non-finite observed pose and a zero quaternion, too.
    let mut r = booted(&cfg());
    r.script(S, 3 * S, bare, |r, t| {
        let mut i = walk_input(t);
        i.y[2] = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        i.t_obs = if t.is_multiple_of(S) { 3 } else { 0 };
        r.pred_with(t, &i, Some(&path_toward(0.0, 1.0)));
    });
    assert_eq!(r.g.state(), CueState::Uncertain);
}

// ---- WAIT ----

#[test]
fn wait_for_a_stationary_path_then_resume() {
    let mut r = booted(&cfg());
    r.script(S, 5 * S, bare, |r, t| {
        let speed = if t < 3 * S { 0.05 } else { 1.0 };
        r.pred_with(t, &walk_input(t), Some(&path_toward(60.0, speed)));
    });
    let ev = &r.ev[1..];
    assert_eq!(ev.len(), 2, "{ev:?}");
    assert_eq!((ev[0].state, ev[0].t_us), (CueState::Wait, S));
    assert_eq!(ev[0].bearing_deg, None);
    assert_eq!((ev[1].state, ev[1].t_us), (CueState::Turn, 3 * S));
}

// ---- Determinism and robustness ----

/// A scenario touching every state; `ticks` adds `on_time` calls between inputs.
fn scenario(ticks: bool) -> Vec<CueEvent> {
    let mut r = Rig::new(&cfg());
    let mut t = 0;
    while t < 20 * S {
        let gap = (6 * S..8 * S).contains(&t);
        if !gap {
            let mut f = bare(t);
            if (11 * S..12 * S).contains(&t) {
                f.depth = depth_map(20..28, 1.0);
            }
            r.frame(&f);
            if t.is_multiple_of(PRED) {
                let b = ((t / S) as f32 * 37.0) % 300.0 - 150.0;
                let p = path_toward(
                    b,
                    if (14 * S..15 * S).contains(&t) {
                        0.0
                    } else {
                        1.0
                    },
                );
                let ok = !(16 * S..17 * S).contains(&t);
                r.pred_with(t, &walk_input(t), ok.then_some(&p));
            }
        }
        if ticks {
            for k in 1..14 {
                r.tick(t + k * ms(7));
            }
        }
        t += FRAME;
    }
    r.tick(25 * S);
    r.ev
}

#[test]
fn events_do_not_depend_on_how_often_time_is_polled() {
    let a = scenario(false);
    let b = scenario(true);
    let seen: std::collections::HashSet<_> = a.iter().map(|e| e.state).collect();
    assert!(seen.len() >= 6, "scenario too tame: {a:?}");
    assert_eq!(a, b);
    // Every shown zone plays at least one full pulse before it changes.
    for w in a.windows(2) {
        if w[0].state.is_directional() && w[1].reason.starts_with("bearing") {
            assert!(w[1].t_us - w[0].t_us >= S, "zone held < 1 s: {w:?}");
        }
    }
}

#[test]
fn time_running_backwards_or_garbage_frames_do_not_panic() {
    let mut r = booted(&cfg());
    let mut f = bare(5 * S);
    f.people.push(person(1, f32::NAN, f32::INFINITY)).unwrap();
    f.depth = Scene::Map(SceneMap {
        width: 48,
        height: 27,
        cells: heapless::Vec::new(),
    });
    f.pose.orientation = [0.0; 4];
    r.frame(&f);
    r.frame(&bare(2 * S));
    r.tick(S);
    r.pred(S, f32::NAN);
    r.tick(u64::MAX);
    assert_eq!(r.g.state(), CueState::Fail);
}

// ---- Config ----

#[test]
fn config_defaults_are_the_spec_and_validate() {
    let c = CueConfig::default();
    assert_eq!(
        (
            c.on_axis_deg,
            c.on_axis_leave_deg,
            c.turn_deg,
            c.back_deg,
            c.back_leave_deg
        ),
        (10.0, 20.0, 45.0, 110.0, 100.0)
    );
    assert!(c.validate().is_ok());
    let parsed: CueConfig = toml::from_str("on_axis_deg = 15.0").unwrap();
    assert_eq!(parsed.on_axis_deg, 15.0);
    assert_eq!(parsed.stop_free_m, 1.5);
    assert!(toml::from_str::<CueConfig>("on_axis = 15.0").is_err());
    let bad = CueConfig {
        on_axis_leave_deg: 8.0,
        ..CueConfig::default()
    };
    assert_eq!(bad.validate().unwrap_err().key, "on_axis_leave_deg");
    let bad = CueConfig {
        bearing_smoothing: f32::NAN,
        ..CueConfig::default()
    };
    assert_eq!(bad.validate().unwrap_err().key, "bearing_smoothing");
}

#[test]
fn wider_on_axis_setting_is_honoured() {
    let mut r = Rig::new(&CueConfig {
        on_axis_deg: 18.0,
        ..cfg()
    });
    r.walk(0, S, |_| 15.0);
    r.tick(S);
    assert_eq!(r.g.state(), CueState::On);
    let mut r = Rig::new(&cfg());
    r.walk(0, S, |_| 15.0);
    r.tick(S);
    assert_eq!(r.g.state(), CueState::Bear);
}

// ---- JSON lines ----

#[test]
fn json_lines_format_exactly() {
    let mut buf = Vec::new();
    {
        let mut sink = JsonLines::new(&mut buf);
        sink.emit(&CueEvent {
            t_us: 12_345_678,
            state: CueState::Bear,
            bearing_deg: Some(-31.23),
            reason: "bearing zone changed",
            by: None,
        })
        .unwrap();
        sink.emit(&CueEvent {
            t_us: 5,
            state: CueState::Stop,
            bearing_deg: None,
            reason: "say \"stop\"",
            by: None,
        })
        .unwrap();
        sink.emit(&CueEvent {
            t_us: 3_000_000,
            state: CueState::On,
            bearing_deg: Some(-0.01),
            reason: "direction",
            by: None,
        })
        .unwrap();
        sink.flush().unwrap();
    }
    assert_eq!(
        String::from_utf8(buf).unwrap(),
        concat!(
            r#"{"t":12.345678,"state":"BEAR","bearing_deg":-31.2,"reason":"bearing zone changed"}"#,
            "\n",
            r#"{"t":0.000005,"state":"STOP","bearing_deg":null,"reason":"say \"stop\""}"#,
            "\n",
            r#"{"t":3.000000,"state":"ON","bearing_deg":0.0,"reason":"direction"}"#,
            "\n",
        )
    );
}

// ---- goal: a standing wearer is not started into someone ----

/// A row of five people 15° apart across the view, each walking at the
/// wearer at 0.5 m/s from 3 m, from 1.5 s on: with the goal's steering
/// bending up to 30°, every direction it could choose has someone in it.
/// Box height 360 px / distance puts the feet where the default chest
/// camera (1.3 m up, fy 138.6) sees a range equal to the distance.
fn a_row_approaching(t: u64) -> Frame {
    let mut f = bare(t);
    if t >= 1500 * ms(1) {
        let d = (3.0 - 0.5 * (t - 1500 * ms(1)) as f32 * 1e-6).max(1.5);
        for (k, b) in [0.0f32, -15.0, 15.0, -30.0, 30.0].iter().enumerate() {
            let cx = 240.0 + 138.6 * b.to_radians().tan();
            f.people.push(person(k as u32 + 1, cx, 360.0 / d)).unwrap();
        }
    }
    f
}

/// Standing (the poses do not move) with a goal 20 m ahead while the row
/// walks up: the events from 1.5 s to 8 s.
fn standing_before_a_row(start_hold_s: f32) -> Vec<CueEvent> {
    let cfg = CueConfig {
        start_hold_s,
        goal_bend_deg: 30.0,
        ..cfg()
    };
    let mut r = Rig {
        g: Guide::new(&cfg).with_goal([0.0, 20.0]),
        ev: Vec::new(),
    };
    r.script(0, 8 * S, a_row_approaching, |r, t| r.pred(t, 0.0));
    r.after(1500 * ms(1))
}

#[test]
fn a_standing_wearer_is_held_while_someone_in_the_cued_path_comes_closer() {
    let held = standing_before_a_row(0.5);
    let wait = held
        .iter()
        .position(|e| e.state == CueState::Wait && e.reason == "person in the way");
    let Some(wait) = wait else {
        panic!("no WAIT for the person in the way: {held:?}");
    };
    // Walking on at 1.2 m/s towards someone d away closing at 0.5 m/s is
    // within 2 s of contact from d = 3.4 m: the hold comes with the
    // looming's first fit (0.3 s of track) and a frame.
    assert!(held[wait].t_us <= 2 * S, "{held:?}");
    // Nothing points the wearer at the row while it comes (until 4.5 s).
    assert!(
        held[wait..]
            .iter()
            .all(|e| !e.state.is_directional() || e.t_us >= 4500 * ms(1)),
        "{held:?}"
    );
    // Without the hold the guide points the wearer on (and the STOP that
    // would follow a start comes too late to keep clear).
    let free = standing_before_a_row(0.0);
    assert!(free.iter().all(|e| e.state != CueState::Wait), "{free:?}");
}
