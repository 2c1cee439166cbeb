//! Target bearing: from a predicted path to one direction to walk, and its
//! smoothing across predictions.
//!
//! Separate from the state machine because it is pure geometry plus the
//! sanity checks that decide whether a path may be trusted at all; a path
//! that fails them must not point anywhere (it makes the guide UNCERTAIN).
//!
//! The smoothed target is kept as a world direction (the wearer's SLAM yaw
//! plus the bearing), so that between predictions the wearer's own rotation,
//! seen in the frame poses, is subtracted and the cue stays world-stable.

use nalgebra::Point3;

use crate::frame::Micros;
use crate::geom::{bearing, iso_of7, wrap_pi};
use crate::predict::{MAX_OBS, MAX_PRED, ModelInput, Path};

/// An aim point closer than this carries no usable direction (the wearer is
/// standing still), so it does not update the bearing.
const MIN_AIM_M: f32 = 0.2;

/// Look-ahead and sanity parameters (from `CueConfig`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct AimParams {
    pub lookahead_s: f32,
    pub lookahead_min_m: f32,
    pub lookahead_max_m: f32,
    pub max_speed_mps: f32,
}

/// What one prediction says.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Aim {
    /// Radians in the wearer's frame at the newest observed tick, positive right.
    pub bearing: f32,
    /// Distance to the aim point in the walking plane, metres.
    pub aim_m: f32,
    /// Length of the predicted path over the horizon, metres.
    pub travel_m: f32,
}

impl Aim {
    pub fn has_direction(&self) -> bool {
        self.aim_m >= MIN_AIM_M
    }
}

fn finite(p: &[f32; 7]) -> bool {
    p.iter().all(|v| v.is_finite())
}

/// The aim of a path, or why the path cannot be trusted.
pub(crate) fn aim(p: &AimParams, input: &ModelInput, path: &Path) -> Result<Aim, &'static str> {
    if input.t_obs == 0 || input.t_obs > MAX_OBS || path.len == 0 || path.len > MAX_PRED {
        return Err("malformed path");
    }
    if !(input.dt.is_finite() && input.dt > 0.0) {
        return Err("malformed path");
    }
    let obs = input.observed();
    if !obs.iter().all(finite) || !path.poses().iter().all(finite) {
        return Err("non-finite path");
    }
    let first = &obs[0];
    let cur = &obs[obs.len() - 1];
    let span = (obs.len() - 1) as f32 * input.dt;
    let speed = if span > 0.0 {
        (cur[0] - first[0]).hypot(cur[2] - first[2]) / span
    } else {
        0.0
    };
    let lookahead = (p.lookahead_s * speed).clamp(p.lookahead_min_m, p.lookahead_max_m);
    // Path poses are relative to the first observed pose; the wearer is now at
    // the last observed one.
    let to_now = iso_of7(cur).inverse();
    let (mut px, mut pz) = (0.0f32, 0.0f32);
    let mut travel = 0.0f32;
    let mut chosen: Option<(f32, f32)> = None;
    for pose in path.poses() {
        let q = to_now * Point3::new(pose[0], pose[1], pose[2]);
        let step = (q.x - px).hypot(q.z - pz);
        if !step.is_finite() {
            return Err("non-finite path");
        }
        if step / input.dt > p.max_speed_mps {
            return Err("implausible speed");
        }
        travel += step;
        (px, pz) = (q.x, q.z);
        if chosen.is_none() && q.x.hypot(q.z) >= lookahead {
            chosen = Some((q.x, q.z));
        }
    }
    let (x, z) = chosen.unwrap_or((px, pz));
    let b = bearing(x, z);
    let aim_m = x.hypot(z);
    if !(b.is_finite() && aim_m.is_finite() && travel.is_finite()) {
        return Err("non-finite path");
    }
    Ok(Aim {
        bearing: b,
        aim_m,
        travel_m: travel,
    })
}

/// Recent wearer yaws, for world-stable smoothing.
const YAW_HISTORY: usize = 64;

/// The smoothed target direction.
pub(crate) struct Heading {
    yaws: heapless::Deque<(Micros, f32), YAW_HISTORY>,
    yaw_now: f32,
    /// Unit vector (sin, cos) of the smoothed world direction of the target.
    dir: Option<(f32, f32)>,
}

impl Heading {
    pub fn new() -> Self {
        Heading {
            yaws: heapless::Deque::new(),
            yaw_now: 0.0,
            dir: None,
        }
    }

    /// The wearer's yaw from a frame with a usable pose (frame clock).
    pub fn on_pose(&mut self, t_us: Micros, yaw: f32) {
        if !yaw.is_finite() {
            return;
        }
        if self.yaws.back().is_some_and(|&(t, _)| t > t_us) {
            self.yaws.clear();
        }
        if self.yaws.is_full() {
            self.yaws.pop_front();
        }
        let _ = self.yaws.push_back((t_us, yaw));
        self.yaw_now = yaw;
    }

    /// Yaw of the wearer at frame time `t_us`: the newest frame not after it.
    fn yaw_at(&self, t_us: Micros) -> f32 {
        let mut best = self.yaws.front().map(|&(_, y)| y);
        for &(t, y) in self.yaws.iter() {
            if t <= t_us {
                best = Some(y);
            }
        }
        best.unwrap_or(self.yaw_now)
    }

    /// World yaw of a bearing relative to the wearer at frame time `t0_us`.
    pub fn world_of(&self, t0_us: Micros, bearing: f32) -> f32 {
        wrap_pi(self.yaw_at(t0_us) + bearing)
    }

    /// A new aim (bearing relative to the wearer at frame time `t0_us`);
    /// `alpha` is the weight of the new direction in the circular average.
    pub fn on_aim(&mut self, t0_us: Micros, bearing: f32, alpha: f32) {
        let world = self.yaw_at(t0_us) + bearing;
        let new = (world.sin(), world.cos());
        let v = match self.dir {
            None => new,
            Some(old) => {
                let v = (
                    alpha * new.0 + (1.0 - alpha) * old.0,
                    alpha * new.1 + (1.0 - alpha) * old.1,
                );
                let n = v.0.hypot(v.1);
                // Opposite directions cancel: trust the newest.
                if n.is_finite() && n > 1e-3 {
                    (v.0 / n, v.1 / n)
                } else {
                    new
                }
            }
        };
        if v.0.is_finite() && v.1.is_finite() {
            self.dir = Some(v);
        }
    }

    /// Sets the target to a world direction (yaw in the SLAM frame), unsmoothed:
    /// a goal's direction comes from the map, not from a noisy forecast.
    pub fn set_world(&mut self, yaw: f32) {
        if yaw.is_finite() {
            self.dir = Some((yaw.sin(), yaw.cos()));
        }
    }

    /// World yaw of the target, radians.
    pub fn world_yaw(&self) -> Option<f32> {
        self.dir.map(|(s, c)| s.atan2(c))
    }

    /// Radians relative to the wearer now, positive right.
    pub fn bearing(&self) -> Option<f32> {
        self.dir.map(|(s, c)| wrap_pi(s.atan2(c) - self.yaw_now))
    }

    /// Forget the target (after a gap or standing still, an old target misleads).
    pub fn forget(&mut self) {
        self.dir = None;
    }
}
