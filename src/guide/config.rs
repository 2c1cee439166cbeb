//! The `[cues]` section: every threshold of the cue state machine, with its
//! defaults and the ranges a profile may set. Checked once when the profile
//! loads (`validate`), so the guide itself never sees an unusable value.

use serde::Deserialize;

use crate::check::{Invalid, in_range};

/// Which decides STOP, WAIT and the direction (`docs/cues.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GuideKind {
    /// Looming STOPs, the goal's steering on one frame's people (before issue 24).
    #[default]
    Looming,
    /// The people model and the planner over the cue set (`guide::planner`).
    Planner,
}

/// `[cues]` section. Defaults are the target spec of `docs/cues.md`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CueConfig {
    /// ON zone half-width on entry, degrees (user setting, 5–20).
    pub on_axis_deg: f32,
    /// ON is left above this, degrees; also where BEAR starts.
    pub on_axis_leave_deg: f32,
    /// TURN starts here, degrees.
    pub turn_deg: f32,
    /// BACK is entered above this, degrees.
    pub back_deg: f32,
    /// BACK is left below this, degrees.
    pub back_leave_deg: f32,
    /// Lowering urgency needs this long in the less urgent zone, seconds.
    pub lower_hold_s: f32,
    /// FAIL after this long without a frame or without a prediction, seconds.
    pub fail_after_s: f32,
    /// FAIL is left after input has kept arriving this long, seconds.
    pub fail_recover_s: f32,
    /// STOP when the free path ahead is shorter, metres.
    pub stop_free_m: f32,
    /// STOP when a person in the path would be reached sooner, seconds.
    pub stop_ttc_s: f32,
    /// STOP is left after this long without a hazard, seconds.
    pub stop_clear_s: f32,
    /// Bad predictions in a row that make the guide UNCERTAIN.
    pub uncertain_after: u32,
    /// Good predictions in a row that end UNCERTAIN.
    pub certain_after: u32,
    /// A path implying a faster walk is implausible, metres per second.
    pub max_path_speed_mps: f32,
    /// A path whose first predicted pose is further than this from the
    /// constant-velocity fallback's is not trusted, metres (0.5 s ahead a
    /// walker cannot change velocity by more than about 1.5 m/s).
    pub max_cv_gap_m: f32,
    /// WAIT when the predicted travel over the horizon is shorter, metres.
    pub wait_travel_m: f32,
    /// WAIT is left when the predicted travel reaches this, metres.
    pub wait_leave_m: f32,
    /// Weight of the newest prediction in the circular average of the bearing (1 = none).
    pub bearing_smoothing: f32,
    /// Aim at the first waypoint this many seconds of walking ahead...
    pub lookahead_s: f32,
    /// ...but at least this far, metres...
    pub lookahead_min_m: f32,
    /// ...and at most this far, metres.
    pub lookahead_max_m: f32,
    /// A person whose predicted lateral offset at contact is within this, metres, is in the path.
    pub path_half_width_m: f32,
    /// Height of the chest camera above the floor, metres (depth of people from their feet).
    pub camera_height_m: f32,
    /// Fraction of the depth map width, centred, searched for the free path.
    pub depth_band: f32,
    /// History used to fit a track's looming, seconds.
    pub ttc_window_s: f32,
    /// Least history needed before a time to contact is trusted, seconds.
    pub ttc_min_span_s: f32,
    /// With a goal: the target may turn at most this far off the goal,
    /// degrees, to keep clear of people and obstacles (0: never; STOP alone).
    pub goal_bend_deg: f32,
    /// With a goal: a direction chosen off the goal is kept this long unless it becomes blocked, seconds.
    pub goal_bend_hold_s: f32,
    /// With a goal: a standing wearer is held (WAIT) while someone in the
    /// cued path would be within `stop_ttc_s` of contact if they walked on,
    /// and this long after, seconds (0, the default: never held; holding
    /// trades contacts for fewer late STOPs, `docs/closed-loop.md`).
    pub start_hold_s: f32,
    /// Hazard cues on (the default). Off, the guide gives the goal's bearing
    /// alone, with no STOP, no steering around people and no start hold:
    /// what a navigation app alone tells a blind traveller, the baseline the
    /// closed loop measures guidance against (`docs/closed-loop.md`).
    pub hazards: bool,
    /// Which guide decides STOP, WAIT and the direction.
    pub guide: GuideKind,
    /// Planner: the wearer's walking pace, metres per second.
    pub planner_pace_mps: f32,
    /// Planner: the reaction delay assumed until one is measured, seconds.
    pub planner_reaction_s: f32,
    /// Planner: the wearer's turn rate, degrees per second.
    pub planner_turn_rate_deg_s: f32,
    /// Planner: the wearer's acceleration and braking, m/s².
    pub planner_accel_mps2: f32,
    pub planner_brake_mps2: f32,
    /// Planner: clearance kept beyond bodies touching, metres.
    pub planner_margin_m: f32,
    /// Planner: forecast standard deviations added to the clearance.
    pub planner_widen_sd: f32,
    /// Planner: a direction must keep clear for the reaction and stopping
    /// time plus this, seconds.
    pub planner_safe_extra_s: f32,
    /// Planner: what a radian off the goal costs the way a goal-aware
    /// forecast takes (every other candidate: 1; 0: free when clear).
    pub planner_sighted_weight: f32,
}

impl Default for CueConfig {
    fn default() -> Self {
        CueConfig {
            on_axis_deg: 10.0,
            on_axis_leave_deg: 20.0,
            turn_deg: 45.0,
            back_deg: 110.0,
            back_leave_deg: 100.0,
            lower_hold_s: 1.0,
            fail_after_s: 1.0,
            fail_recover_s: 1.0,
            stop_free_m: 1.5,
            stop_ttc_s: 2.0,
            stop_clear_s: 1.0,
            uncertain_after: 2,
            certain_after: 2,
            max_path_speed_mps: 3.0,
            max_cv_gap_m: 1.5,
            wait_travel_m: 0.5,
            wait_leave_m: 0.75,
            bearing_smoothing: 0.5,
            lookahead_s: 1.5,
            lookahead_min_m: 1.0,
            lookahead_max_m: 3.0,
            path_half_width_m: 0.6,
            camera_height_m: 1.3,
            depth_band: 0.2,
            ttc_window_s: 0.5,
            ttc_min_span_s: 0.3,
            goal_bend_deg: 60.0,
            goal_bend_hold_s: 3.0,
            start_hold_s: 0.0,
            hazards: true,
            guide: GuideKind::Looming,
            planner_pace_mps: 1.2,
            planner_reaction_s: 0.7,
            planner_turn_rate_deg_s: 90.0,
            planner_accel_mps2: 1.0,
            planner_brake_mps2: 2.0,
            planner_margin_m: 0.3,
            planner_widen_sd: 1.0,
            planner_safe_extra_s: 1.0,
            planner_sighted_weight: 0.5,
        }
    }
}

impl CueConfig {
    pub fn validate(&self) -> Result<(), Invalid> {
        in_range("on_axis_deg", self.on_axis_deg, 5.0, 20.0)?;
        in_range("turn_deg", self.turn_deg, 25.0, 90.0)?;
        in_range(
            "on_axis_leave_deg",
            self.on_axis_leave_deg,
            self.on_axis_deg,
            self.turn_deg - 5.0,
        )?;
        in_range("back_deg", self.back_deg, self.turn_deg + 10.0, 170.0)?;
        in_range(
            "back_leave_deg",
            self.back_leave_deg,
            self.turn_deg + 5.0,
            self.back_deg,
        )?;
        in_range("lower_hold_s", self.lower_hold_s, 0.0, 5.0)?;
        in_range("fail_after_s", self.fail_after_s, 0.1, 10.0)?;
        in_range("fail_recover_s", self.fail_recover_s, 0.0, 10.0)?;
        in_range("stop_free_m", self.stop_free_m, 0.3, 5.0)?;
        in_range("stop_ttc_s", self.stop_ttc_s, 0.5, 10.0)?;
        in_range("stop_clear_s", self.stop_clear_s, 0.1, 10.0)?;
        in_range("uncertain_after", self.uncertain_after, 1, 10)?;
        in_range("certain_after", self.certain_after, 1, 10)?;
        in_range("max_path_speed_mps", self.max_path_speed_mps, 1.0, 10.0)?;
        in_range("max_cv_gap_m", self.max_cv_gap_m, 0.3, 10.0)?;
        in_range("wait_travel_m", self.wait_travel_m, 0.1, 3.0)?;
        in_range("wait_leave_m", self.wait_leave_m, self.wait_travel_m, 5.0)?;
        in_range("bearing_smoothing", self.bearing_smoothing, 0.05, 1.0)?;
        in_range("lookahead_s", self.lookahead_s, 0.5, 5.0)?;
        in_range("lookahead_min_m", self.lookahead_min_m, 0.3, 5.0)?;
        in_range(
            "lookahead_max_m",
            self.lookahead_max_m,
            self.lookahead_min_m,
            10.0,
        )?;
        in_range("path_half_width_m", self.path_half_width_m, 0.2, 3.0)?;
        in_range("camera_height_m", self.camera_height_m, 0.3, 2.5)?;
        in_range("depth_band", self.depth_band, 0.05, 1.0)?;
        in_range("ttc_window_s", self.ttc_window_s, 0.2, 2.0)?;
        in_range(
            "ttc_min_span_s",
            self.ttc_min_span_s,
            0.1,
            self.ttc_window_s,
        )?;
        in_range("goal_bend_deg", self.goal_bend_deg, 0.0, 90.0)?;
        in_range("goal_bend_hold_s", self.goal_bend_hold_s, 0.0, 10.0)?;
        in_range("start_hold_s", self.start_hold_s, 0.0, 10.0)?;
        in_range("planner_pace_mps", self.planner_pace_mps, 0.3, 2.5)?;
        in_range("planner_reaction_s", self.planner_reaction_s, 0.2, 2.0)?;
        in_range(
            "planner_turn_rate_deg_s",
            self.planner_turn_rate_deg_s,
            20.0,
            360.0,
        )?;
        in_range("planner_accel_mps2", self.planner_accel_mps2, 0.2, 5.0)?;
        in_range("planner_brake_mps2", self.planner_brake_mps2, 0.5, 8.0)?;
        in_range("planner_margin_m", self.planner_margin_m, 0.0, 2.0)?;
        in_range("planner_widen_sd", self.planner_widen_sd, 0.0, 3.0)?;
        in_range("planner_safe_extra_s", self.planner_safe_extra_s, 0.0, 5.0)?;
        in_range(
            "planner_sighted_weight",
            self.planner_sighted_weight,
            0.0,
            2.0,
        )?;
        Ok(())
    }
}
