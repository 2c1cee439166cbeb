//! Goal-directed aiming: the target bearing from a goal the navigation app
//! gives (a point in the SLAM frame), bent away from a person in the path.
//!
//! Why a separate source of direction: without a goal the guide can only
//! point where the forecast says the wearer will walk, which a blind walker
//! who follows the cues makes circular. With a goal the map says where to
//! go; the hazards then bend it (a person in the path, time to contact under
//! the hazard horizon, moves the target to the side they will not pass on)
//! or stop it (STOP outranks every direction, as without a goal). Once the
//! wearer stands, a person still coming is not stopped for (the wearer has
//! stopped: holding them there only waits for the contact) but stepped
//! away from: the bend becomes a wider step aside.
//!
//! `Pace` is the wearer's walking speed from the frame poses, which tells
//! walking from standing.

use crate::frame::Micros;
use crate::geom::{bearing, wrap_pi};

/// Goal steering parameters (from `CueConfig`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct GoalParams {
    /// How far the target is turned off the goal around a person while the
    /// wearer walks, radians (0: never).
    pub bend_rad: f32,
    /// ...and while the wearer stands (a step aside out of their way), radians.
    pub aside_rad: f32,
    /// A bend is kept this long after the person stops being a hazard.
    pub hold_us: Micros,
}

/// The goal and the side of the current bend.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Goal {
    point: [f32; 2],
    /// -1 left, +1 right, while `until` is ahead.
    side: f32,
    /// The bend's angle, radians: a step aside, once given, lasts its hold.
    angle: f32,
    until: Micros,
}

impl Goal {
    /// None when the point is not finite (bad input never points anywhere).
    pub fn new(point: [f32; 2]) -> Option<Goal> {
        point.iter().all(|v| v.is_finite()).then_some(Goal {
            point,
            side: 0.0,
            angle: 0.0,
            until: 0,
        })
    }

    /// World yaw of the target at frame time `t_us` for a wearer at `pos`
    /// (x, z in the SLAM frame); `hazard` is the predicted lateral offset,
    /// metres (positive right), of a person in the path, if there is one;
    /// `standing` whether the wearer stands (then the bend is a step aside).
    /// None when the wearer stands on the goal (no direction).
    pub fn target(
        &mut self,
        p: &GoalParams,
        t_us: Micros,
        pos: [f32; 2],
        hazard: Option<f32>,
        standing: bool,
    ) -> Option<f32> {
        let (dx, dz) = (self.point[0] - pos[0], self.point[1] - pos[1]);
        if !(dx.is_finite() && dz.is_finite()) || dx.hypot(dz) < 1e-3 {
            return None;
        }
        let to_goal = bearing(dx, dz);
        let angle = if standing { p.aside_rad } else { p.bend_rad };
        if let Some(miss) = hazard.filter(|m| m.is_finite())
            && angle > 0.0
        {
            // Keep the side chosen while the bend lasts: flipping it midway
            // would walk the wearer back into the person. Keep a step aside's
            // angle too: the wearer starting to walk is no reason to turn
            // back towards the person.
            if t_us >= self.until || self.side == 0.0 {
                self.side = if miss >= 0.0 { -1.0 } else { 1.0 };
                self.angle = angle;
            } else {
                self.angle = self.angle.max(angle);
            }
            self.until = t_us.saturating_add(p.hold_us);
        }
        if t_us < self.until && self.side != 0.0 {
            Some(wrap_pi(to_goal + self.side * self.angle))
        } else {
            self.side = 0.0;
            Some(to_goal)
        }
    }

    /// The target of the bend on the other side, if a bend is on at `t_us`.
    pub fn other_side(&self, t_us: Micros, pos: [f32; 2]) -> Option<f32> {
        if t_us >= self.until || self.side == 0.0 {
            return None;
        }
        let (dx, dz) = (self.point[0] - pos[0], self.point[1] - pos[1]);
        Some(wrap_pi(bearing(dx, dz) - self.side * self.angle))
    }

    /// Bends to the other side for the rest of the hold (the chosen side is blocked).
    pub fn flip(&mut self) {
        self.side = -self.side;
    }
}

/// Frame poses kept for the walking speed.
const PACE_SAMPLES: usize = 16;
/// The walking speed is the displacement over about this long, seconds.
const PACE_SPAN_US: Micros = 400_000;

/// The wearer's speed over the last `PACE_SPAN_US` of frame poses.
pub(crate) struct Pace {
    at: heapless::Deque<(Micros, [f32; 2]), PACE_SAMPLES>,
}

impl Pace {
    pub fn new() -> Self {
        Pace {
            at: heapless::Deque::new(),
        }
    }

    /// A usable frame pose (x, z in the SLAM frame) at frame time `t_us`.
    pub fn on_pose(&mut self, t_us: Micros, pos: [f32; 2]) {
        if !pos.iter().all(|v| v.is_finite()) {
            return;
        }
        if self.at.back().is_some_and(|&(t, _)| t >= t_us) {
            self.at.clear();
        }
        while self.at.is_full()
            || self
                .at
                .front()
                .is_some_and(|&(t, _)| t_us - t > 2 * PACE_SPAN_US)
        {
            self.at.pop_front();
        }
        let _ = self.at.push_back((t_us, pos));
    }

    /// Metres per second, or None with less than half the span of poses.
    pub fn speed_mps(&self) -> Option<f32> {
        let &(t1, p1) = self.at.back()?;
        let &(t0, p0) = self.at.iter().find(|&&(t, _)| t1 - t <= PACE_SPAN_US)?;
        if t1 - t0 < PACE_SPAN_US / 2 {
            return None;
        }
        let v = (p1[0] - p0[0]).hypot(p1[1] - p0[1]) / ((t1 - t0) as f32 * 1e-6);
        v.is_finite().then_some(v)
    }
}
