//! The upstream camera stack's imperfections, as presets ([`Perception`]):
//! SLAM (monocular: no metric scale, map re-initialisations; visual-inertial:
//! metric within a few per cent, slow drift), a person detector that jitters
//! and misses the small and the hidden, a tracker that switches and re-births
//! ids, a pitched camera, upstream latency and the navigation app's own
//! localisation error. A model or guide judged only on perfect inputs would
//! meet these for the first time on the board. Defaults: docs/perception.md.
//!
//! Every source draws from its own seeded stream, so the presets that existed
//! before (all off, and `monocular`, the old `--noise`) draw exactly as they
//! did, and a feature switched on never shifts another's draws.

use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::frame::{Camera, MAX_PEOPLE, Person, TrackState, WearerPose};
use crate::sim::camera::{Visibility, Wearer, orientation};

use super::rng::Rng;

/// The camera stacks the loop and the data can be given, by their CLI names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Perception {
    /// Perfect: true poses, every visible person, true ids, a level camera.
    Clean,
    /// Visual-inertial SLAM with the detector, tracker, camera pitch,
    /// latency and app localisation imperfections.
    Realistic,
    /// Monocular SLAM and keypoint noise only: the old `--noise`, kept so
    /// figures measured with it stay reproducible.
    Monocular,
}

impl Perception {
    pub const ALL: [Perception; 3] = [
        Perception::Clean,
        Perception::Realistic,
        Perception::Monocular,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Perception::Clean => "clean",
            Perception::Realistic => "realistic",
            Perception::Monocular => "monocular",
        }
    }

    pub fn config(self) -> NoiseConfig {
        match self {
            Perception::Clean => NoiseConfig::default(),
            Perception::Realistic => NoiseConfig::visual_inertial(),
            Perception::Monocular => NoiseConfig::monocular(),
        }
    }
}

impl FromStr for Perception {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Perception::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| format!("unknown perception `{s}` (clean, realistic, monocular)"))
    }
}

impl std::fmt::Display for Perception {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Every imperfection, 0 meaning off (the default is perfect perception).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NoiseConfig {
    /// Log-normal sigma of a per-episode SLAM scale factor (0: metric).
    pub slam_scale_sigma: f32,
    /// Random-walk drift of the SLAM position (m/√s) and yaw (rad/√s).
    pub drift_m: f32,
    pub drift_yaw: f32,
    /// Random-walk drift with the distance walked: position (m/√m) and yaw
    /// (rad/√m), as a visual-inertial tracker drifts while moving and hardly
    /// while standing.
    pub drift_walk_m: f32,
    pub drift_walk_yaw: f32,
    /// Tracking-loss events per minute: short `Relocalising` spans or longer
    /// `Lost` spans, after which the map origin jumps (SLAM re-initialised).
    pub loss_per_min: f32,
    /// Gaussian keypoint jitter (pixels, standard deviation).
    pub keypoint_jitter_px: f32,
    /// Chance that a detected keypoint is dropped (confidence 0).
    pub keypoint_dropout: f32,
    /// Chance per frame that a visible person is not detected.
    pub missed_detection: f32,
    /// Box jitter, standard deviation in pixels of each of the box's centre
    /// x and y, width and height: `box_jitter_px + box_jitter_frac × height`
    /// (so relative to the box, smaller boxes jitter more).
    pub box_jitter_px: f32,
    pub box_jitter_frac: f32,
    /// Whole-body height in pixels at which a person is missed half the time
    /// (0: no size effect), and the width of that logistic fall, pixels.
    pub detect_half_px: f32,
    pub detect_width_px: f32,
    /// Extra chance of a miss per unit of hidden share (a person half hidden
    /// is missed `0.5 × miss_per_hidden` more often).
    pub miss_per_hidden: f32,
    /// Track id switches per tracked person per minute, at random.
    pub id_switch_per_min: f32,
    /// A person not reported for longer than this comes back under a new
    /// track id, seconds (0: never re-born).
    pub track_max_age_s: f32,
    /// Chest mounting pitch, radians down from level: mean and standard
    /// deviation of the per-walk draw.
    pub pitch_mean: f32,
    pub pitch_sigma: f32,
    /// Amplitude of the trunk's pitch sway with the gait (twice per stride), radians.
    pub pitch_gait: f32,
    /// Upstream latency (exposure to the frame's delivery), seconds: uniform
    /// per walk in [lo, hi]. The loop applies it ([`NoiseState::latency_s`]).
    pub latency_s: [f32; 2],
    /// The navigation app's own localisation error, metres: a constant
    /// offset per walk (and per map) of a magnitude uniform in [lo, hi], in
    /// a uniform direction ([`NoiseState::app_error`]).
    pub app_error_m: [f32; 2],
}

impl NoiseConfig {
    /// A monocular SLAM and AlphaPose stack on a chest camera: the preset
    /// [`Perception::Monocular`], and the old `--noise`.
    pub fn monocular() -> Self {
        NoiseConfig {
            slam_scale_sigma: 0.3,
            drift_m: 0.01,
            drift_yaw: 0.002,
            loss_per_min: 0.5,
            keypoint_jitter_px: 1.5,
            keypoint_dropout: 0.05,
            missed_detection: 0.03,
            ..NoiseConfig::default()
        }
    }

    /// The same as [`NoiseConfig::monocular`] (the name predates the presets).
    pub fn realistic() -> Self {
        NoiseConfig::monocular()
    }

    /// A visual-inertial SLAM, detector, tracker and chest mount as a real
    /// stack delivers them: the preset [`Perception::Realistic`]. Each value
    /// and its source (or the lack of one): docs/perception.md.
    pub fn visual_inertial() -> Self {
        NoiseConfig {
            slam_scale_sigma: 0.03,
            drift_m: 0.002,
            drift_yaw: 0.0005,
            drift_walk_m: 0.04,
            drift_walk_yaw: 0.003,
            loss_per_min: 0.1,
            keypoint_jitter_px: 1.5,
            keypoint_dropout: 0.05,
            missed_detection: 0.03,
            box_jitter_px: 1.0,
            box_jitter_frac: 0.03,
            detect_half_px: 20.0,
            detect_width_px: 4.0,
            miss_per_hidden: 0.8,
            id_switch_per_min: 1.0,
            track_max_age_s: 1.0,
            pitch_mean: 3f32.to_radians(),
            pitch_sigma: 3f32.to_radians(),
            pitch_gait: 1f32.to_radians(),
            latency_s: [0.05, 0.1],
            app_error_m: [1.5, 2.0],
        }
    }

    pub fn is_off(&self) -> bool {
        *self == NoiseConfig::default()
    }

    fn detector_on(&self) -> bool {
        self.keypoint_jitter_px != 0.0
            || self.keypoint_dropout != 0.0
            || self.missed_detection != 0.0
    }

    fn misses_grow(&self) -> bool {
        self.detect_half_px > 0.0 || self.miss_per_hidden > 0.0
    }

    fn boxes_jitter(&self) -> bool {
        self.box_jitter_px > 0.0 || self.box_jitter_frac > 0.0
    }

    fn ids_change(&self) -> bool {
        self.id_switch_per_min > 0.0 || self.track_max_age_s > 0.0
    }
}

/// People whose track ids are remembered: a frame's people plus those
/// recently out of view (a slot unused for longer than the re-birth age is
/// reused first, the oldest otherwise).
const TRACK_SLOTS: usize = 8 * MAX_PEOPLE;
/// Track ids the tracker gives are counted from here, clear of the world's
/// walker ids (a frame with two people under one id would be rejected).
pub const FIRST_TRACK_ID: u32 = 1 << 20;
/// Stream tags of the sources added with the presets.
const WALK_STREAM: u64 = 0x5741_4C4B;
const DETECTOR_STREAM: u64 = 0x4445_5445;

/// One remembered person: true walker id, reported track id, last reported.
#[derive(Clone, Copy, Debug)]
struct Slot {
    truth: u32,
    id: u32,
    last_s: f32,
}

/// The noise of one episode as it unfolds.
pub struct NoiseState {
    cfg: NoiseConfig,
    /// The stream of the sources that predate the presets (SLAM drift and
    /// losses, keypoints, plain misses), drawn in their old order.
    rng: Rng,
    /// Per-walk draws, distance drift and app error redraws.
    walk: Rng,
    /// Size and occlusion misses, box jitter, id switches.
    det: Rng,
    scale: f32,
    /// Accumulated drift and re-initialisation offsets: x, z, yaw.
    offset: [f32; 3],
    /// Current loss span: (end time, state).
    loss: Option<(f32, TrackState)>,
    last: Option<WearerPose>,
    /// Re-initialisations so far (the map the poses are in).
    epoch: u32,
    app: [f32; 2],
    latency_s: f32,
    mount_pitch: f32,
    /// Pitch of the last [`NoiseState::camera_pose`].
    pitch: f32,
    /// True floor position at the last pose (distance drift).
    at: Option<[f32; 2]>,
    /// Time of the last pose, and of the last detection pass.
    clock_s: f32,
    detect_s: Option<f32>,
    tracks: heapless::Vec<Slot, TRACK_SLOTS>,
    next_id: u32,
}

impl NoiseState {
    pub fn new(cfg: &NoiseConfig, mut rng: Rng) -> Self {
        // Forked from copies, so the old stream is untouched by the new ones.
        let mut walk = rng.clone().fork(WALK_STREAM);
        let det = rng.clone().fork(DETECTOR_STREAM);
        let scale = (cfg.slam_scale_sigma * rng.normal()).exp();
        let latency_s = walk.range(cfg.latency_s[0], cfg.latency_s[1]);
        let mount_pitch = cfg.pitch_mean + cfg.pitch_sigma * walk.normal();
        let app = draw_app_error(&mut walk, cfg.app_error_m);
        NoiseState {
            cfg: cfg.clone(),
            rng,
            walk,
            det,
            scale,
            offset: [0.0; 3],
            loss: None,
            last: None,
            epoch: 0,
            app,
            latency_s,
            mount_pitch,
            pitch: 0.0,
            at: None,
            clock_s: 0.0,
            detect_s: None,
            tracks: heapless::Vec::new(),
            next_id: FIRST_TRACK_ID,
        }
    }

    /// The true camera pose to render with: the wearer's, pitched by the
    /// walk's mounting pitch and the trunk's sway at gait `phase` (radians,
    /// the walker's). Later [`NoiseState::pose`] calls report this pitch.
    pub fn camera_pose(&mut self, truth: &Wearer, phase: f32) -> WearerPose {
        let g = self.cfg.pitch_gait;
        let sway = if g == 0.0 {
            0.0
        } else {
            g * (2.0 * phase).cos()
        };
        self.pitch = self.mount_pitch + sway;
        truth.pose_pitched(self.pitch, TrackState::Tracking)
    }

    /// The pose SLAM reports for the true camera (x, z, heading, bob) at time
    /// t. Its orientation carries the camera's pitch (gravity makes pitch
    /// observable to a visual-inertial tracker; yaw drifts).
    pub fn pose(&mut self, x: f32, z: f32, heading: f32, bob: f32, t: f32, dt: f32) -> WearerPose {
        let c = self.cfg.clone();
        self.clock_s = t;
        if c.is_off() {
            return pose_of(x, z, heading, self.pitch, bob, TrackState::Tracking);
        }
        let sq = dt.max(0.0).sqrt();
        self.offset[0] += c.drift_m * sq * self.rng.normal();
        self.offset[1] += c.drift_m * sq * self.rng.normal();
        self.offset[2] += c.drift_yaw * sq * self.rng.normal();
        let moved = self.at.map_or(0.0, |a| (x - a[0]).hypot(z - a[1]));
        self.at = Some([x, z]);
        if (c.drift_walk_m > 0.0 || c.drift_walk_yaw > 0.0) && moved > 0.0 {
            let sq = moved.sqrt();
            self.offset[0] += c.drift_walk_m * sq * self.walk.normal();
            self.offset[1] += c.drift_walk_m * sq * self.walk.normal();
            self.offset[2] += c.drift_walk_yaw * sq * self.walk.normal();
        }
        if let Some((end, state)) = self.loss
            && t >= end
        {
            self.loss = None;
            if state == TrackState::Lost {
                // A new map: the reported frame jumps by a random offset,
                // and the navigation app registers itself to it afresh.
                self.offset[0] += self.rng.range(-2.0, 2.0);
                self.offset[1] += self.rng.range(-2.0, 2.0);
                self.offset[2] += self.rng.range(-0.5, 0.5);
                self.epoch += 1;
                self.app = draw_app_error(&mut self.walk, c.app_error_m);
            }
        }
        if self.loss.is_none() && self.rng.chance(c.loss_per_min / 60.0 * dt) {
            self.loss = Some(if self.rng.chance(0.6) {
                (t + self.rng.range(0.2, 0.8), TrackState::Relocalising)
            } else {
                (t + self.rng.range(0.5, 2.0), TrackState::Lost)
            });
        }
        let state = self.loss.map_or(TrackState::Tracking, |(_, s)| s);
        if state == TrackState::Lost
            && let Some(mut p) = self.last
        {
            // A lost tracker repeats its last pose, flagged.
            p.state = TrackState::Lost;
            return p;
        }
        let [sx, sz] = self.to_slam([x, z]);
        let p = pose_of(
            sx,
            sz,
            heading + self.offset[2],
            self.pitch,
            self.scale * bob,
            state,
        );
        self.last = Some(p);
        p
    }

    /// Where a world floor point `[x, z]` lies in the SLAM frame the poses
    /// are reported in now (after the last [`NoiseState::pose`]): drift and
    /// re-initialisations rotate and shift the map, then its scale applies.
    /// Relative to the reported pose, a point is where it truly is relative
    /// to the wearer, times the SLAM scale.
    pub fn to_slam(&self, p: [f32; 2]) -> [f32; 2] {
        let [rx, rz] = self.to_slam_orientation(p);
        [
            self.scale * (rx + self.offset[0]),
            self.scale * (rz + self.offset[1]),
        ]
    }

    /// A world floor direction (metres, not a point) in the SLAM frame's
    /// orientation, unscaled: where a person lies relative to the wearer,
    /// in metres, as the runtime's people model places them.
    pub fn to_slam_orientation(&self, v: [f32; 2]) -> [f32; 2] {
        let (s, co) = self.offset[2].sin_cos();
        [co * v[0] + s * v[1], -s * v[0] + co * v[1]]
    }

    /// The tracker's current ids and the true walker each stands for.
    pub fn track_ids(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        self.tracks.iter().map(|s| (s.id, s.truth))
    }

    /// Re-initialisations so far: when it changes, the map the poses are in
    /// has changed, and a goal given in the old one points elsewhere.
    pub fn epoch(&self) -> u32 {
        self.epoch
    }

    /// The navigation app's localisation error in force, a world offset
    /// (metres) to add to the true goal: drawn per walk and again at each
    /// re-initialisation.
    pub fn app_error(&self) -> [f32; 2] {
        self.app
    }

    /// The walk's upstream latency, seconds (0 unless configured).
    pub fn latency_s(&self) -> f32 {
        self.latency_s
    }

    /// The SLAM scale factor of this walk (1: metric).
    pub fn scale(&self) -> f32 {
        self.scale
    }

    /// The camera's pitch at the last [`NoiseState::camera_pose`], radians down.
    pub fn pitch(&self) -> f32 {
        self.pitch
    }

    /// Detector noise on the people of one frame, as [`NoiseState::detect`]
    /// without visibility (sizes from the boxes, nothing hidden) at the time
    /// of the last pose.
    pub fn people(&mut self, cam: &Camera, people: &mut heapless::Vec<Person, MAX_PEOPLE>) {
        let t = self.clock_s;
        self.detect(cam, t, people, &[]);
    }

    /// The detector and tracker on the people of the frame at time `t`
    /// (seconds): misses (at random, more for small and hidden people),
    /// keypoint and box jitter, and track ids as a tracker gives them
    /// (re-born after a gap, switched at random). `vis[i]` is how well
    /// `people[i]` is seen (`camera::observe_people_seen`); people beyond
    /// `vis` are judged by their box alone.
    pub fn detect(
        &mut self,
        cam: &Camera,
        t: f32,
        people: &mut heapless::Vec<Person, MAX_PEOPLE>,
        vis: &[Visibility],
    ) {
        let c = &self.cfg;
        let (legacy, grow, boxes, ids) = (
            c.detector_on(),
            c.misses_grow(),
            c.boxes_jitter(),
            c.ids_change(),
        );
        if !(legacy || grow || boxes || ids) {
            return;
        }
        let (miss, drop, jit) = (c.missed_detection, c.keypoint_dropout, c.keypoint_jitter_px);
        let (half, width, per_hidden) = (c.detect_half_px, c.detect_width_px, c.miss_per_hidden);
        let (bj_px, bj_frac) = (c.box_jitter_px, c.box_jitter_frac);
        let switch_p = c.id_switch_per_min / 60.0 * self.detect_s.map_or(0.0, |d| (t - d).max(0.0));
        let max_age = c.track_max_age_s;
        self.detect_s = Some(t);
        let (w, h) = (cam.width as f32 - 1.0, cam.height as f32 - 1.0);
        let mut kept: heapless::Vec<Person, MAX_PEOPLE> = heapless::Vec::new();
        for (i, p) in people.iter().enumerate() {
            if legacy && self.rng.chance(miss) {
                continue;
            }
            let [x0, y0, x1, y1] = p.bbox;
            if grow {
                let v = vis.get(i);
                let tall = v.map_or(y1 - y0, |v| v.height_px);
                let small = if half > 0.0 {
                    1.0 / (1.0 + ((tall - half) / width.max(1e-3)).exp())
                } else {
                    0.0
                };
                let hidden = (per_hidden * v.map_or(0.0, |v| v.hidden)).clamp(0.0, 1.0);
                if self.det.chance(1.0 - (1.0 - small) * (1.0 - hidden)) {
                    continue;
                }
            }
            let mut p = *p;
            if legacy {
                for k in p.keypoints.iter_mut().filter(|k| k.conf > 0.0) {
                    if self.rng.chance(drop) {
                        k.conf = 0.0;
                        continue;
                    }
                    k.x = (k.x + jit * self.rng.normal()).clamp(0.0, w);
                    k.y = (k.y + jit * self.rng.normal()).clamp(0.0, h);
                }
            }
            if boxes {
                let s = bj_px + bj_frac * (y1 - y0);
                let cx = 0.5 * (x0 + x1) + s * self.det.normal();
                let cy = 0.5 * (y0 + y1) + s * self.det.normal();
                let hw = 0.5 * (x1 - x0 + s * self.det.normal()).max(1.0);
                let hh = 0.5 * (y1 - y0 + s * self.det.normal()).max(1.0);
                // An edge cut by the image border stays there: a detector
                // cannot place it beyond the picture.
                let keep = |old: f32, new: f32, lim: f32| {
                    if old <= 0.0 || old >= lim {
                        old
                    } else {
                        new.clamp(0.0, lim)
                    }
                };
                p.bbox = [
                    keep(x0, cx - hw, w),
                    keep(y0, cy - hh, h),
                    keep(x1, cx + hw, w),
                    keep(y1, cy + hh, h),
                ];
                // Clamped ends could cross only when an edge was kept.
                if p.bbox[0] > p.bbox[2] {
                    p.bbox[0] = p.bbox[2];
                }
                if p.bbox[1] > p.bbox[3] {
                    p.bbox[1] = p.bbox[3];
                }
            }
            if ids {
                p.track_id = self.track_id(p.track_id, t, max_age, switch_p);
            }
            let _ = kept.push(p);
        }
        *people = kept;
    }

    /// The tracker's id for true walker `truth` seen at `t`.
    fn track_id(&mut self, truth: u32, t: f32, max_age: f32, switch_p: f32) -> u32 {
        let stale = |s: &Slot| max_age > 0.0 && t - s.last_s > max_age;
        if let Some(i) = self.tracks.iter().position(|s| s.truth == truth) {
            let reborn = stale(&self.tracks[i]);
            // Drawn every time, so the stream does not depend on the ages.
            let switched = self.det.chance(switch_p);
            if reborn || switched {
                self.tracks[i].id = self.next_id;
                self.next_id = self.next_id.wrapping_add(1);
            }
            self.tracks[i].last_s = t;
            return self.tracks[i].id;
        }
        if self.tracks.is_full() {
            let i = match self.tracks.iter().position(stale) {
                Some(i) => i,
                None => (0..self.tracks.len())
                    .min_by(|&a, &b| self.tracks[a].last_s.total_cmp(&self.tracks[b].last_s))
                    .unwrap_or(0),
            };
            self.tracks.swap_remove(i);
        }
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1);
        let _ = self.tracks.push(Slot {
            truth,
            id,
            last_s: t,
        });
        id
    }
}

fn draw_app_error(rng: &mut Rng, range: [f32; 2]) -> [f32; 2] {
    let m = rng.range(range[0], range[1]);
    let a = rng.range(0.0, std::f32::consts::TAU);
    [m * a.sin(), m * a.cos()]
}

pub(super) fn pose_of(
    x: f32,
    z: f32,
    heading: f32,
    pitch: f32,
    bob: f32,
    state: TrackState,
) -> WearerPose {
    WearerPose {
        position: [x, bob, z],
        orientation: orientation(heading, pitch),
        state,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{KEYPOINTS, Keypoint};
    use crate::geom::{iso_of, yaw_of};

    const FPS: f32 = 15.0;

    /// A person `d` metres ahead, `x` to the side, as the camera draws one
    /// 1.7 m tall (box and a few keypoints), and how well it is seen.
    fn person(cam: &Camera, id: u32, d: f32, x: f32, hidden: f32) -> (Person, Visibility) {
        let u = cam.cx + cam.fx * x / d;
        let top = cam.cy - cam.fy * 0.4 / d;
        let feet = cam.cy + cam.fy * 1.3 / d;
        let half = 0.2 * (feet - top);
        let mut keypoints = [Keypoint {
            x: 0.0,
            y: 0.0,
            conf: 0.0,
        }; KEYPOINTS];
        for (j, k) in keypoints.iter_mut().enumerate().take(8) {
            *k = Keypoint {
                x: u,
                y: top + j as f32 * (feet - top) / 8.0,
                conf: 0.9,
            };
        }
        let p = Person {
            track_id: id,
            center: [u, 0.5 * (top + feet)],
            bbox: [u - half, top, u + half, feet],
            keypoints,
        };
        let v = Visibility {
            depth_m: d,
            height_px: feet - top,
            hidden,
        };
        (p, v)
    }

    fn frame_of(
        cam: &Camera,
        rows: &[(u32, f32, f32, f32)],
    ) -> (
        heapless::Vec<Person, MAX_PEOPLE>,
        heapless::Vec<Visibility, MAX_PEOPLE>,
    ) {
        let mut ps = heapless::Vec::new();
        let mut vs = heapless::Vec::new();
        for &(id, d, x, hidden) in rows {
            let (p, v) = person(cam, id, d, x, hidden);
            ps.push(p).unwrap();
            vs.push(v).unwrap();
        }
        (ps, vs)
    }

    /// A wearer walking a slow curve at 1.2 m/s: (x, z, heading, bob, phase) at frame k.
    fn walker(k: u32) -> (f32, f32, f32, f32, f32) {
        let t = k as f32 / FPS;
        let heading = 0.3 * (0.05 * t).sin();
        let x = 1.2 * t * heading.sin();
        let z = 1.2 * t * heading.cos();
        let phase = (std::f32::consts::TAU * 1.2 * t / 1.4) % std::f32::consts::TAU;
        (x, z, heading, 0.015 * (2.0 * phase).sin(), phase)
    }

    /// Everything a walk of `frames` frames reports under `cfg` and seed.
    fn replay(cfg: &NoiseConfig, seed: u64, frames: u32) -> Vec<String> {
        let cam = Camera::default();
        let mut n = NoiseState::new(cfg, Rng::new(seed).fork(1));
        let mut out = vec![format!("{} {}", n.latency_s(), n.scale())];
        for k in 0..frames {
            let (x, z, h, bob, phase) = walker(k);
            let t = k as f32 / FPS;
            let truth = Wearer {
                x,
                z,
                heading: h,
                bob,
            };
            let cam_pose = n.camera_pose(&truth, phase);
            let (mut ps, vs) = frame_of(
                &cam,
                &[(1, 3.0, 0.5, 0.0), (2, 9.0, -1.0, 0.3), (3, 15.0, 2.0, 0.0)],
            );
            n.detect(&cam, t, &mut ps, &vs);
            let pose = n.pose(x, z, h, bob, t, 1.0 / FPS);
            out.push(format!(
                "{cam_pose:?}{pose:?}{ps:?}{:?}{}{:?}",
                n.to_slam([3.0, 4.0]),
                n.epoch(),
                n.app_error()
            ));
        }
        out
    }

    #[test]
    fn every_preset_is_deterministic_for_a_seed() {
        for p in Perception::ALL {
            let cfg = p.config();
            let a = replay(&cfg, 11, 600);
            assert_eq!(a, replay(&cfg, 11, 600), "{p}: same seed, same stream");
            if p != Perception::Clean {
                assert_ne!(
                    a,
                    replay(&cfg, 12, 600),
                    "{p}: another seed, another stream"
                );
            }
        }
        assert_eq!("realistic".parse::<Perception>(), Ok(Perception::Realistic));
        assert!("noisy".parse::<Perception>().unwrap_err().contains("noisy"));
        assert_eq!(Perception::Monocular.config(), NoiseConfig::realistic());
        assert!(Perception::Clean.config().is_off());
    }

    #[test]
    fn clean_perception_is_the_identity() {
        let cam = Camera::default();
        let mut n = NoiseState::new(&Perception::Clean.config(), Rng::new(3));
        assert_eq!(
            (n.latency_s(), n.app_error(), n.scale()),
            (0.0, [0.0, 0.0], 1.0)
        );
        for k in 0..300 {
            let (x, z, h, bob, phase) = walker(k);
            let t = k as f32 / FPS;
            let truth = Wearer {
                x,
                z,
                heading: h,
                bob,
            };
            assert_eq!(
                n.camera_pose(&truth, phase),
                truth.pose(TrackState::Tracking)
            );
            let (mut ps, vs) = frame_of(&cam, &[(4, 2.0, 0.0, 0.0), (9, 25.0, 1.0, 0.6)]);
            let before = ps.clone();
            n.detect(&cam, t, &mut ps, &vs);
            assert_eq!(ps, before);
            let pose = n.pose(x, z, h, bob, t, 1.0 / FPS);
            assert_eq!(pose, truth.pose(TrackState::Tracking));
            assert_eq!(n.to_slam([x + 1.0, z - 2.0]), [x + 1.0, z - 2.0]);
        }
        assert_eq!(n.epoch(), 0);
    }

    /// Heading of a point from the pose, and its distance, in the frame the pose is given in.
    fn relative(pose: &WearerPose, p: [f32; 2]) -> (f32, f32) {
        let yaw = yaw_of(&iso_of(pose).rotation);
        let (dx, dz) = (p[0] - pose.position[0], p[1] - pose.position[2]);
        (crate::geom::wrap_pi(dx.atan2(dz) - yaw), dx.hypot(dz))
    }

    #[test]
    fn the_slam_frame_of_the_goal_agrees_with_the_pose() {
        // Monocular (large scale error) with frequent re-initialisations,
        // and the realistic stack's pitch and drift with the distance walked.
        let cfg = NoiseConfig {
            loss_per_min: 20.0,
            drift_walk_m: 0.04,
            drift_walk_yaw: 0.003,
            pitch_mean: 0.1,
            pitch_gait: 0.02,
            app_error_m: [1.5, 2.0],
            ..NoiseConfig::monocular()
        };
        let goal = [4.0, 30.0];
        let mut n = NoiseState::new(&cfg, Rng::new(5));
        assert!(
            (n.scale() - 1.0).abs() > 0.01,
            "seed 5 gives a visible scale error"
        );
        let (mut epochs, mut apps) = (0, vec![n.app_error()]);
        for k in 0..1800 {
            let (x, z, h, bob, phase) = walker(k);
            let truth = Wearer {
                x,
                z,
                heading: h,
                bob,
            };
            n.camera_pose(&truth, phase);
            let before = n.epoch();
            let pose = n.pose(x, z, h, bob, k as f32 / FPS, 1.0 / FPS);
            if n.epoch() != before {
                epochs += 1;
                apps.push(n.app_error());
            }
            if pose.state == TrackState::Lost {
                continue;
            }
            // The goal in the SLAM frame, seen from the SLAM pose, is where it
            // truly is from the wearer: same bearing, distance times the scale.
            let (b_slam, d_slam) = relative(&pose, n.to_slam(goal));
            let (b_true, d_true) = relative(&truth.pose(TrackState::Tracking), goal);
            assert!(
                (b_slam - b_true).abs() < 1e-3,
                "frame {k}: {b_slam} vs {b_true}"
            );
            assert!((d_slam - n.scale() * d_true).abs() < 1e-3 * d_slam.max(1.0));
            // The reported orientation carries the pitch, and its yaw is still the heading's.
            let fwd = iso_of(&pose).rotation * nalgebra::Vector3::z();
            assert!((fwd.y.asin() - n.pitch()).abs() < 1e-4, "frame {k}: pitch");
        }
        assert!(epochs >= 3, "re-initialisations: {epochs}");
        assert_eq!(n.epoch(), epochs);
        for w in apps.windows(2) {
            assert_ne!(w[0], w[1], "the app error is drawn again with every map");
        }
        for a in &apps {
            let m = a[0].hypot(a[1]);
            assert!((1.5..=2.0).contains(&m), "app error {m} m");
        }
    }

    /// Track id changes of person 1, always in view, over `s` seconds.
    fn switches(cfg: &NoiseConfig, s: f32) -> usize {
        let cam = Camera::default();
        let mut n = NoiseState::new(cfg, Rng::new(8));
        let mut last = None;
        let mut changes = 0;
        for k in 0..(s * FPS) as u32 {
            let (mut ps, vs) = frame_of(&cam, &[(1, 4.0, 0.0, 0.0), (2, 5.0, 1.5, 0.0)]);
            n.detect(&cam, k as f32 / FPS, &mut ps, &vs);
            let id = ps[0].track_id;
            assert!(id >= FIRST_TRACK_ID && ps[1].track_id != id);
            changes += usize::from(last.is_some_and(|l| l != id));
            last = Some(id);
        }
        changes
    }

    #[test]
    fn track_ids_switch_at_the_configured_rate_and_are_reborn_after_a_gap() {
        // 6 switches a minute for 20 minutes: 120 expected (Poisson sd 11).
        let only = |per_min| NoiseConfig {
            id_switch_per_min: per_min,
            ..NoiseConfig::default()
        };
        let n = switches(&only(6.0), 1200.0);
        assert!((90..=150).contains(&n), "{n} switches, 120 expected");
        let n = switches(&only(1.0), 1200.0);
        assert!((10..=32).contains(&n), "{n} switches, 20 expected");

        // Re-birth: back after 0.5 s keeps the id, after 1.5 s gets a new one.
        let cfg = NoiseConfig {
            track_max_age_s: 1.0,
            ..NoiseConfig::default()
        };
        let cam = Camera::default();
        let mut n = NoiseState::new(&cfg, Rng::new(1));
        let mut id_at = |t: f32| {
            let (mut ps, vs) = frame_of(&cam, &[(7, 4.0, 0.0, 0.0)]);
            n.detect(&cam, t, &mut ps, &vs);
            ps[0].track_id
        };
        let first = id_at(0.0);
        assert_eq!(id_at(0.5), first, "a short gap keeps the track");
        let reborn = id_at(2.0);
        assert_ne!(reborn, first, "a long gap re-births it");
        assert_eq!(id_at(2.1), reborn);
    }

    /// Share of frames in which a person at `d` metres, `hidden` hidden, is detected.
    fn detected(cfg: &NoiseConfig, d: f32, hidden: f32) -> f32 {
        let cam = Camera::default();
        let mut n = NoiseState::new(cfg, Rng::new(21));
        let frames = 3000;
        let mut seen = 0;
        for k in 0..frames {
            let (mut ps, vs) = frame_of(&cam, &[(1, d, 0.0, hidden)]);
            n.detect(&cam, k as f32 / FPS, &mut ps, &vs);
            seen += ps.len();
        }
        seen as f32 / frames as f32
    }

    #[test]
    fn detections_fall_off_with_distance_and_occlusion() {
        let cfg = Perception::Realistic.config();
        let at: Vec<f32> = [3.0, 8.0, 12.0, 16.0, 22.0]
            .iter()
            .map(|&d| detected(&cfg, d, 0.0))
            .collect();
        for w in at.windows(2) {
            assert!(w[1] < w[0] - 0.03, "rates by distance {at:?}");
        }
        assert!(at[0] > 0.95 && at[4] < 0.2, "rates by distance {at:?}");
        let hidden = detected(&cfg, 3.0, 0.5);
        assert!(
            (hidden - 0.6 * at[0]).abs() < 0.05,
            "half hidden: {hidden} of {}",
            at[0]
        );
        // The monocular preset's misses do not depend on either.
        let mono = NoiseConfig::monocular();
        let (near, far) = (detected(&mono, 3.0, 0.5), detected(&mono, 22.0, 0.0));
        assert!((near - far).abs() < 0.02 && (near - 0.97).abs() < 0.02);
    }

    #[test]
    fn boxes_jitter_more_for_smaller_people_and_stay_in_the_image() {
        let cam = Camera::default();
        let cfg = NoiseConfig {
            box_jitter_px: 1.0,
            box_jitter_frac: 0.03,
            ..NoiseConfig::default()
        };
        let mut n = NoiseState::new(&cfg, Rng::new(4));
        // Relative spread of the box width, near and far; and a person
        // whose box is cut by the bottom of the image.
        let (mut near, mut far) = (Vec::new(), Vec::new());
        let bottom = cam.height as f32 - 1.0;
        for k in 0..2000 {
            let rows = [(1, 2.5, 0.0, 0.0), (2, 15.0, 1.0, 0.0), (3, 3.0, -1.0, 0.0)];
            let (mut ps, vs) = frame_of(&cam, &rows);
            let w0 = [ps[0].bbox[2] - ps[0].bbox[0], ps[1].bbox[2] - ps[1].bbox[0]];
            ps[2].bbox[3] = bottom;
            n.detect(&cam, k as f32 / FPS, &mut ps, &vs);
            assert_eq!(ps[2].bbox[3], bottom, "a border edge stays on the border");
            for p in &ps {
                let [x0, y0, x1, y1] = p.bbox;
                assert!(0.0 <= x0 && x0 <= x1 && x1 < cam.width as f32);
                assert!(0.0 <= y0 && y0 <= y1 && y1 < cam.height as f32);
            }
            near.push((ps[0].bbox[2] - ps[0].bbox[0]) / w0[0]);
            far.push((ps[1].bbox[2] - ps[1].bbox[0]) / w0[1]);
        }
        let sd = |v: &[f32]| {
            let m = v.iter().sum::<f32>() / v.len() as f32;
            (v.iter().map(|x| (x - m) * (x - m)).sum::<f32>() / v.len() as f32).sqrt()
        };
        let (sn, sf) = (sd(&near), sd(&far));
        // σ = 1 px + 3 % of the height: 10 % of the width at 2.5 m, 23 % at 15 m.
        assert!(
            sf > 1.8 * sn && sn > 0.05,
            "relative spread near {sn}, far {sf}"
        );
    }

    #[test]
    fn per_walk_draws_stay_in_their_ranges_and_vary_by_walk() {
        let cfg = Perception::Realistic.config();
        let mut lat = Vec::new();
        let mut pitch = Vec::new();
        for seed in 0..200 {
            let mut n = NoiseState::new(&cfg, Rng::new(seed));
            lat.push(n.latency_s());
            let w = Wearer {
                x: 0.0,
                z: 0.0,
                heading: 0.0,
                bob: 0.0,
            };
            n.camera_pose(&w, 0.0);
            pitch.push(n.pitch() - cfg.pitch_gait);
        }
        assert!(lat.iter().all(|l| (0.05..0.1).contains(l)));
        let spread = |v: &[f32]| {
            v.iter().copied().fold(f32::MIN, f32::max) - v.iter().copied().fold(f32::MAX, f32::min)
        };
        assert!(spread(&lat) > 0.04);
        let mean = pitch.iter().sum::<f32>() / pitch.len() as f32;
        assert!(
            (mean - cfg.pitch_mean).abs() < 0.01,
            "mounting pitch mean {mean}"
        );
        assert!(spread(&pitch) > 4.0 * cfg.pitch_sigma);
    }
}
