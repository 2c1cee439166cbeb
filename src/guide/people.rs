//! The people around the wearer, one model for the whole guide: per track a
//! constant-velocity Kalman filter on the walking plane (position and
//! velocity with their uncertainty), a ground history of about 3 s, and
//! coasting for `COAST_S` after a person leaves the view.
//!
//! Why relative to the wearer: the camera's rays are metric (range from the
//! feet, the head top or the box height) but monocular SLAM's translation is
//! not, so adding a ray to a SLAM position makes a standing person appear
//! to move at (scale − 1) × the wearer's speed. Here positions are the rays
//! alone, turned into the world-stable orientation by the pose's yaw (which
//! has no scale), and the wearer's own motion enters as the metric velocity
//! the guide's response model says the cues asked for: the filter's velocity
//! is then the person's ground velocity, and a forecast relative to the
//! wearer stays consistent even when that model is off (the error moves into
//! the person's velocity and cancels in the relative motion).

use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};

use crate::forecast::{Forecast, GroundSample, HISTORY, PersonForecast, TrackEstimate, Wearer};
use crate::frame::{Camera, MAX_PEOPLE, Micros, Person};

/// People held: those of a frame and as many more coasting.
pub(crate) const TRACKS: usize = 2 * MAX_PEOPLE;
/// A track unseen this long is dropped, seconds.
pub(crate) const COAST_S: f32 = 2.0;
/// Ground history kept per track, seconds (capacity `forecast::HISTORY`
/// samples: 3 s at the highest camera rate of 60 Hz; issue 26 adds the
/// profile's `[camera] max_fps`, which this constant should follow).
const HISTORY_S: f32 = 3.0;

/// Height of an adult, for ranges from the head top or the box height, metres.
const PERSON_H_M: f32 = 1.7;
/// Pixels from the image edge within which a box counts as clipped.
const EDGE_PX: f32 = 1.0;
/// Least pixels between a box edge and the horizon for a range from it.
const HORIZON_PX: f32 = 3.0;
/// Box edge localisation error, pixels.
const EDGE_SD_PX: f32 = 2.0;
/// People's heights vary by about this fraction around `PERSON_H_M`.
const HEIGHT_SD: f32 = 0.07;
/// Body-centre jitter of a box on the ground, metres.
const BODY_SD_M: f32 = 0.1;
/// White acceleration of the filter, m²/s³: people's own changes of pace
/// (about 0.7 m/s² over a second); the wearer's departures from the
/// response model are handed over as corrections (`shift_velocity`).
const ACCEL_VAR: f32 = 0.5;
/// A new track at first knows its velocity to this, m/s.
const VEL0_SD: f32 = 0.7;
/// A re-born id takes over a coasting track within this many standard
/// deviations of its predicted position (plus `REID_M`).
const REID_SIGMAS: f32 = 3.0;
const REID_M: f32 = 0.5;
const REID_MAX_M: f32 = 1.0;

/// Where a range came from: whichever the occlusion leaves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum RangeFrom {
    Feet,
    HeadTop,
    BoxHeight,
}

/// Camera depth (z) of a person from their box: from the feet on the floor
/// (the camera's height known), else from the head top of an adult, else
/// from the box height; with its standard deviation, metres.
pub(crate) fn range_m(cam: &Camera, bbox: [f32; 4], camera_height_m: f32) -> (f32, f32, RangeFrom) {
    let [_, y0, _, y1] = bbox;
    let img_h = cam.height as f32;
    if y1 < img_h - EDGE_PX && y1 - cam.cy > HORIZON_PX {
        let z = cam.fy * camera_height_m / (y1 - cam.cy);
        (
            z,
            z * z * EDGE_SD_PX / (cam.fy * camera_height_m),
            RangeFrom::Feet,
        )
    } else if y0 > EDGE_PX && cam.cy - y0 > HORIZON_PX && PERSON_H_M > camera_height_m {
        let above = PERSON_H_M - camera_height_m;
        let z = cam.fy * above / (cam.cy - y0);
        let sd = z * z * EDGE_SD_PX / (cam.fy * above) + z * HEIGHT_SD * PERSON_H_M / above;
        (z, sd, RangeFrom::HeadTop)
    } else {
        let h = (y1 - y0).max(1.0);
        let z = cam.fy * PERSON_H_M / h;
        (z, z * (HEIGHT_SD + EDGE_SD_PX / h), RangeFrom::BoxHeight)
    }
}

struct Track {
    id: u32,
    /// [rel x, rel z, ground vx, ground vz]: position relative to the wearer
    /// (world-stable orientation) and the person's ground velocity.
    x: Vector4<f32>,
    p: Matrix4<f32>,
    last_us: Micros,
    seen_now: bool,
    /// Ground positions in the model's dead-reckoned frame (see `People::odo`).
    history: heapless::Deque<GroundSample, HISTORY>,
}

impl Track {
    fn estimate(&self, now: Micros) -> TrackEstimate {
        let pos_sd = self.p[(0, 0)].max(self.p[(1, 1)]).max(0.0).sqrt();
        let vel_sd = self.p[(2, 2)].max(self.p[(3, 3)]).max(0.0).sqrt();
        TrackEstimate {
            id: self.id,
            pos: [self.x[0], self.x[1]],
            vel: [self.x[2], self.x[3]],
            pos_sd,
            vel_sd,
            unseen_s: now.saturating_sub(self.last_us) as f32 * 1e-6,
        }
    }
}

/// The people model (fixed capacity: `TRACKS` tracks of `HISTORY` samples).
pub(crate) struct People {
    tracks: heapless::Vec<Track, TRACKS>,
    last_us: Option<Micros>,
    /// The wearer's modelled displacement since start-up, metres: the
    /// origin of the ground history.
    odo: [f32; 2],
    /// Scratch for a forecaster's view of one track's history.
    scratch: [GroundSample; HISTORY],
}

impl People {
    pub fn new() -> Self {
        People {
            tracks: heapless::Vec::new(),
            last_us: None,
            odo: [0.0; 2],
            scratch: [GroundSample::default(); HISTORY],
        }
    }

    /// Runs the filters to frame time `t_us` with the wearer moving at
    /// `wearer_vel` (metres per second, world-stable orientation, from the
    /// response model), then adds the frame's people seen from a camera
    /// facing world yaw `yaw`.
    pub fn observe(
        &mut self,
        cam: &Camera,
        camera_height_m: f32,
        t_us: Micros,
        yaw: f32,
        wearer_vel: [f32; 2],
        people: &[Person],
    ) {
        let dt = match self.last_us {
            Some(l) if t_us > l => (t_us - l) as f32 * 1e-6,
            Some(l) if t_us < l => {
                // Time ran backwards: nothing can be carried across.
                self.tracks.clear();
                0.0
            }
            _ => 0.0,
        };
        self.last_us = Some(t_us);
        let wv = if wearer_vel.iter().all(|v| v.is_finite()) {
            wearer_vel
        } else {
            [0.0; 2]
        };
        self.odo[0] += wv[0] * dt;
        self.odo[1] += wv[1] * dt;
        for tr in self.tracks.iter_mut() {
            predict(tr, dt, wv);
            tr.seen_now = false;
        }
        let coast_us = (COAST_S as f64 * 1e6) as Micros;
        self.tracks
            .retain(|t| t_us.saturating_sub(t.last_us) <= coast_us && finite(t));
        if !yaw.is_finite() {
            return;
        }
        for person in people {
            let Some((z, r)) = measure(cam, camera_height_m, yaw, person) else {
                continue;
            };
            let i = match self.find(person.track_id, &z) {
                Some(i) => i,
                None => match self.make_room() {
                    Some(()) => {
                        let mut p = Matrix4::zeros();
                        p.fixed_view_mut::<2, 2>(0, 0).copy_from(&r);
                        p[(2, 2)] = VEL0_SD * VEL0_SD;
                        p[(3, 3)] = VEL0_SD * VEL0_SD;
                        let _ = self.tracks.push(Track {
                            id: person.track_id,
                            x: Vector4::new(z[0], z[1], 0.0, 0.0),
                            p,
                            last_us: t_us,
                            seen_now: true,
                            history: heapless::Deque::new(),
                        });
                        let i = self.tracks.len() - 1;
                        self.note(i, t_us);
                        continue;
                    }
                    None => continue,
                },
            };
            let tr = &mut self.tracks[i];
            tr.id = person.track_id;
            update(tr, z, r);
            tr.last_us = t_us;
            tr.seen_now = true;
            self.note(i, t_us);
        }
    }

    /// The wearer's modelled velocity was corrected by `dv`: every ground
    /// velocity, estimated against the old one, moves by as much.
    pub fn shift_velocity(&mut self, dv: [f32; 2]) {
        if !dv.iter().all(|v| v.is_finite()) {
            return;
        }
        for t in self.tracks.iter_mut() {
            t.x[2] += dv[0];
            t.x[3] += dv[1];
        }
    }

    /// The tracks, seen or coasting, as the forecasters see them.
    pub fn estimates(&self, now: Micros) -> impl Iterator<Item = TrackEstimate> + '_ {
        self.tracks.iter().map(move |t| t.estimate(now))
    }

    /// Every track's forecast by `f` for a wearer now moving at `vel` and
    /// asked to move at `plan` (m/s), into `out`.
    pub fn forecast(
        &mut self,
        f: &mut dyn Forecast,
        now: Micros,
        vel: [f32; 2],
        plan: [f32; 2],
        out: &mut heapless::Vec<PersonForecast, TRACKS>,
    ) {
        out.clear();
        let wearer = Wearer {
            t_us: now,
            vel,
            plan,
            odo: self.odo,
        };
        for tr in self.tracks.iter() {
            let n = tr.history.len();
            for (s, h) in self.scratch.iter_mut().zip(tr.history.iter()) {
                *s = GroundSample {
                    t_us: h.t_us,
                    rel: [h.rel[0] - self.odo[0], h.rel[1] - self.odo[1]],
                };
            }
            let mut pf = PersonForecast::default();
            f.forecast(&wearer, &tr.estimate(now), &self.scratch[..n], &mut pf);
            let _ = out.push(pf);
        }
    }

    fn note(&mut self, i: usize, t_us: Micros) {
        let odo = self.odo;
        let tr = &mut self.tracks[i];
        let keep_us = (HISTORY_S as f64 * 1e6) as Micros;
        while tr.history.is_full()
            || tr
                .history
                .front()
                .is_some_and(|s| t_us.saturating_sub(s.t_us) > keep_us)
        {
            tr.history.pop_front();
        }
        let _ = tr.history.push_back(GroundSample {
            t_us,
            rel: [tr.x[0] + odo[0], tr.x[1] + odo[1]],
        });
    }

    /// The track of `id`, or a coasting track a re-born id is near.
    fn find(&self, id: u32, z: &Vector2<f32>) -> Option<usize> {
        if let Some(i) = self.tracks.iter().position(|t| t.id == id && !t.seen_now) {
            return Some(i);
        }
        if self.tracks.iter().any(|t| t.id == id) {
            // The same id twice on one frame: the second is not fused.
            return None;
        }
        let mut best: Option<(usize, f32)> = None;
        for (i, t) in self.tracks.iter().enumerate() {
            if t.seen_now || t.last_us == self.last_us.unwrap_or(0) {
                continue;
            }
            let d = (z[0] - t.x[0]).hypot(z[1] - t.x[1]);
            let sd = (t.p[(0, 0)] + t.p[(1, 1)]).max(0.0).sqrt();
            // The gate stops growing with the coasting uncertainty: someone
            // new far from where a track was lost is someone else.
            if d < (REID_SIGMAS * sd).min(REID_MAX_M) + REID_M && best.is_none_or(|b| d < b.1) {
                best = Some((i, d));
            }
        }
        best.map(|b| b.0)
    }

    /// Room for a new track: drops the longest unseen coasting one when full.
    fn make_room(&mut self) -> Option<()> {
        if !self.tracks.is_full() {
            return Some(());
        }
        let i = self
            .tracks
            .iter()
            .enumerate()
            .filter(|(_, t)| !t.seen_now)
            .min_by_key(|(_, t)| t.last_us)
            .map(|(i, _)| i)?;
        self.tracks.swap_remove(i);
        Some(())
    }
}

fn finite(t: &Track) -> bool {
    t.x.iter().all(|v| v.is_finite()) && t.p.iter().all(|v| v.is_finite())
}

/// The ground position relative to the wearer of a person's box and its
/// covariance (range along the ray, bearing across it).
fn measure(
    cam: &Camera,
    camera_height_m: f32,
    yaw: f32,
    person: &Person,
) -> Option<(Vector2<f32>, Matrix2<f32>)> {
    let [x0, y0, x1, y1] = person.bbox;
    let (w, h) = (x1 - x0, y1 - y0);
    if !(w.is_finite() && h.is_finite() && w > 1.0 && h > 1.0 && y0.is_finite() && x0.is_finite()) {
        return None;
    }
    let (z, z_sd, _) = range_m(cam, person.bbox, camera_height_m);
    let cam_b = ((0.5 * (x0 + x1) - cam.cx) / cam.fx).atan();
    let cos_b = cam_b.cos().max(0.1);
    let rho = z / cos_b;
    let b = cam_b + yaw;
    let (s, c) = b.sin_cos();
    let pos = Vector2::new(rho * s, rho * c);
    // A box cut by the image side has a biased centre.
    let side_cut = x0 <= EDGE_PX || x1 >= cam.width as f32 - EDGE_PX;
    let lat_px = if side_cut { 0.5 * w } else { EDGE_SD_PX };
    let lat_sd = rho * lat_px / cam.fx + BODY_SD_M;
    let rad_sd = z_sd / cos_b + BODY_SD_M;
    if !(pos.iter().all(|v| v.is_finite()) && rad_sd.is_finite() && rho > 0.0) {
        return None;
    }
    // Covariance: radial along (s, c), lateral along (c, -s).
    let u = Vector2::new(s, c);
    let l = Vector2::new(c, -s);
    let r = u * u.transpose() * (rad_sd * rad_sd) + l * l.transpose() * (lat_sd * lat_sd);
    Some((pos, r))
}

/// Constant velocity over `dt`, the wearer moving at `wv`.
fn predict(t: &mut Track, dt: f32, wv: [f32; 2]) {
    if dt <= 0.0 {
        return;
    }
    let mut f = Matrix4::identity();
    f[(0, 2)] = dt;
    f[(1, 3)] = dt;
    t.x = f * t.x;
    t.x[0] -= wv[0] * dt;
    t.x[1] -= wv[1] * dt;
    let (q11, q12, q22) = (dt * dt * dt / 3.0, dt * dt / 2.0, dt);
    let mut q = Matrix4::zeros();
    for a in 0..2 {
        q[(a, a)] = q11 * ACCEL_VAR;
        q[(a, a + 2)] = q12 * ACCEL_VAR;
        q[(a + 2, a)] = q12 * ACCEL_VAR;
        q[(a + 2, a + 2)] = q22 * ACCEL_VAR;
    }
    t.p = f * t.p * f.transpose() + q;
}

fn update(t: &mut Track, z: Vector2<f32>, r: Matrix2<f32>) {
    let mut h = Matrix2x4::zeros();
    h[(0, 0)] = 1.0;
    h[(1, 1)] = 1.0;
    let y = z - h * t.x;
    let s = h * t.p * h.transpose() + r;
    let Some(si) = s.try_inverse() else {
        return;
    };
    let k = t.p * h.transpose() * si;
    let x = t.x + k * y;
    let p = (Matrix4::identity() - k * h) * t.p;
    // Symmetric, so rounding never makes it indefinite.
    let p = 0.5 * (p + p.transpose());
    if x.iter().all(|v| v.is_finite()) && p.iter().all(|v| v.is_finite()) {
        t.x = x;
        t.p = p;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forecast::ConstantVelocity;
    use crate::frame::{KEYPOINTS, Keypoint};

    const CAM_H: f32 = 1.3;

    /// The box a pinhole camera at the wearer's position `w` facing `yaw`
    /// draws of a person standing at ground point `p` (both metric).
    fn seen(id: u32, w: [f32; 2], yaw: f32, p: [f32; 2]) -> Option<Person> {
        let cam = Camera::default();
        let (dx, dz) = (p[0] - w[0], p[1] - w[1]);
        let (s, c) = yaw.sin_cos();
        let (x, z) = (dx * c - dz * s, dx * s + dz * c);
        if z < 0.5 {
            return None;
        }
        let u = cam.cx + cam.fx * x / z;
        let feet = cam.cy + cam.fy * CAM_H / z;
        let head = cam.cy - cam.fy * (PERSON_H_M - CAM_H) / z;
        let half = 0.5 * cam.fx * 0.45 / z;
        if u - half < 2.0 || u + half > cam.width as f32 - 2.0 {
            return None;
        }
        Some(Person {
            track_id: id,
            center: [u, 0.5 * (feet + head)],
            bbox: [u - half, head, u + half, feet.min(cam.height as f32)],
            keypoints: [Keypoint {
                x: 0.0,
                y: 0.0,
                conf: 0.0,
            }; KEYPOINTS],
        })
    }

    /// A wearer walking at 1.2 m/s along z past a person standing at (0.9, 8):
    /// what the model makes of them after `secs`, and the wearer's position.
    fn walk_past(secs: f32) -> (TrackEstimate, [f32; 2]) {
        let cam = Camera::default();
        let mut m = People::new();
        let v = [0.0, 1.2];
        let mut w = [0.0, 0.0];
        let n = (secs * 15.0) as u64;
        for k in 0..=n {
            let t = 1_000_000 + k * 66_667;
            w[1] = 1.2 * (k as f32 * 0.066_667);
            let people: heapless::Vec<Person, 1> =
                seen(7, w, 0.0, [0.9, 8.0]).into_iter().collect();
            m.observe(&cam, CAM_H, t, 0.0, v, &people);
        }
        let e = m.estimates(1_000_000 + n * 66_667).next().unwrap();
        (e, w)
    }

    /// The model takes no SLAM translation at all (only the yaw, which has
    /// no scale), so a SLAM scale error cannot enter; with the wearer's
    /// metric velocity a standing person stands and sits where the rays put
    /// them. (The guide-level test under a 1.35× scale error is in
    /// `tests/planner.rs`.)
    #[test]
    fn a_person_standing_while_the_wearer_walks_stands() {
        let (e, w) = walk_past(3.0);
        assert!(
            e.vel[0].hypot(e.vel[1]) < 0.15,
            "standing person appears to move at {:?} m/s",
            e.vel
        );
        let truth = [0.9 - w[0], 8.0 - w[1]];
        assert!(
            (e.pos[0] - truth[0]).hypot(e.pos[1] - truth[1]) < 0.3,
            "{:?} against {truth:?}",
            e.pos
        );
    }

    #[test]
    fn a_walking_person_is_tracked_at_their_ground_velocity_while_the_wearer_turns() {
        let cam = Camera::default();
        let mut m = People::new();
        // Wearer stands and turns at 30°/s; the person crosses at 1 m/s.
        for k in 0..45u64 {
            let ts = k as f32 / 15.0;
            let yaw = (30.0f32 * ts).to_radians() - 0.3;
            let p = [-2.0 + 1.0 * ts, 5.0];
            let people: heapless::Vec<Person, 1> =
                seen(2, [0.0, 0.0], yaw, p).into_iter().collect();
            m.observe(&cam, CAM_H, 1_000_000 + k * 66_667, yaw, [0.0; 2], &people);
        }
        let e = m.estimates(1_000_000 + 44 * 66_667).next().unwrap();
        assert!(
            (e.vel[0] - 1.0).abs() < 0.25 && e.vel[1].abs() < 0.35,
            "{:?}",
            e.vel
        );
        assert!(e.pos_sd < 0.4, "{}", e.pos_sd);
    }

    #[test]
    fn a_track_coasts_with_growing_uncertainty_then_is_dropped() {
        let cam = Camera::default();
        let mut m = People::new();
        let mut t = 1_000_000;
        for k in 0..30u64 {
            t = 1_000_000 + k * 66_667;
            let p = [0.5, 6.0 - 1.0 * k as f32 / 15.0];
            let people = [seen(3, [0.0, 0.0], 0.0, p).unwrap()];
            m.observe(&cam, CAM_H, t, 0.0, [0.0; 2], &people);
        }
        let seen_sd = m.estimates(t).next().unwrap().pos_sd;
        let mut last_sd = seen_sd;
        for k in 1..=29u64 {
            let tk = t + k * 66_667;
            m.observe(&cam, CAM_H, tk, 0.0, [0.0; 2], &[]);
            let e = m.estimates(tk).next().expect("coasting within 2 s");
            assert!(e.pos_sd >= last_sd, "uncertainty must grow while coasting");
            last_sd = e.pos_sd;
            // Still coming at 1 m/s while unseen.
            assert!((e.vel[1] + 1.0).abs() < 0.3, "{:?}", e.vel);
        }
        assert!(last_sd > 2.0 * seen_sd, "{seen_sd} → {last_sd}");
        m.observe(&cam, CAM_H, t + 2_100_000, 0.0, [0.0; 2], &[]);
        assert_eq!(m.estimates(t + 2_100_000).count(), 0, "dropped after 2 s");
    }

    #[test]
    fn a_reborn_id_near_a_coasting_track_takes_it_over() {
        let cam = Camera::default();
        let mut m = People::new();
        let pos = |k: u64| [1.0 - 0.8 * k as f32 / 15.0, 6.0];
        for k in 0..20u64 {
            let people = [seen(4, [0.0, 0.0], 0.0, pos(k)).unwrap()];
            m.observe(&cam, CAM_H, 1_000_000 + k * 66_667, 0.0, [0.0; 2], &people);
        }
        // Unseen for 0.6 s, then the tracker gives them a new id.
        for k in 20..29u64 {
            m.observe(&cam, CAM_H, 1_000_000 + k * 66_667, 0.0, [0.0; 2], &[]);
        }
        let t = 1_000_000 + 29 * 66_667;
        let people = [seen(9, [0.0, 0.0], 0.0, pos(29)).unwrap()];
        m.observe(&cam, CAM_H, t, 0.0, [0.0; 2], &people);
        let all: heapless::Vec<TrackEstimate, TRACKS> = m.estimates(t).collect();
        assert_eq!(all.len(), 1, "one person, one track");
        assert_eq!(all[0].id, 9);
        assert!(
            (all[0].vel[0] + 0.8).abs() < 0.3,
            "kept its velocity: {:?}",
            all[0].vel
        );
        // Someone new far from it is a new track.
        let far = [seen(10, [0.0, 0.0], 0.0, [-3.0, 9.0]).unwrap()];
        m.observe(&cam, CAM_H, t + 66_667, 0.0, [0.0; 2], &far);
        assert_eq!(m.estimates(t + 66_667).count(), 2);
    }

    #[test]
    fn five_in_view_and_five_coasting_are_held() {
        let cam = Camera::default();
        let mut m = People::new();
        let row = |base: u32, z: f32| -> heapless::Vec<Person, 5> {
            (0..5)
                .filter_map(|i| seen(base + i, [0.0, 0.0], 0.0, [-2.0 + i as f32, z]))
                .collect()
        };
        let a = row(0, 6.0);
        assert_eq!(a.len(), 5);
        m.observe(&cam, CAM_H, 1_000_000, 0.0, [0.0; 2], &a);
        // Five others, far from the first five (no re-identification).
        let b = row(100, 12.0);
        m.observe(&cam, CAM_H, 1_100_000, 0.0, [0.0; 2], &b);
        assert_eq!(m.estimates(1_100_000).count(), 10);
        let c = row(200, 3.0);
        m.observe(&cam, CAM_H, 1_200_000, 0.0, [0.0; 2], &c);
        let ids: heapless::Vec<u32, TRACKS> = m.estimates(1_200_000).map(|e| e.id).collect();
        assert_eq!(ids.len(), 10);
        assert!(
            ids.iter().all(|&i| i >= 100),
            "the stalest coasting went first: {ids:?}"
        );
    }

    #[test]
    fn range_comes_from_whatever_the_occlusion_leaves() {
        let cam = Camera::default();
        let z = 4.0;
        let feet = cam.cy + cam.fy * CAM_H / z;
        let head = cam.cy - cam.fy * (PERSON_H_M - CAM_H) / z;
        let (r, _, from) = range_m(&cam, [200.0, head, 240.0, feet], CAM_H);
        assert_eq!(from, RangeFrom::Feet);
        assert!((r - z).abs() < 1e-3);
        let (r, sd_head, from) = range_m(&cam, [200.0, head, 240.0, cam.height as f32], CAM_H);
        assert_eq!(from, RangeFrom::HeadTop);
        assert!((r - z).abs() < 1e-3);
        let (r, _, from) = range_m(&cam, [200.0, 0.0, 240.0, cam.height as f32], CAM_H);
        assert_eq!(from, RangeFrom::BoxHeight);
        assert!(r > 0.0 && r.is_finite());
        let (_, sd_feet, _) = range_m(&cam, [200.0, head, 240.0, feet], CAM_H);
        assert!(sd_feet < sd_head, "feet give the surer range");
    }

    #[test]
    fn forecasts_come_through_the_trait_with_the_history() {
        struct Counts(core::cell::Cell<usize>);
        impl Forecast for Counts {
            fn name(&self) -> &'static str {
                "counts"
            }
            fn forecast(
                &mut self,
                w: &Wearer,
                now: &TrackEstimate,
                h: &[GroundSample],
                out: &mut PersonForecast,
            ) {
                self.0.set(h.len());
                // The newest history sample is where the track is now.
                let last = h.last().unwrap();
                assert!((last.rel[0] - now.pos[0]).abs() < 0.3);
                ConstantVelocity.forecast(w, now, h, out);
            }
        }
        let cam = Camera::default();
        let mut m = People::new();
        for k in 0..60u64 {
            let people = [seen(5, [0.0, 1.2 * k as f32 / 15.0], 0.0, [0.5, 9.0]).unwrap()];
            m.observe(
                &cam,
                CAM_H,
                1_000_000 + k * 66_667,
                0.0,
                [0.0, 1.2],
                &people,
            );
        }
        let mut f = Counts(core::cell::Cell::new(0));
        let mut out = heapless::Vec::new();
        m.forecast(
            &mut f,
            1_000_000 + 59 * 66_667,
            [0.0; 2],
            [0.0; 2],
            &mut out,
        );
        assert_eq!(out.len(), 1);
        // 3 s of history at 15 Hz.
        assert!((45..=47).contains(&f.0.get()), "{}", f.0.get());
    }
}
