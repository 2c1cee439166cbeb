//! Optional imperfections of the upstream camera stack, all off by default:
//! monocular SLAM has no metric scale and drifts, trackers lose and regain the
//! map, pose detectors jitter, drop keypoints and miss people. A model trained
//! only on perfect inputs would meet these for the first time on the board.

use crate::frame::{Camera, MAX_PEOPLE, Person, TrackState, WearerPose};
use crate::geom::yaw_rotation;

use super::rng::Rng;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct NoiseConfig {
    /// Log-normal sigma of a per-episode SLAM scale factor (0: metric).
    pub slam_scale_sigma: f32,
    /// Random-walk drift of the SLAM position (m/√s) and yaw (rad/√s).
    pub drift_m: f32,
    pub drift_yaw: f32,
    /// Tracking-loss events per minute: short `Relocalising` spans or longer
    /// `Lost` spans, after which the map origin jumps (SLAM re-initialised).
    pub loss_per_min: f32,
    /// Gaussian keypoint jitter (pixels, standard deviation).
    pub keypoint_jitter_px: f32,
    /// Chance that a detected keypoint is dropped (confidence 0).
    pub keypoint_dropout: f32,
    /// Chance per frame that a visible person is not detected.
    pub missed_detection: f32,
}

impl NoiseConfig {
    /// Levels like a monocular SLAM and AlphaPose stack on a chest camera.
    pub fn realistic() -> Self {
        NoiseConfig {
            slam_scale_sigma: 0.3,
            drift_m: 0.01,
            drift_yaw: 0.002,
            loss_per_min: 0.5,
            keypoint_jitter_px: 1.5,
            keypoint_dropout: 0.05,
            missed_detection: 0.03,
        }
    }

    pub fn is_off(&self) -> bool {
        *self == NoiseConfig::default()
    }
}

/// The noise of one episode as it unfolds.
pub struct NoiseState {
    cfg: NoiseConfig,
    rng: Rng,
    scale: f32,
    /// Accumulated drift and re-initialisation offsets: x, z, yaw.
    offset: [f32; 3],
    /// Current loss span: (end time, state).
    loss: Option<(f32, TrackState)>,
    last: Option<WearerPose>,
}

impl NoiseState {
    pub fn new(cfg: &NoiseConfig, mut rng: Rng) -> Self {
        let scale = (cfg.slam_scale_sigma * rng.normal()).exp();
        NoiseState {
            cfg: cfg.clone(),
            rng,
            scale,
            offset: [0.0; 3],
            loss: None,
            last: None,
        }
    }

    /// The pose SLAM reports for the true camera (x, z, heading, bob) at time t.
    pub fn pose(&mut self, x: f32, z: f32, heading: f32, bob: f32, t: f32, dt: f32) -> WearerPose {
        let c = self.cfg.clone();
        if c.is_off() {
            return pose_of(x, z, heading, bob, TrackState::Tracking);
        }
        let sq = dt.max(0.0).sqrt();
        self.offset[0] += c.drift_m * sq * self.rng.normal();
        self.offset[1] += c.drift_m * sq * self.rng.normal();
        self.offset[2] += c.drift_yaw * sq * self.rng.normal();
        if let Some((end, state)) = self.loss
            && t >= end
        {
            self.loss = None;
            if state == TrackState::Lost {
                // A new map: the reported frame jumps by a random offset.
                self.offset[0] += self.rng.range(-2.0, 2.0);
                self.offset[1] += self.rng.range(-2.0, 2.0);
                self.offset[2] += self.rng.range(-0.5, 0.5);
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
        // Drift and scale act in the SLAM map frame: rotate by the yaw offset, then scale.
        let (s, co) = self.offset[2].sin_cos();
        let rx = co * x + s * z;
        let rz = -s * x + co * z;
        let p = pose_of(
            self.scale * (rx + self.offset[0]),
            self.scale * (rz + self.offset[1]),
            heading + self.offset[2],
            self.scale * bob,
            state,
        );
        self.last = Some(p);
        p
    }

    /// Detector noise on the people of one frame.
    pub fn people(&mut self, cam: &Camera, people: &mut heapless::Vec<Person, MAX_PEOPLE>) {
        let c = &self.cfg;
        if c.keypoint_jitter_px == 0.0 && c.keypoint_dropout == 0.0 && c.missed_detection == 0.0 {
            return;
        }
        let (miss, drop, jit) = (c.missed_detection, c.keypoint_dropout, c.keypoint_jitter_px);
        let mut kept: heapless::Vec<Person, MAX_PEOPLE> = heapless::Vec::new();
        for p in people.iter() {
            if self.rng.chance(miss) {
                continue;
            }
            let mut p = *p;
            for k in p.keypoints.iter_mut().filter(|k| k.conf > 0.0) {
                if self.rng.chance(drop) {
                    k.conf = 0.0;
                    continue;
                }
                k.x = (k.x + jit * self.rng.normal()).clamp(0.0, cam.width as f32 - 1.0);
                k.y = (k.y + jit * self.rng.normal()).clamp(0.0, cam.height as f32 - 1.0);
            }
            let _ = kept.push(p);
        }
        *people = kept;
    }
}

pub(super) fn pose_of(x: f32, z: f32, heading: f32, bob: f32, state: TrackState) -> WearerPose {
    let c = yaw_rotation(heading).into_inner();
    WearerPose {
        position: [x, bob, z],
        orientation: [c.i, c.j, c.k, c.w],
        state,
    }
}
