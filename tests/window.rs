//! The observation window: resampling to exact ticks, relative poses, people
//! slots, scene codes, degraded counts and restarts.

use egonav::frame::validate::Quality;
use egonav::frame::{
    Frame, KEYPOINTS, Keypoint, MAX_CODE, Person, Scene, SceneMap, TrackState, WearerPose,
};
use egonav::geom;
use egonav::predict::{MAX_OBS, ModelInput, Pose7};
use egonav::window::{Window, WindowConfig};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

const GOOD: Quality = Quality::GOOD;

fn cfg(t_obs: usize) -> WindowConfig {
    WindowConfig {
        tick_hz: 2.0,
        t_obs,
        t_pred: 7,
    }
}

fn us(t_s: f64) -> u64 {
    (t_s * 1e6).round() as u64
}

fn wearer(iso: &Isometry3<f32>) -> WearerPose {
    let p = geom::pose7_of(iso);
    WearerPose {
        position: [p[0], p[1], p[2]],
        orientation: [p[3], p[4], p[5], p[6]],
        state: TrackState::Tracking,
    }
}

fn frame_at(t_us: u64, iso: &Isometry3<f32>) -> Frame {
    Frame::bare(t_us, wearer(iso))
}

fn yaw_pose(p: [f32; 3], yaw: f32) -> Isometry3<f32> {
    Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), geom::yaw_rotation(yaw))
}

/// Linear walk plus a constant-rate turn about a slightly tilted axis.
fn motion(t_s: f64) -> Isometry3<f32> {
    let t = t_s as f32;
    let axis = nalgebra::Unit::new_normalize(Vector3::new(0.1, 1.0, -0.05));
    Isometry3::from_parts(
        Translation3::new(0.3 * t, 0.02 * t, 1.2 * t),
        UnitQuaternion::from_axis_angle(&axis, 0.8 * t),
    )
}

fn assert_close(a: f32, b: f32, tol: f32, what: &str) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tol {tol})");
}

fn assert_pose_close(a: &Pose7, b: &Pose7, tol: f32, what: &str) {
    for j in 0..7 {
        assert_close(a[j], b[j], tol, &format!("{what}[{j}]"));
    }
}

/// Pushes frames, returning (t0_us, observed poses) for every observation.
fn run(w: &mut Window, frames: impl IntoIterator<Item = Frame>) -> Vec<(u64, Vec<Pose7>)> {
    let mut out = Vec::new();
    for f in frames {
        if w.push(&f, GOOD) {
            let m = w.input();
            out.push((m.t0_us, m.observed().to_vec()));
        }
    }
    out
}

#[test]
fn irregular_frames_resample_to_exact_ticks() {
    let times = [0.0, 0.13, 0.31, 0.46, 0.52, 0.77, 0.98, 1.04, 1.33];
    let mut w = Window::new(&cfg(3), 0);
    let obs = run(&mut w, times.iter().map(|&t| frame_at(us(t), &motion(t))));
    assert_eq!(obs.len(), 1, "ticks 0, 0.5, 1.0 make one observation");
    let (t0, y) = &obs[0];
    assert_eq!(*t0, 1_000_000);
    // motion(0) is the identity, so relative poses are the world poses:
    // position (0.3, 0.02, 1.2)·t, rotation 0.8·t rad about the tilted axis.
    assert_pose_close(&y[0], &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], 1e-6, "tick 0");
    for (i, t) in [(1, 0.5f32), (2, 1.0)] {
        assert_close(y[i][0], 0.3 * t, 1e-5, "x");
        assert_close(y[i][1], 0.02 * t, 1e-5, "y");
        assert_close(y[i][2], 1.2 * t, 1e-5, "z");
        let q = geom::iso_of7(&y[i]).rotation;
        assert_close(q.angle(), 0.8 * t, 1e-5, "slerped angle");
        let axis = q.axis().unwrap();
        let want = Vector3::new(0.1, 1.0, -0.05).normalize();
        assert!((axis.into_inner() - want).norm() < 1e-4, "axis {axis:?}");
    }
}

#[test]
fn tick_pose_is_the_hand_computed_interpolation() {
    // Not a straight line: the tick at 0.5 s sits 2/3 of the way from the
    // frame at 0.46 s to the one at 0.52 s.
    // x = 1.0 + (0.04 / 0.06)·(2.2 − 1.0) = 1.8; yaw = 0.1 + (2/3)·0.6 = 0.5.
    for antipodal in [false, true] {
        let mut w = Window::new(&cfg(2), 0);
        assert!(!w.push(&frame_at(0, &yaw_pose([0.0; 3], 0.0)), GOOD));
        assert!(!w.push(&frame_at(460_000, &yaw_pose([1.0, 0.0, 0.0], 0.1)), GOOD));
        let mut last = frame_at(520_000, &yaw_pose([2.2, 0.3, -0.6], 0.7));
        if antipodal {
            // −q is the same rotation: the interpolation must not go the long way.
            for v in &mut last.pose.orientation {
                *v = -*v;
            }
        }
        assert!(w.push(&last, GOOD));
        let m = w.input();
        assert_eq!(m.t0_us, 500_000);
        let y = m.y[1];
        assert_close(y[0], 1.8, 1e-5, "x");
        assert_close(y[1], 0.2, 1e-5, "y");
        assert_close(y[2], -0.4, 1e-5, "z");
        let q = geom::iso_of7(&y).rotation;
        assert_close(geom::yaw_of(&q), 0.5, 1e-5, "yaw");
        assert!(y[6] >= 0.0, "w >= 0");
    }
}

#[test]
fn poses_are_relative_to_the_first_tick() {
    let world = Isometry3::from_parts(
        Translation3::new(12.0, -1.5, 40.0),
        UnitQuaternion::from_euler_angles(0.2, 2.5, -0.1),
    );
    let frames = |w: Isometry3<f32>| {
        (0..40).map(move |i| {
            let t = 0.1 * i as f64;
            frame_at(us(t), &(w * motion(t)))
        })
    };
    let plain = run(&mut Window::new(&cfg(3), 0), frames(Isometry3::identity()));
    let moved = run(&mut Window::new(&cfg(3), 0), frames(world));
    assert_eq!(plain.len(), moved.len());
    assert!(plain.len() >= 5);
    for ((ta, ya), (tb, yb)) in plain.iter().zip(&moved) {
        assert_eq!(ta, tb);
        assert_pose_close(&yb[0], &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], 1e-5, "first");
        for (a, b) in ya.iter().zip(yb) {
            assert_pose_close(a, b, 1e-4, "relative pose");
            assert!(b[6] >= 0.0, "w >= 0");
        }
    }
    // Later observations start mid-turn: still relative to their own first tick.
    let (t0, y) = plain.last().unwrap();
    let first = motion((*t0 as f64 * 1e-6) - 1.0);
    let last = motion(*t0 as f64 * 1e-6);
    let want = geom::pose7_of(&(first.inverse() * last));
    assert_pose_close(&y[2], &want, 1e-4, "T0⁻¹ T2");
}

#[test]
fn ten_and_thirty_hz_give_the_same_ticks() {
    let ten = (0..=60).map(|i| {
        let t = 0.05 + 0.1 * i as f64;
        frame_at(us(t), &motion(t))
    });
    // 30 Hz with jitter, started at another time.
    let thirty = (0..=175).map(|i| {
        let jitter = [0.0, 0.004, -0.003, 0.007][i % 4];
        let t = 0.2 + i as f64 / 30.0 + jitter;
        frame_at(us(t), &motion(t))
    });
    let a = run(&mut Window::new(&cfg(3), 0), ten);
    let b = run(&mut Window::new(&cfg(3), 0), thirty);
    assert!(a.len() >= 8, "{}", a.len());
    // Both start their first tick at 0.5 s (the first multiple of the period).
    assert_eq!(a[0].0, 1_500_000);
    assert_eq!(b[0].0, 1_500_000);
    for ((ta, ya), (tb, yb)) in a.iter().zip(&b) {
        assert_eq!(ta, tb);
        for (p, q) in ya.iter().zip(yb) {
            assert_pose_close(p, q, 1e-5, "same tick pose");
        }
    }
}

#[test]
fn push_is_true_exactly_once_per_tick() {
    let mut w = Window::new(&cfg(3), 0);
    let mut ticks = Vec::new();
    for i in 0..=300 {
        let jitter = [0, 3_000, -2_000, 5_000, -4_000][i % 5];
        let t = (i as i64 * 1_000_000 / 30 + if i == 0 { 0 } else { jitter }) as u64;
        if w.push(&frame_at(t, &motion(t as f64 * 1e-6)), GOOD) {
            ticks.push(w.input().t0_us);
        }
    }
    // Ticks 0 .. 10 s: 21 ticks, the first full observation at tick 2.
    let want: Vec<u64> = (2..=20).map(|k| k * 500_000).collect();
    assert_eq!(ticks, want);
}

#[test]
fn a_gap_over_several_ticks_reports_the_latest_once() {
    let mut w = Window::new(&cfg(3), 0);
    let mut trues = 0;
    for i in 0..=10 {
        let t = 0.1 * i as f64;
        trues += w.push(&frame_at(us(t), &motion(t)), GOOD) as usize;
    }
    assert_eq!(trues, 1);
    // 1.2 s without frames, not flagged as a time jump: ticks 1.5 and 2.0 complete.
    assert!(w.push(&frame_at(2_200_000, &motion(2.2)), GOOD));
    let m = w.input();
    assert_eq!(m.t0_us, 2_000_000);
    let rel = |a: f64, b: f64| geom::pose7_of(&(motion(a).inverse() * motion(b)));
    assert_pose_close(&m.y[1], &rel(1.0, 1.5), 1e-5, "tick 1.5");
    assert_pose_close(&m.y[2], &rel(1.0, 2.0), 1e-5, "tick 2.0");
    assert!(!w.push(&frame_at(2_300_000, &motion(2.3)), GOOD));
    assert!(w.push(&frame_at(2_500_000, &motion(2.5)), GOOD));
    assert_eq!(w.input().t0_us, 2_500_000);
}

#[test]
fn a_time_jump_restarts_the_history() {
    let mut w = Window::new(&cfg(3), 0);
    let mut t0s = Vec::new();
    for i in 0..=20 {
        let t = 0.1 * i as f64;
        if w.push(&frame_at(us(t), &motion(t)), GOOD) {
            t0s.push(w.input().t0_us);
        }
    }
    assert_eq!(t0s, [1_000_000, 1_500_000, 2_000_000]);
    // After the jump the wearer is somewhere else entirely (teleport).
    let far = Isometry3::translation(50.0, 0.0, -20.0);
    let jump = Quality(Quality::TIME_JUMP);
    assert!(!w.push(&frame_at(5_050_000, &(far * motion(5.05))), jump));
    let mut after = Vec::new();
    for i in 1..=20 {
        let t = 5.05 + 0.1 * i as f64;
        if w.push(&frame_at(us(t), &(far * motion(t))), GOOD) {
            let m = w.input();
            after.push(m.t0_us);
            // No observation spans the jump, and the jump frame is not degraded.
            assert!(
                m.y[..3]
                    .iter()
                    .all(|p| p[0].abs() < 2.0 && p[2].abs() < 2.0)
            );
            assert_eq!(m.degraded_ticks, 0);
        }
    }
    // New ticks 5.5, 6.0, 6.5: the first observation only at 6.5.
    assert_eq!(after[0], 6_500_000);
}

#[test]
fn an_unusable_pose_restarts_and_is_dropped() {
    for flag in [Quality::LOST, Quality::POSE_JUMP] {
        let mut w = Window::new(&cfg(3), 0);
        for i in 0..=12 {
            let t = 0.1 * i as f64;
            w.push(&frame_at(us(t), &motion(t)), GOOD);
        }
        assert!(!w.push(&frame_at(1_300_000, &motion(1.3)), Quality(flag)));
        let mut first = None;
        for i in 14..=40 {
            let t = 0.1 * i as f64;
            if w.push(&frame_at(us(t), &motion(t)), GOOD) && first.is_none() {
                first = Some(w.input().t0_us);
            }
        }
        // History restarts at the frame after the lost one (1.4 s): ticks 1.5, 2.0, 2.5.
        assert_eq!(first, Some(2_500_000), "flag {flag}");
    }
}

#[test]
fn non_increasing_times_are_ignored() {
    let mut w = Window::new(&cfg(2), 0);
    assert!(!w.push(&frame_at(0, &motion(0.0)), GOOD));
    assert!(!w.push(&frame_at(400_000, &motion(0.4)), GOOD));
    // A repeat and a step back with wild poses must change nothing.
    let wild = Isometry3::translation(99.0, 99.0, 99.0);
    assert!(!w.push(&frame_at(400_000, &wild), GOOD));
    assert!(!w.push(&frame_at(300_000, &wild), GOOD));
    assert!(w.push(&frame_at(600_000, &motion(0.6)), GOOD));
    let rel = geom::pose7_of(&motion(0.5));
    assert_pose_close(&w.input().y[1], &rel, 1e-5, "unaffected");
}

#[test]
fn reset_forgets_everything() {
    let mut w = Window::new(&cfg(2), 0);
    for i in 0..=10 {
        let t = 0.1 * i as f64;
        w.push(&frame_at(us(t), &motion(t)), GOOD);
    }
    w.reset();
    assert_eq!(w.input().t0_us, 0);
    // Earlier times are accepted again after a reset (a new stream).
    assert!(!w.push(&frame_at(0, &motion(0.0)), GOOD));
    assert!(w.push(&frame_at(500_000, &motion(0.5)), GOOD));
    assert_eq!(w.input().t0_us, 500_000);
}

fn person(id: u32, t_ms: f32, height: f32) -> Person {
    let mut keypoints = [Keypoint {
        x: 0.0,
        y: 0.0,
        conf: 0.0,
    }; KEYPOINTS];
    for (j, k) in keypoints.iter_mut().enumerate() {
        // Every third keypoint not found: its pixels must read as (0, 0).
        *k = Keypoint {
            x: 100.0 + j as f32,
            y: t_ms,
            conf: if j % 3 == 0 { 0.0 } else { 0.9 },
        };
    }
    Person {
        track_id: id,
        center: [t_ms, id as f32],
        bbox: [10.0, 20.0, 30.0, 20.0 + height],
        keypoints,
    }
}

#[test]
fn people_keep_their_slot_across_ticks() {
    // Frames at irregular times; tick 0.5 takes the frame at 0.47 (nearer
    // than 0.58), tick 1.0 the frame at 1.03 (nearer than 0.90).
    let times = [0.0, 0.2, 0.47, 0.58, 0.9, 1.03];
    let mut w = Window::new(&cfg(3), 0);
    let mut done = false;
    for &t in &times {
        let t_ms = (t * 1000.0) as f32;
        let mut f = frame_at(us(t), &motion(t));
        // Listed in a scrambled order; 9 and 7 tie on height (id breaks it).
        if t >= 0.4 {
            f.people.push(person(3, t_ms, 50.0)).unwrap();
        }
        f.people.push(person(9, t_ms, 100.0)).unwrap();
        if t < 0.3 {
            f.people.push(person(4, t_ms, 300.0)).unwrap();
        }
        f.people.push(person(7, t_ms, 100.0)).unwrap();
        done = w.push(&f, GOOD);
    }
    assert!(done);
    let m = w.input();
    assert_eq!(m.people, 3);
    let ids = [7.0, 9.0, 3.0];
    let tick_ms = [0.0, 470.0, 1030.0];
    for (i, &tick_ms) in tick_ms.iter().enumerate() {
        for (s, id) in ids.iter().enumerate() {
            let c = &m.centers[i][2 * s..2 * s + 2];
            let b = &m.boxes[i][4 * s..4 * s + 4];
            let k = &m.keypoints[i][2 * KEYPOINTS * s..2 * KEYPOINTS * (s + 1)];
            if *id == 3.0 && i == 0 {
                // Not seen at tick 0 (id 4 was, but is not among the newest).
                assert!(c.iter().chain(b).chain(k).all(|v| *v == 0.0));
                continue;
            }
            assert_eq!(c, &[tick_ms, *id], "tick {i} slot {s}");
            let h = if *id == 3.0 { 50.0 } else { 100.0 };
            assert_eq!(b, &[10.0, 20.0, 30.0, 20.0 + h]);
            assert_eq!(&k[0..2], &[0.0, 0.0], "conf 0 keypoint");
            assert_eq!(&k[2..4], &[101.0, tick_ms]);
            assert_eq!(&k[6..8], &[0.0, 0.0]);
        }
        // Unused slots are zero padded.
        assert!(m.centers[i][6..].iter().all(|v| *v == 0.0));
        assert!(m.boxes[i][12..].iter().all(|v| *v == 0.0));
        assert!(m.keypoints[i][6 * KEYPOINTS..].iter().all(|v| *v == 0.0));
    }
}

fn code(vals: &[f32]) -> Scene {
    Scene::Code(heapless::Vec::from_slice(vals).unwrap())
}

fn observations_with_scene(
    code_dim: usize,
    scene_at: impl Fn(u64) -> Scene,
) -> Vec<(u64, ModelInput)> {
    let mut w = Window::new(&cfg(3), code_dim);
    let mut out = Vec::new();
    for i in 0..=25 {
        let t = i as u64 * 100_000;
        let mut f = frame_at(t, &motion(t as f64 * 1e-6));
        f.semantics = scene_at(t);
        f.depth = code(&[-1.0, -2.0, -3.0, -4.0]);
        if w.push(&f, GOOD) {
            out.push((w.input().t0_us, w.input().clone()));
        }
    }
    out
}

#[test]
fn scene_codes_only_when_every_tick_has_one() {
    let obs = observations_with_scene(4, |t| {
        if t == 1_000_000 {
            Scene::Absent
        } else {
            code(&[t as f32 * 1e-6, 1.0, 2.0, 3.0])
        }
    });
    for (t0, m) in &obs {
        assert_eq!(m.code_dim, 4);
        let depth = m.depth.as_ref().expect("depth on every tick");
        assert_eq!(&depth[0][..5], &[-1.0, -2.0, -3.0, -4.0, 0.0]);
        let spans_gap = (1_000_000..=2_000_000).contains(t0);
        match &m.semantics {
            None => assert!(spans_gap, "t0 {t0}: codes were on every tick"),
            Some(s) => {
                assert!(!spans_gap, "t0 {t0}: tick 1.0 had no code");
                for (i, row) in s[..3].iter().enumerate() {
                    let tick_s = (*t0 as f32 * 1e-6) - 0.5 * (2 - i) as f32;
                    assert_close(row[0], tick_s, 1e-6, "code[0]");
                    assert_eq!(&row[1..4], &[1.0, 2.0, 3.0]);
                    assert!(row[4..].iter().all(|v| *v == 0.0));
                }
                assert!(s[3..MAX_OBS].iter().all(|r| r.iter().all(|v| *v == 0.0)));
            }
        }
    }
    assert!(obs.iter().any(|(_, m)| m.semantics.is_some()));
    assert!(obs.iter().any(|(_, m)| m.semantics.is_none()));

    // Wrong width, a map, or no codes in use: None.
    let wrong = observations_with_scene(4, |_| code(&[1.0, 2.0, 3.0]));
    assert!(wrong.iter().all(|(_, m)| m.semantics.is_none()));
    let map = observations_with_scene(4, |_| {
        Scene::Map(SceneMap {
            width: 2,
            height: 1,
            cells: heapless::Vec::from_slice(&[0, 1]).unwrap(),
        })
    });
    assert!(map.iter().all(|(_, m)| m.semantics.is_none()));
    let unused = observations_with_scene(0, |_| code(&[1.0; 4]));
    assert!(
        unused
            .iter()
            .all(|(_, m)| m.semantics.is_none() && m.depth.is_none())
    );
    let full = observations_with_scene(MAX_CODE, |_| code(&[0.5; MAX_CODE]));
    assert!(
        full.iter()
            .all(|(_, m)| m.semantics.unwrap()[2][MAX_CODE - 1] == 0.5)
    );
}

#[test]
fn degraded_ticks_count_bracketing_frames() {
    let mut w = Window::new(&cfg(3), 0);
    let mut got = Vec::new();
    for i in 0..=30 {
        let t = i as u64 * 100_000;
        // 0.9 s brackets tick 1.0 (with 1.0 s); 2.3 s brackets no tick.
        let q = match t {
            900_000 => Quality(Quality::RELOCALISING),
            2_300_000 => Quality(Quality::KEYPOINTS_CLIPPED),
            _ => GOOD,
        };
        if w.push(&frame_at(t, &motion(t as f64 * 1e-6)), q) {
            got.push((w.input().t0_us, w.input().degraded_ticks));
        }
    }
    assert_eq!(
        got,
        [
            (1_000_000, 1),
            (1_500_000, 1),
            (2_000_000, 1),
            (2_500_000, 0),
            (3_000_000, 0)
        ]
    );
    // A relocalising frame is degraded but still used.
    let mut w = Window::new(&cfg(2), 0);
    let reloc = Quality(Quality::RELOCALISING);
    assert!(!w.push(&frame_at(0, &motion(0.0)), reloc));
    assert!(w.push(&frame_at(500_000, &motion(0.5)), reloc));
    assert_eq!(w.input().degraded_ticks, 2);
}

#[test]
fn model_input_shape_follows_the_config() {
    let c = WindowConfig {
        tick_hz: 4.0,
        t_obs: 5,
        t_pred: 12,
    };
    let mut w = Window::new(&c, 0);
    let mut first = None;
    for i in 0..=20 {
        let t = i as u64 * 50_000;
        if w.push(&frame_at(t, &motion(t as f64 * 1e-6)), GOOD) && first.is_none() {
            first = Some(w.input().clone());
        }
    }
    let m = first.unwrap();
    assert_eq!((m.t_obs, m.t_pred), (5, 12));
    assert_close(m.dt, 0.25, 1e-7, "dt");
    assert_eq!(m.t0_us, 1_000_000);
    assert_eq!(m.observed().len(), 5);
}

/// Small deterministic generator, so the robustness run is reproducible.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 33
    }
    fn f(&mut self) -> f32 {
        match self.next() % 100 {
            0 => f32::NAN,
            1 => f32::INFINITY,
            2 => 0.0,
            3 => 1e30,
            _ => (self.next() % 2000) as f32 / 100.0 - 10.0,
        }
    }
}

#[test]
fn never_panics_on_odd_input() {
    let mut rng = Lcg(7);
    let mut w = Window::new(&cfg(3), 3);
    let mut t: u64 = 0;
    let mut observed = 0;
    for _ in 0..5000 {
        t = match rng.next() % 10 {
            0 => t.saturating_sub(rng.next() % 200_000),
            1 => t,
            2 => t.saturating_add(rng.next() % 20_000_000),
            9 if rng.next().is_multiple_of(20) => u64::MAX - rng.next() % 3,
            _ => t.saturating_add(rng.next() % 120_000),
        };
        let mut f = Frame::bare(
            t,
            WearerPose {
                position: [rng.f(), rng.f(), rng.f()],
                orientation: [rng.f(), rng.f(), rng.f(), rng.f()],
                state: TrackState::Tracking,
            },
        );
        for id in 0..(rng.next() % 6) as u32 {
            let mut p = person(id % 3, rng.f(), rng.f());
            p.bbox[1] = rng.f();
            let _ = f.people.push(p);
        }
        let n = (rng.next() % 5) as usize;
        f.semantics = code(&[rng.f(); 4][..n]);
        let q = if rng.next().is_multiple_of(5) {
            Quality((rng.next() % 64) as u8)
        } else {
            GOOD
        };
        if w.push(&f, q) {
            observed += 1;
            let m = w.input();
            assert!(
                m.observed()
                    .iter()
                    .flatten()
                    .all(|v| v.is_finite() || v.is_nan())
            );
            assert!(m.people <= 5 && m.degraded_ticks <= 3);
        }
        // Near the end of the clock nothing later can come: start a new stream.
        if rng.next().is_multiple_of(500) || t > u64::MAX / 2 {
            w.reset();
            t = 0;
        }
    }
    assert!(
        observed > 50,
        "only {observed} observations: the run tests too little"
    );
}

/// With the model's scene encoders, each tick's code is the encoder's code of
/// the map of the frame the tick takes its context from (the nearer
/// bracketing frame, ties to the later), whether frames are faster than the
/// ticks or slower (a frame crossing two ticks); a map the encoder refuses
/// leaves the ticks without codes.
#[test]
fn scene_maps_become_codes_of_the_nearest_frame() {
    use egonav::frame::SemanticClass;
    use egonav::model::scene::{EncoderScratch, Input, SceneEncoder};
    let enc = SceneEncoder::random(
        Input::OneHot {
            classes: SemanticClass::COUNT,
        },
        4,
        2,
        &[4],
        8,
        3,
    );
    enc.validate().unwrap();
    let map_of = |i: usize, width: u8| SceneMap {
        width,
        height: 2,
        cells: (0..width as usize * 2)
            .map(|j| ((i * 7 + j * 3) % SemanticClass::COUNT as usize) as u8)
            .collect(),
    };
    let code_of = |m: &SceneMap| {
        let mut out = vec![0.0; 8];
        enc.encode(m, &mut EncoderScratch::new(&enc), &mut out)
            .unwrap();
        out
    };
    // 10 Hz frames 70 ms before the ticks (the later frame is nearer), 10 Hz
    // 30 ms before (the earlier), then 1.3 s apart (a frame crosses two ticks).
    let mut times: Vec<u64> = (0..30).map(|i| 30_000 + i * 100_000).collect();
    times.extend((0..30).map(|i| 3_070_000 + i * 100_000));
    times.extend((1..8).map(|i| 5_970_000 + i * 1_300_000));
    let mut w = Window::new(&cfg(3), 0).with_scene_encoders(vec![enc.clone()]);
    let mut checked = [0usize; 2];
    for (i, &t) in times.iter().enumerate() {
        let mut f = frame_at(t, &motion(t as f64 * 1e-6));
        f.semantics = Scene::Map(map_of(i, 4));
        if !w.push(&f, GOOD) {
            continue;
        }
        let m = w.input();
        assert_eq!(m.code_dim, 8);
        let s = m.semantics.as_ref().expect("codes from maps on every tick");
        assert!(m.depth.is_none(), "no depth maps, no depth codes");
        for (row, tick) in s[..3].iter().enumerate() {
            let t_k = m.t0_us - (2 - row) as u64 * 500_000;
            let after = times.iter().position(|&x| x >= t_k).unwrap();
            let nearest = if after > 0 && t_k - times[after - 1] < times[after] - t_k {
                checked[0] += 1;
                after - 1
            } else {
                checked[1] += 1;
                after
            };
            assert_eq!(
                &tick[..8],
                &code_of(&map_of(nearest, 4))[..],
                "tick at {t_k} µs"
            );
            assert!(tick[8..].iter().all(|v| *v == 0.0));
        }
    }
    assert!(
        checked[0] > 10 && checked[1] > 10,
        "both sides exercised: {checked:?}"
    );
    // Only the maps ticks took were encoded: about one per tick, not one per frame.
    let note = w.scene_note().unwrap();
    let encoded: usize = note
        .split(": ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        encoded < times.len() / 2 && !note.contains("refused"),
        "{note} ({} frames)",
        times.len()
    );

    let mut w = Window::new(&cfg(3), 0).with_scene_encoders(vec![enc.clone()]);
    let mut predicted = 0;
    for (i, &t) in times.iter().enumerate() {
        let mut f = frame_at(t, &motion(t as f64 * 1e-6));
        f.semantics = Scene::Map(map_of(i, 3));
        if w.push(&f, GOOD) {
            predicted += 1;
            assert!(w.input().semantics.is_none(), "a 3×2 map for a 4×2 encoder");
        }
    }
    assert!(predicted > 0);
    let note = w.scene_note().unwrap();
    assert!(
        note.contains("0 encoded")
            && note.contains("refused")
            && note.contains("the last was 3×2, the encoder takes 4×2"),
        "{note}"
    );
    assert_eq!(Window::new(&cfg(3), 0).scene_note(), None);
}
