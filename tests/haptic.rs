//! Haptic patterns on the virtual clock: every state's pulse edges to the
//! microsecond (so to the millisecond of the spec), where they are felt on
//! the pair and on a belt, that STOP/UNCERTAIN/FAIL/WAIT never point, belt
//! blending and the quarter-spacing switch hysteresis, world-stable motors
//! when the wearer turns, and fading when frames stop.

use std::io;

use egonav::frame::validate::Quality;
use egonav::frame::{Frame, TrackState, WearerPose};
use egonav::geom::yaw_rotation;
use egonav::guide::{CueConfig, CueState, Events, Guide};
use egonav::output::{HapticConfig, HapticLayout};
use egonav::output::{HapticRenderer, MotorOut};
use egonav::predict::{ModelInput, Path};

const MS: u64 = 1000;
const S: u64 = 1_000_000;
/// Pattern start, deliberately off any 10 ms grid.
const T0: u64 = 1_234_567;

#[derive(Default)]
struct Rec {
    frames: Vec<(u64, Vec<f32>)>,
}

impl MotorOut for Rec {
    fn set(&mut self, t: u64, levels: &[f32]) -> io::Result<()> {
        self.frames.push((t, levels.to_vec()));
        Ok(())
    }
}

fn pair() -> HapticConfig {
    HapticConfig {
        layout: HapticLayout::Pair,
        motors: 2,
        intensity: 1.0,
        tick_hz: 100.0,
        blend: true,
        on_tick: false,
        pwm: None,
    }
}

fn belt(n: u32, blend: bool) -> HapticConfig {
    HapticConfig {
        layout: HapticLayout::Belt,
        motors: n,
        blend,
        ..pair()
    }
}

/// Plays `state` from `T0` for `dur`, advancing in 33 ms steps like a 30 Hz camera.
fn play(cfg: &HapticConfig, state: CueState, bearing: Option<f32>, dur: u64) -> Rec {
    let mut r = HapticRenderer::new(cfg);
    let mut rec = Rec::default();
    r.on_event(T0, state, bearing, &mut rec).unwrap();
    let mut t = T0;
    while t < T0 + dur {
        t = (t + 33 * MS).min(T0 + dur);
        r.advance(t, bearing, Some(t), &mut rec).unwrap();
    }
    rec
}

/// (on, off) times of "any motor above zero", relative to `T0`, in µs.
fn pulses(rec: &Rec) -> Vec<(u64, u64)> {
    let mut out = Vec::new();
    let mut on: Option<u64> = None;
    for (t, l) in &rec.frames {
        let active = l.iter().any(|&v| v > 0.0);
        match (active, on) {
            (true, None) => on = Some(*t),
            (false, Some(s)) => {
                out.push((s - T0, *t - T0));
                on = None;
            }
            _ => {}
        }
    }
    out
}

fn ms_pairs(v: &[(u64, u64)]) -> Vec<(u64, u64)> {
    v.iter().map(|&(a, b)| (a * MS, b * MS)).collect()
}

#[test]
fn ticks_are_a_fixed_grid_from_the_event() {
    let rec = play(&pair(), CueState::Bear, Some(30.0), S);
    assert_eq!(rec.frames.len(), 101);
    for (k, (t, _)) in rec.frames.iter().enumerate() {
        assert_eq!(*t, T0 + k as u64 * 10 * MS);
    }
}

#[test]
fn bear_is_one_120_ms_pulse_per_second() {
    let rec = play(&pair(), CueState::Bear, Some(30.0), 3 * S);
    assert_eq!(
        pulses(&rec),
        ms_pairs(&[(0, 120), (1000, 1120), (2000, 2120)])
    );
}

#[test]
fn turn_is_two_150_ms_pulses_150_ms_apart_per_second() {
    let rec = play(&pair(), CueState::Turn, Some(-70.0), 2 * S);
    assert_eq!(
        pulses(&rec),
        ms_pairs(&[(0, 150), (300, 450), (1000, 1150), (1300, 1450)])
    );
}

#[test]
fn back_is_two_400_ms_pulses_every_two_seconds() {
    let rec = play(&pair(), CueState::Back, Some(150.0), 4 * S);
    assert_eq!(
        pulses(&rec),
        ms_pairs(&[(0, 400), (800, 1200), (2000, 2400), (2800, 3200)])
    );
}

#[test]
fn wait_is_two_low_80_ms_front_pulses_every_two_seconds() {
    let rec = play(&pair(), CueState::Wait, None, 4 * S);
    assert_eq!(
        pulses(&rec),
        ms_pairs(&[(0, 80), (160, 240), (2000, 2080), (2160, 2240)])
    );
    let peak = rec
        .frames
        .iter()
        .flat_map(|(_, l)| l.clone())
        .fold(0.0, f32::max);
    assert!(peak > 0.0 && peak <= 0.5, "WAIT is low: {peak}");
}

#[test]
fn stop_is_three_100_ms_pulses_every_second() {
    let rec = play(&pair(), CueState::Stop, None, 2 * S);
    assert_eq!(
        pulses(&rec),
        ms_pairs(&[
            (0, 100),
            (200, 300),
            (400, 500),
            (1000, 1100),
            (1200, 1300),
            (1400, 1500)
        ])
    );
}

#[test]
fn uncertain_is_300_ms_at_30_percent_on_both_sides_every_3_s() {
    let rec = play(&pair(), CueState::Uncertain, Some(40.0), 6 * S);
    assert_eq!(pulses(&rec), ms_pairs(&[(0, 300), (3000, 3300)]));
    for (_, l) in &rec.frames {
        if l[0] > 0.0 {
            assert!((l[0] - 0.3).abs() < 1e-6 && l[0] == l[1], "{l:?}");
        }
    }
}

#[test]
fn fail_is_three_falling_pulses_on_all_motors_every_10_s() {
    let rec = play(&belt(8, true), CueState::Fail, None, 20 * S + 1);
    let p = pulses(&rec);
    assert_eq!(p.len(), 6, "{p:?}");
    assert_eq!(p[3].0, 10 * S);
    let level_at = |dt: u64| {
        let (_, l) = rec.frames.iter().find(|(t, _)| *t == T0 + dt).unwrap();
        assert!(l.iter().all(|&v| v == l[0]), "all motors alike: {l:?}");
        l[0]
    };
    let (a, b, c) = (level_at(0), level_at(300 * MS), level_at(600 * MS));
    assert!(a > b && b > c && c > 0.0, "falling: {a} {b} {c}");
}

#[test]
fn on_is_silent_unless_the_front_tick_is_enabled() {
    let rec = play(&pair(), CueState::On, Some(3.0), 6 * S);
    assert!(pulses(&rec).is_empty());
    // `on_tick` is the heartbeat on haptics every 3 s: 40 ms, in ON and in
    // every other state but FAIL (docs/cues.md, "Heartbeat").
    let cfg = HapticConfig {
        on_tick: true,
        ..pair()
    };
    let rec = play(&cfg, CueState::On, Some(3.0), 6 * S);
    assert_eq!(pulses(&rec), ms_pairs(&[(0, 40), (3000, 3040)]));
    let rec = play(&cfg, CueState::Fail, None, 6 * S);
    assert_eq!(pulses(&rec), ms_pairs(&[(0, 200), (300, 500), (600, 800)]));
}

#[test]
fn pair_points_with_the_bearing_side_only_in_directional_states() {
    for (state, b) in [
        (CueState::Bear, 30.0),
        (CueState::Turn, 80.0),
        (CueState::Back, 150.0),
    ] {
        for sign in [-1.0f32, 1.0] {
            let rec = play(&pair(), state, Some(sign * b), S);
            let on: Vec<_> = rec
                .frames
                .iter()
                .filter(|(_, l)| l[0] + l[1] > 0.0)
                .collect();
            assert!(!on.is_empty());
            for (_, l) in on {
                let (want, other) = if sign < 0.0 { (0, 1) } else { (1, 0) };
                assert!(l[want] > 0.0 && l[other] == 0.0, "{state:?} {sign}: {l:?}");
            }
        }
    }
}

#[test]
fn non_directional_states_never_point_whatever_the_bearing() {
    for cfg in [pair(), belt(8, true), belt(12, false), belt(5, true)] {
        let n = cfg.motors as usize;
        for state in [
            CueState::Stop,
            CueState::Uncertain,
            CueState::Fail,
            CueState::Wait,
        ] {
            for b in [-120.0, -30.0, 30.0, 120.0] {
                let rec = play(&cfg, state, Some(b), 10 * S);
                let mut felt = false;
                for (_, l) in &rec.frames {
                    felt |= l.iter().any(|&v| v > 0.0);
                    match cfg.layout {
                        HapticLayout::Pair => assert_eq!(l[0], l[1], "{state:?}"),
                        // Mirror symmetric about the front: motor i and n - i.
                        HapticLayout::Belt => {
                            for i in 1..n {
                                assert_eq!(l[i], l[n - i], "{state:?} n {n} {l:?}");
                            }
                        }
                    }
                }
                assert!(felt, "{state:?} must be felt");
            }
        }
    }
}

#[test]
fn stop_covers_the_front_arc_of_a_belt() {
    let rec = play(&belt(8, true), CueState::Stop, Some(90.0), S);
    let (_, l) = &rec.frames[0];
    // 8 motors 45° apart: front, ±45° within the ±60° arc; the rest silent.
    assert_eq!(l, &vec![1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
}

#[test]
fn belt_blends_between_neighbouring_motors() {
    let mut r = HapticRenderer::new(&belt(8, true));
    let mut rec = Rec::default();
    r.on_event(T0, CueState::Bear, Some(22.5), &mut rec)
        .unwrap();
    r.advance(T0, Some(22.5), Some(T0), &mut rec).unwrap();
    let l = r.frame_at(T0).to_vec();
    assert!(
        (l[0] - 0.5).abs() < 1e-5 && (l[1] - 0.5).abs() < 1e-5,
        "{l:?}"
    );
    let mut r = HapticRenderer::new(&belt(8, true));
    r.on_event(T0, CueState::Bear, Some(-33.75), &mut rec)
        .unwrap();
    r.advance(T0, Some(-33.75), Some(T0), &mut rec).unwrap();
    let l = r.frame_at(T0).to_vec();
    // -33.75° is three quarters of the way from motor 0 to motor 7 (-45°).
    assert!(
        (l[7] - 0.75).abs() < 1e-5 && (l[0] - 0.25).abs() < 1e-5,
        "{l:?}"
    );
}

#[test]
fn belt_motor_switches_a_quarter_spacing_past_the_boundary() {
    // 8 motors, 45° apart: the boundary between motors 0 and 1 is 22.5°,
    // so a switch needs 22.5 + 11.25 = 33.75°, and back below 11.25°.
    let mut r = HapticRenderer::new(&belt(8, false));
    let mut rec = Rec::default();
    r.on_event(0, CueState::Bear, Some(10.0), &mut rec).unwrap();
    let mut t = 0;
    let mut motor_at = |b: f32| {
        t += S;
        r.advance(t, Some(b), Some(t), &mut rec).unwrap();
        let l = r.frame_at(t).to_vec();
        l.iter().position(|&v| v > 0.0).unwrap()
    };
    assert_eq!(motor_at(10.0), 0);
    for b in [25.0, 30.0, 33.0, 20.0, 30.0] {
        assert_eq!(
            motor_at(b),
            0,
            "bearing {b} dithering past 22.5 keeps motor 0"
        );
    }
    assert_eq!(motor_at(34.0), 1);
    for b in [20.0, 15.0, 12.0, 25.0] {
        assert_eq!(motor_at(b), 1, "bearing {b} keeps motor 1");
    }
    assert_eq!(motor_at(11.0), 0);
}

#[test]
fn a_pulse_stays_on_its_motor_while_the_bearing_moves() {
    let mut r = HapticRenderer::new(&belt(8, false));
    let mut rec = Rec::default();
    r.on_event(T0, CueState::Turn, Some(90.0), &mut rec)
        .unwrap();
    r.advance(T0 + 50 * MS, Some(90.0), Some(T0 + 50 * MS), &mut rec)
        .unwrap();
    // Mid-pulse the bearing jumps to the other side: the pulse finishes where it began.
    r.advance(T0 + 140 * MS, Some(-90.0), Some(T0 + 140 * MS), &mut rec)
        .unwrap();
    for (t, l) in &rec.frames {
        if *t < T0 + 150 * MS {
            assert_eq!(l[2], 1.0, "at {t}: {l:?}");
        }
    }
    // The next pulse goes to the new bearing (motor 6, -90°).
    r.advance(T0 + 310 * MS, Some(-90.0), Some(T0 + 310 * MS), &mut rec)
        .unwrap();
    let (_, l) = rec.frames.last().unwrap();
    assert_eq!(l[6], 1.0, "{l:?}");
    assert_eq!(l[2], 0.0, "{l:?}");
}

#[test]
fn directional_pulses_fade_out_within_half_a_second_without_frames() {
    let mut r = HapticRenderer::new(&pair());
    let mut rec = Rec::default();
    r.on_event(0, CueState::Bear, Some(30.0), &mut rec).unwrap();
    // The last frame arrived at 0; a pulse starts every second.
    r.advance(3 * S, Some(30.0), Some(0), &mut rec).unwrap();
    let at = |t: u64| rec.frames.iter().find(|f| f.0 == t).unwrap().1[1];
    assert_eq!(at(0), 1.0);
    assert_eq!(at(S), 0.0, "no frame for 1 s: silent");
    let mut r = HapticRenderer::new(&pair());
    let mut rec = Rec::default();
    r.on_event(0, CueState::Bear, Some(30.0), &mut rec).unwrap();
    r.advance(S + 50 * MS, Some(30.0), Some(S - 600 * MS), &mut rec)
        .unwrap();
    assert_eq!(rec.frames.last().unwrap().1[1], 0.0, "600 ms old: silent");
}

// ---- with the guide: world-stable cues and FAIL ----

fn pose(yaw_deg: f32) -> WearerPose {
    let q = yaw_rotation(yaw_deg.to_radians());
    WearerPose {
        position: [0.0; 3],
        orientation: [q.i, q.j, q.k, q.w],
        state: TrackState::Tracking,
    }
}

fn walk_input(t0: u64) -> ModelInput {
    let mut i = ModelInput::zeroed(3, 7, 0.5);
    i.t0_us = t0;
    for k in 0..3 {
        i.y[k] = [0.0, 0.0, 0.5 * k as f32, 0.0, 0.0, 0.0, 1.0];
    }
    i
}

fn path_toward(bearing_deg: f32) -> Path {
    let b = bearing_deg.to_radians();
    let mut p = Path {
        len: 7,
        ..Path::default()
    };
    for k in 0..7 {
        let d = 0.5 * (k + 1) as f32;
        p.poses[k] = [d * b.sin(), 0.0, 1.0 + d * b.cos(), 0.0, 0.0, 0.0, 1.0];
    }
    p
}

/// A guide feeding a belt renderer, as the pipeline does.
struct Rig {
    g: Guide,
    r: HapticRenderer,
    rec: Rec,
    ev: Events,
    log: Vec<(u64, CueState)>,
}

impl Rig {
    fn new(cfg: &HapticConfig) -> Rig {
        let cues = CueConfig {
            bearing_smoothing: 1.0,
            ..CueConfig::default()
        };
        Rig {
            g: Guide::new(&cues),
            r: HapticRenderer::new(cfg),
            rec: Rec::default(),
            ev: Events::new(),
            log: Vec::new(),
        }
    }
    fn drain(&mut self, now: u64) {
        for e in self.ev.iter() {
            self.r
                .on_event(e.t_us, e.state, e.bearing_deg, &mut self.rec)
                .unwrap();
            self.log.push((e.t_us, e.state));
        }
        self.ev.clear();
        self.r
            .advance(
                now,
                self.g.bearing_deg(),
                self.g.last_frame_us(),
                &mut self.rec,
            )
            .unwrap();
    }
    fn frame(&mut self, t: u64, yaw: f32) {
        self.g
            .on_frame(t, &Frame::bare(t, pose(yaw)), Quality::GOOD, &mut self.ev);
        self.drain(t);
    }
    fn pred(&mut self, t: u64, bearing: f32) {
        self.g
            .on_prediction(t, &walk_input(t), Some(&path_toward(bearing)), &mut self.ev);
        self.drain(t);
    }
    fn time(&mut self, t: u64) {
        self.g.on_time(t, &mut self.ev);
        self.drain(t);
    }
    /// 10 Hz frames facing `yaw`, predictions at 2 Hz toward `bearing`, over [from, to).
    fn walk(&mut self, from: u64, to: u64, yaw: f32, bearing: f32) {
        let mut t = from;
        while t < to {
            self.frame(t, yaw);
            if t.is_multiple_of(500 * MS) {
                self.pred(t, bearing);
            }
            t += 100 * MS;
        }
    }
    fn strongest_motor_at(&self, t: u64) -> Option<usize> {
        let (_, l) = self.rec.frames.iter().find(|f| f.0 == t)?;
        let (i, v) = l
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.partial_cmp(b.1).unwrap())?;
        (*v > 0.0).then_some(i)
    }
}

#[test]
fn a_30_degree_turn_between_predictions_moves_the_cue_30_degrees_back() {
    // 12 motors, 30° apart, no blending: the motor index is the bearing / 30.
    let mut r = Rig::new(&belt(12, false));
    r.walk(0, 2 * S, 0.0, 60.0);
    r.time(2 * S);
    let turn_at = r.log.iter().find(|e| e.1 == CueState::Turn).unwrap().0;
    // The TURN pattern pulses on the 60° motor.
    assert_eq!(r.strongest_motor_at(turn_at), Some(2));
    assert!((r.g.bearing_deg().unwrap() - 60.0).abs() < 0.1);
    // Between predictions the wearer turns 30° right (frames only).
    let t = 2 * S + 100 * MS;
    r.frame(t, 30.0);
    let b = r.g.bearing_deg().unwrap();
    assert!((b - 30.0).abs() < 0.1, "bearing {b}");
    // The next TURN pulse (at 0 or 300 ms of each second) is on the 30° motor,
    // also after the next prediction, which sees the target at 30° as well.
    let starts: Vec<u64> = (0..4)
        .flat_map(|k| [turn_at + k * S, turn_at + k * S + 300 * MS])
        .filter(|&s| s > t && s < 3 * S)
        .collect();
    assert!(!starts.is_empty());
    let mut f = t + 100 * MS;
    while f <= 3 * S {
        r.frame(f, 30.0);
        if f.is_multiple_of(500 * MS) {
            r.pred(f, 30.0);
        }
        f += 10 * MS;
    }
    for s in starts {
        assert_eq!(
            r.strongest_motor_at(s),
            Some(1),
            "pulse at {s}: {:?}",
            r.log
        );
    }
}

#[test]
fn fail_is_felt_within_one_second_of_the_input_stopping() {
    let mut r = Rig::new(&pair());
    r.walk(0, 3 * S, 0.0, 0.0);
    // The last frame and prediction were at 2.9 s and 2.5 s; the guide
    // fails 1 s after the older of them, and the renderer pulses at once.
    r.time(2_900 * MS + 2 * S);
    let fail = r
        .log
        .iter()
        .find(|e| e.1 == CueState::Fail && e.0 > S)
        .expect("FAIL");
    assert_eq!(fail.0, 3_500 * MS);
    assert!(fail.0 - 2_900 * MS <= S);
    let (_, l) = r.rec.frames.iter().find(|f| f.0 == fail.0).unwrap();
    assert!(l[0] > 0.0 && l[0] == l[1], "FAIL pulse on both: {l:?}");
}

// ---- turn preview ----

fn turning_path(final_yaw_deg: f32) -> Path {
    let mut p = Path {
        len: 7,
        ..Path::default()
    };
    for k in 0..7 {
        let yaw = final_yaw_deg * (k + 1) as f32 / 7.0;
        let q = yaw_rotation(yaw.to_radians());
        p.poses[k] = [0.0, 0.0, 1.0 + 0.5 * (k + 1) as f32, q.i, q.j, q.k, q.w];
    }
    p
}

#[test]
fn a_turn_ahead_is_seen_from_the_predicted_yaw_at_2_5_to_3_5_s() {
    use egonav::output::haptic::turn_ahead;
    let input = walk_input(0);
    assert_eq!(turn_ahead(&input, &turning_path(70.0)), Some(1));
    assert_eq!(turn_ahead(&input, &turning_path(-70.0)), Some(-1));
    // 40° by 3.5 s is not a turn worth previewing.
    assert_eq!(turn_ahead(&input, &turning_path(40.0)), None);
    assert_eq!(turn_ahead(&input, &path_toward(0.0)), None);
}

#[test]
fn turn_preview_is_three_80_ms_pulses_on_the_turn_side_at_most_every_5_s() {
    let mut r = HapticRenderer::new(&pair());
    let mut rec = Rec::default();
    r.on_event(T0, CueState::On, Some(2.0), &mut rec).unwrap();
    let step = |r: &mut HapticRenderer, rec: &mut Rec, to: u64| {
        r.advance(to, Some(2.0), Some(to), rec).unwrap();
    };
    step(&mut r, &mut rec, T0 + 495 * MS);
    r.preview(T0 + 495 * MS, 1);
    step(&mut r, &mut rec, T0 + 3 * S);
    // Too soon for another.
    r.preview(T0 + 3 * S, -1);
    step(&mut r, &mut rec, T0 + 5_595 * MS);
    r.preview(T0 + 5_595 * MS, -1);
    step(&mut r, &mut rec, T0 + 7 * S);
    assert_eq!(
        pulses(&rec),
        ms_pairs(&[
            (500, 580),
            (660, 740),
            (820, 900),
            (5600, 5680),
            (5760, 5840),
            (5920, 6000)
        ])
    );
    for (t, l) in &rec.frames {
        if *t < T0 + 5 * S {
            assert_eq!(l[0], 0.0, "first preview on the right only");
        } else {
            assert_eq!(l[1], 0.0, "second preview on the left only");
        }
    }
    // Never over a non-directional state.
    let mut r = HapticRenderer::new(&pair());
    let mut rec = Rec::default();
    r.on_event(T0, CueState::Uncertain, None, &mut rec).unwrap();
    r.advance(T0 + 500 * MS, None, Some(T0 + 500 * MS), &mut rec)
        .unwrap();
    r.preview(T0 + 500 * MS, 1);
    r.advance(T0 + 2 * S, None, Some(T0 + 2 * S), &mut rec)
        .unwrap();
    assert_eq!(pulses(&rec), ms_pairs(&[(0, 300)]));
}

#[test]
fn a_clock_jump_renders_at_most_ten_seconds_of_ticks() {
    let mut r = HapticRenderer::new(&pair());
    let mut rec = Rec::default();
    r.on_event(T0, CueState::Stop, None, &mut rec).unwrap();
    r.advance(T0 + 3600 * S, None, Some(T0 + 3600 * S), &mut rec)
        .unwrap();
    assert!(rec.frames.len() <= 1001, "{} frames", rec.frames.len());
    // Still on the pattern's grid: the last frame is the jump's own time.
    assert_eq!(rec.frames.last().unwrap().0, T0 + 3600 * S);
    assert_eq!(pulses(&rec).first().map(|p| p.0 % S), Some(0));
}

#[test]
fn no_flapping_on_the_motors_when_the_bearing_dithers_around_20() {
    let mut r = Rig::new(&pair());
    r.walk(0, S, 0.0, 0.0);
    let mut t = S;
    let mut k = 0;
    while t < 12 * S {
        r.frame(t, 0.0);
        if t.is_multiple_of(500 * MS) {
            k += 1;
            r.pred(t, if k % 2 == 0 { 18.0 } else { 22.0 });
        }
        t += 100 * MS;
    }
    let changes: Vec<_> = r.log.iter().filter(|e| e.0 > S).collect();
    assert!(changes.len() <= 1, "{changes:?}");
    // Whatever zone it settled in, the pulses come on a regular 1 s beat.
    let on: Vec<u64> = r
        .rec
        .frames
        .windows(2)
        .filter(|w| w[0].1.iter().all(|&v| v == 0.0) && w[1].1.iter().any(|&v| v > 0.0))
        .map(|w| w[1].0)
        .collect();
    for w in on.windows(2) {
        assert_eq!(w[1] - w[0], S, "{on:?}");
    }
}
