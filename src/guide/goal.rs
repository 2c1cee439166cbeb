//! Goal-directed aiming: the target bearing from a goal the navigation app
//! gives (a point in the SLAM frame), bent away from a person in the path.
//!
//! Why a separate source of direction: without a goal the guide can only
//! point where the forecast says the wearer will walk, which a blind walker
//! who follows the cues makes circular. With a goal the map says where to
//! go; the hazards then bend it (a person in the path, time to contact under
//! the hazard horizon, moves the target to the side they will not pass on)
//! or stop it (STOP outranks every direction, as without a goal).

use crate::frame::Micros;
use crate::geom::{bearing, wrap_pi};

/// Goal steering parameters (from `CueConfig`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct GoalParams {
    /// How far the target is turned off the goal around a person, radians (0: never).
    pub bend_rad: f32,
    /// A bend is kept this long after the person stops being a hazard.
    pub hold_us: Micros,
}

/// The goal and the side of the current bend.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Goal {
    point: [f32; 2],
    /// -1 left, +1 right, while `until` is ahead.
    side: f32,
    until: Micros,
}

impl Goal {
    /// None when the point is not finite (bad input never points anywhere).
    pub fn new(point: [f32; 2]) -> Option<Goal> {
        point.iter().all(|v| v.is_finite()).then_some(Goal {
            point,
            side: 0.0,
            until: 0,
        })
    }

    /// World yaw of the target at frame time `t_us` for a wearer at `pos`
    /// (x, z in the SLAM frame); `hazard` is the predicted lateral offset,
    /// metres (positive right), of a person in the path, if there is one.
    /// None when the wearer stands on the goal (no direction).
    pub fn target(
        &mut self,
        p: &GoalParams,
        t_us: Micros,
        pos: [f32; 2],
        hazard: Option<f32>,
    ) -> Option<f32> {
        let (dx, dz) = (self.point[0] - pos[0], self.point[1] - pos[1]);
        if !(dx.is_finite() && dz.is_finite()) || dx.hypot(dz) < 1e-3 {
            return None;
        }
        let to_goal = bearing(dx, dz);
        if let Some(miss) = hazard.filter(|m| m.is_finite())
            && p.bend_rad > 0.0
        {
            // Keep the side chosen while the bend lasts: flipping it midway
            // would walk the wearer back into the person.
            if t_us >= self.until || self.side == 0.0 {
                self.side = if miss >= 0.0 { -1.0 } else { 1.0 };
            }
            self.until = t_us.saturating_add(p.hold_us);
        }
        if t_us < self.until && self.side != 0.0 {
            Some(wrap_pi(to_goal + self.side * p.bend_rad))
        } else {
            self.side = 0.0;
            Some(to_goal)
        }
    }
}
