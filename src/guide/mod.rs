//! Guidance: from predicted paths and hazards to the cue state machine of
//! `docs/cues.md` (states and transitions; `output` renders them).
//! Owns the hazards, the bearing, the goal's steering, the people model, the
//! planner and the zones; reads only `frame`, `geom`, `check`, `forecast`
//! and `predict`'s types, and must not import window, model, output, runtime
//! or the tooling.
//!
//! Two guides decide STOP, WAIT and the direction (`[cues] guide`): the
//! looming guide described below, and the planner (`planner`, on the people
//! model of `people`), which replaces the goal's steering, the looming STOP
//! and the start hold with one rule, keeping looming as the backstop for
//! frames without a usable pose (`docs/cues.md`, "The planner").
//!
//! Why a single state machine fed by three calls: frames arrive at camera rate
//! and carry hazards and liveness, predictions arrive at 2 Hz and carry the
//! direction, and timeouts must fire even when nothing arrives. Each call
//! first runs time forward to `now`, firing every timeout at the exact moment
//! it expires (so a replay gives identical events whatever the call pattern),
//! then applies its input, then settles the state by priority:
//!
//! FAIL > STOP > UNCERTAIN > WAIT > ON / BEAR / TURN / BACK,
//!
//! except that a STOP, which comes from the frames alone, outranks a FAIL
//! while frames are fresh (FAIL then means missing predictions: at start-up,
//! or a model that stalled), so a person approaching is never hidden behind
//! "guidance off".
//!
//! * FAIL: no frame, or no prediction, for `fail_after_s`; left when both have
//!   kept arriving for `fail_recover_s`. A prediction counts as input even if
//!   the predictor failed: FAIL means the pipeline has stalled, while bad
//!   content is UNCERTAIN. The guide starts in FAIL, so it points nowhere
//!   before it has input and a prediction.
//! * STOP: a depth return closer than `stop_free_m` ahead, or a person in the
//!   path with time to contact below `stop_ttc_s` by the next frame (the
//!   threshold carries one frame interval times how fast that person's time
//!   to contact has been falling, so STOP is never a frame late for the
//!   spec's 2 s, also while they speed up or turn in); held until no frame has
//!   shown a hazard for `stop_clear_s`.
//! * UNCERTAIN: `uncertain_after` bad predictions in a row (degraded input
//!   ticks or frames with an unusable pose, predictor failure, or a path that
//!   fails sanity: non-finite, faster than `max_path_speed_mps`, or a first
//!   step further than `max_cv_gap_m` from constant velocity's); left after
//!   `certain_after` good ones. Also shown when no direction is known yet.
//! * WAIT: predicted travel over the horizon below `wait_travel_m`; left when
//!   it reaches `wait_leave_m` (a small hysteresis band not in the spec, so a
//!   walker shuffling at the threshold does not flap).
//! * Directional zones: see `zone` (hysteresis, urgency and pulse boundaries).
//! * Goal (optional, `with_goal` / `set_goal`, from the navigation app): the
//!   target bearing comes from the goal instead of the forecast, every frame,
//!   turned up to `goal_bend_deg` off it to keep clear of the people seen
//!   and of obstacles (see `goal`); once the wearer stands, a person still
//!   coming is not stopped for but walked away from: a STOP held while they
//!   come only waits for the contact;
//!   the forecast still judges the input (UNCERTAIN), and WAIT is not raised
//!   by the wearer standing still, since the goal says where to go. Without
//!   a goal nothing changes.
//! * `hazards = false`: no STOP, no start hold and no steering around people
//!   or obstacles; with a goal, its bearing alone. What a navigation app
//!   alone gives a blind traveller: the closed loop's baseline.
//!
//! Events are emitted on every state change, and on a side change within a
//! directional zone; only directional events carry a bearing.

mod bearing;
mod config;
mod cue;
mod goal;
mod hazard;
mod people;
mod planner;
mod zone;

pub use config::{CueConfig, GuideKind};
pub use cue::{CueEvent, CueState, Events};
pub use hazard::window_fits;

use crate::forecast::{ConstantVelocity as CvPeople, Forecast, PersonForecast};
use crate::frame::validate::Quality;
use crate::frame::{Camera, Frame, Micros};
use crate::geom::{bearing as yaw_to, iso_of, wrap_pi, yaw_of};
use crate::predict::cv::ConstantVelocity;
use crate::predict::{ModelInput, Path, Predictor};

use bearing::{AimParams, Heading, aim};
use goal::{Goal, GoalParams, Pace};
use hazard::{LoomParams, Looming, free_path_m};
use people::People;
use planner::{Command, Decision, PlanParams, Planner};
use zone::{Change, Thresholds, Zones};

/// Bounds the timeouts fired by one call, so no input can make it spin.
const MAX_STEPS: usize = 64;

fn micros(s: f32) -> Micros {
    if s.is_finite() && s > 0.0 {
        (s as f64 * 1e6).round() as Micros
    } else {
        0
    }
}

fn push(out: &mut Events, ev: CueEvent) {
    if out.is_full() {
        out.remove(0);
    }
    let _ = out.push(ev);
}

pub struct Guide {
    cfg: CueConfig,
    th: Thresholds,
    aim: AimParams,
    loom: LoomParams,
    goal_params: GoalParams,
    camera: Camera,
    fail_after_us: Micros,
    fail_recover_us: Micros,
    stop_clear_us: Micros,
    start_hold_us: Micros,

    state: CueState,
    /// Time of the last call or fired timeout; time never runs backwards.
    clock: Micros,

    last_frame: Option<Micros>,
    last_pred: Option<Micros>,
    failing: bool,
    fail_reason: &'static str,
    /// While failing: since when frames and predictions both arrive again.
    recover_since: Option<Micros>,

    looming: Looming,
    stop_until: Option<Micros>,
    stop_reason: &'static str,

    /// A frame with an unusable pose arrived since the last prediction.
    frame_degraded: bool,
    bad_run: u32,
    good_run: u32,
    uncertain: bool,
    uncertain_reason: &'static str,
    waiting: bool,
    /// With a goal: a standing wearer is held until then (someone in the way).
    hold_until: Option<Micros>,

    heading: Heading,
    zones: Option<Zones>,
    /// Where the navigation app wants the wearer to go (None: follow the forecast).
    goal: Option<Goal>,
    /// The wearer's walking speed, from the frame poses.
    pace: Pace,
    /// Scratch: the people of the newest frame, for the goal's steering.
    movers: hazard::Movers,

    /// Since when a hazard has been in view (for "time from hazard to STOP").
    hazard_since: Option<Micros>,
    hazard_last: Option<Micros>,
    /// Scratch for the constant-velocity sanity check.
    cv_path: Path,
    ttc_s: Option<f32>,
    person_since: Option<Micros>,
    /// The nearest person of the last frame: track, time, time to contact.
    prev_nearest: Option<(u32, Micros, f32)>,
    free_m: Option<f32>,
    /// With `guide = "planner"`: the people model and the planner.
    plan: Option<Box<PlanState>>,
    /// Why a standing wearer is held (WAIT).
    hold_reason: &'static str,
    /// Without a goal: a BEAR warning holds the direction until then.
    warn_until: Option<Micros>,
    /// Where the forecast says the wearer walks (world yaw) and when:
    /// without a goal, the heading the warning mode checks; with one, the
    /// way a goal-aware forecast takes towards it (a sighted walker's), a
    /// candidate of the planner.
    own_way: Option<(Micros, f32)>,
}

/// The planner's side of the guide (`guide = "planner"`), boxed at start-up.
struct PlanState {
    params: PlanParams,
    people: People,
    planner: Planner,
    forecaster: Box<dyn Forecast + Send>,
    forecasts: heapless::Vec<PersonForecast, { people::TRACKS }>,
    /// Constant velocity's forecasts beside another forecaster's, for
    /// safety alone (`with_forecast`); empty with constant velocity.
    union: Option<heapless::Vec<PersonForecast, { people::TRACKS }>>,
}

/// What the hazard detector saw on the newest frame.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct HazardView {
    /// Since when a person has been in the path approaching, or an obstacle
    /// within twice the STOP distance (gaps shorter than `stop_clear_s` bridged).
    pub since_us: Option<Micros>,
    /// Time to contact with the nearest person in the path, seconds.
    pub ttc_s: Option<f32>,
    /// Since when that person has been a hazard (in the path, approaching,
    /// time to contact under 6 s; short gaps bridged).
    pub person_since_us: Option<Micros>,
    /// Free path ahead from depth, metres.
    pub free_m: Option<f32>,
}

/// The fastest fall of a time to contact (seconds per second) the STOP
/// threshold anticipates: faster is estimation noise.
const MAX_TTC_FALL: f32 = 5.0;

/// With a goal, an obstacle ahead is steered around instead of stopped for
/// when the target turns at least this far from straight ahead (the depth
/// band searched for the free path is about ±12° wide).
const GOAL_AROUND_OBSTACLE_RAD: f32 = 0.4363;

const PERSON_STOP: &str = "person approaching";

/// Below this walking speed the wearer stands, m/s (a step is about 0.5 m/s).
const STAND_MPS: f32 = 0.3;

/// The warning mode checks the forecast's heading while it is this recent;
/// after that (predictions missing), the heading of the frame poses.
const OWN_WAY_FRESH_US: Micros = 1_000_000;

/// Longest frame interval added to the STOP time-to-contact threshold.
const MAX_FRAME_GAP_US: Micros = 200_000;

impl Guide {
    /// A guide for the default camera (480 × 270).
    pub fn new(cfg: &CueConfig) -> Self {
        Guide::with_camera(cfg, &Camera::default())
    }

    /// A guide for a given camera (its image size places the path band).
    pub fn with_camera(cfg: &CueConfig, camera: &Camera) -> Self {
        Guide {
            th: Thresholds {
                on_enter: cfg.on_axis_deg,
                on_leave: cfg.on_axis_leave_deg,
                turn: cfg.turn_deg,
                back_enter: cfg.back_deg,
                back_leave: cfg.back_leave_deg,
                lower_hold_us: micros(cfg.lower_hold_s),
            },
            aim: AimParams {
                lookahead_s: cfg.lookahead_s,
                lookahead_min_m: cfg.lookahead_min_m,
                lookahead_max_m: cfg.lookahead_max_m,
                max_speed_mps: cfg.max_path_speed_mps,
            },
            loom: LoomParams {
                window_us: micros(cfg.ttc_window_s),
                min_span_us: micros(cfg.ttc_min_span_s),
                path_half_width_m: cfg.path_half_width_m,
                camera_height_m: cfg.camera_height_m,
                clear_us: micros(cfg.stop_clear_s),
                min_gap_us: hazard::min_gap_us(60.0),
            },
            goal_params: GoalParams {
                // No hazard cues: the goal's bearing, never bent around anyone.
                bend_rad: if cfg.hazards {
                    cfg.goal_bend_deg.to_radians()
                } else {
                    0.0
                },
                stop_free_m: cfg.stop_free_m,
                hold_us: micros(cfg.goal_bend_hold_s),
            },
            camera: *camera,
            fail_after_us: micros(cfg.fail_after_s),
            fail_recover_us: micros(cfg.fail_recover_s),
            stop_clear_us: micros(cfg.stop_clear_s),
            start_hold_us: micros(cfg.start_hold_s),
            cfg: cfg.clone(),
            state: CueState::Fail,
            clock: 0,
            last_frame: None,
            last_pred: None,
            failing: true,
            fail_reason: "no input yet",
            recover_since: None,
            looming: Looming::new(),
            stop_until: None,
            stop_reason: "",
            frame_degraded: false,
            bad_run: 0,
            good_run: 0,
            uncertain: false,
            uncertain_reason: "",
            waiting: false,
            hold_until: None,
            heading: Heading::new(),
            zones: None,
            goal: None,
            pace: Pace::new(),
            movers: hazard::Movers::new(),
            hazard_since: None,
            hazard_last: None,
            cv_path: Path::default(),
            ttc_s: None,
            person_since: None,
            prev_nearest: None,
            free_m: None,
            // No hazard cues (the app-only baseline): no planner either.
            plan: (cfg.guide == GuideKind::Planner && cfg.hazards).then(|| {
                let params = PlanParams {
                    pace_mps: cfg.planner_pace_mps,
                    reaction_s: cfg.planner_reaction_s,
                    turn_rate_rad_s: cfg.planner_turn_rate_deg_s.to_radians(),
                    accel_mps2: cfg.planner_accel_mps2,
                    brake_mps2: cfg.planner_brake_mps2,
                    margin_m: cfg.planner_margin_m,
                    widen_sd: cfg.planner_widen_sd,
                    safe_extra_s: cfg.planner_safe_extra_s,
                    bend_rad: cfg.goal_bend_deg.to_radians(),
                    hold_us: micros(cfg.goal_bend_hold_s),
                    stop_free_m: cfg.stop_free_m,
                    sighted_weight: cfg.planner_sighted_weight,
                };
                Box::new(PlanState {
                    params,
                    people: People::new(),
                    planner: Planner::new(&params),
                    forecaster: Box::new(CvPeople),
                    forecasts: heapless::Vec::new(),
                    union: None,
                })
            }),
            hold_reason: "person in the way",
            warn_until: None,
            own_way: None,
        }
    }

    /// The same guide for a camera whose highest frame rate is `max_fps`
    /// (`[input] max_fps`; the default is 60).
    pub fn with_max_fps(mut self, max_fps: f32) -> Self {
        self.loom.min_gap_us = hazard::min_gap_us(max_fps);
        self
    }

    /// The same guide with another forecaster of the people around (the
    /// planner's; constant velocity by default). With `union`, constant
    /// velocity's forecasts count for safety too, so `f` may add a STOP but
    /// never remove one. No effect on the looming guide.
    pub fn with_forecast(mut self, f: Box<dyn Forecast + Send>, union: bool) -> Self {
        if let Some(p) = self.plan.as_mut() {
            p.forecaster = f;
            p.union = union.then(heapless::Vec::new);
        }
        self
    }

    /// The planner's people model now (position relative to the wearer,
    /// ground velocity, uncertainty); empty with the looming guide.
    pub fn people(&self) -> impl Iterator<Item = crate::forecast::TrackEstimate> + '_ {
        let now = self.last_frame.unwrap_or(0);
        self.plan.iter().flat_map(move |p| p.people.estimates(now))
    }

    /// The reaction delay the planner's response model uses now, seconds.
    pub fn reaction_s(&self) -> Option<f32> {
        self.plan.as_ref().map(|p| p.planner.response.delay_s())
    }

    /// The same guide aiming at `goal` (see `set_goal`).
    pub fn with_goal(mut self, goal: [f32; 2]) -> Self {
        self.set_goal(Some(goal));
        self
    }

    /// The navigation app's goal, a point (x, z) in the SLAM frame of the
    /// frame poses, or None to aim along the forecast again. A goal that is
    /// not finite is ignored (as None). Takes effect at the next frame.
    pub fn set_goal(&mut self, goal: Option<[f32; 2]>) {
        self.goal = goal.and_then(Goal::new);
        if self.goal.is_none() {
            self.heading.forget();
        }
    }

    /// Frame-clock time of the newest frame (renderers fade directions without frames).
    pub fn last_frame_us(&self) -> Option<Micros> {
        self.last_frame
    }

    /// The hazard detector's view of the newest frame.
    pub fn hazard(&self) -> HazardView {
        HazardView {
            since_us: self.hazard_since,
            ttc_s: self.ttc_s,
            person_since_us: self.person_since,
            free_m: self.free_m,
        }
    }

    pub fn state(&self) -> CueState {
        self.state
    }

    /// The current target bearing, degrees, positive right; only in directional states.
    pub fn bearing_deg(&self) -> Option<f32> {
        if self.state.is_directional() {
            self.heading.bearing().map(f32::to_degrees)
        } else {
            None
        }
    }

    /// Every accepted frame (liveness, hazards from looming people and depth).
    pub fn on_frame(&mut self, now: Micros, frame: &Frame, quality: Quality, out: &mut Events) {
        let now = self.advance(now, out);
        // Contact must not come closer than `stop_ttc_s` before the next
        // frame can say so: the STOP threshold carries one frame interval
        // (capped, so a stalled stream does not make STOP jumpy).
        let frame_gap_s = self.last_frame.map_or(0.0, |l| {
            now.saturating_sub(l).min(MAX_FRAME_GAP_US) as f32 * 1e-6
        });
        self.last_frame = Some(now);
        let pos =
            (!quality.pose_unusable()).then(|| [frame.pose.position[0], frame.pose.position[2]]);
        let yaw = if quality.pose_unusable() {
            self.frame_degraded = true;
            None
        } else {
            let yaw = yaw_of(&iso_of(&frame.pose).rotation);
            self.heading.on_pose(frame.t_us, yaw);
            self.pace
                .on_pose(frame.t_us, [frame.pose.position[0], frame.pose.position[2]]);
            Some(yaw)
        };
        // With a goal the path is where the wearer is cued to walk (the
        // steering has chosen it clear of the people seen): judged along the
        // camera axis instead, a person the wearer is being turned away from
        // would be stopped for the moment the wearer starts to walk.
        let axis = self
            .goal
            .is_some()
            .then(|| self.heading.world_yaw())
            .flatten()
            .filter(|_| yaw.is_some());
        let nearest = self.looming.observe(
            &self.loom,
            &self.camera,
            frame.t_us,
            yaw,
            pos,
            axis,
            &frame.people,
        );
        let ttc = nearest.map(|n| n.ttc_s);
        self.person_since = nearest.map(|n| n.since_us);
        // How fast the time to contact of the same person falls per second
        // of time: 1 at a steady closing speed, more while they speed up or
        // turn towards the wearer. The STOP threshold carries the next
        // frame's fall at that rate, so contact cannot come within
        // `stop_ttc_s` before the next frame can say so.
        let fall = match (nearest, self.prev_nearest) {
            (Some(n), Some((id, t, prev))) if n.id == id && now > t => {
                ((prev - n.ttc_s) / ((now - t) as f32 * 1e-6)).clamp(1.0, MAX_TTC_FALL)
            }
            _ => 1.0,
        };
        self.prev_nearest = nearest.map(|n| (n.id, now, n.ttc_s));
        let free = free_path_m(&frame.depth, &frame.semantics, self.cfg.depth_band);
        let standing = yaw.is_some() && self.pace.speed_mps().is_some_and(|v| v < STAND_MPS);
        let hazard = if self.plan.is_some() {
            self.plan_frame(now, frame, yaw, standing, ttc, fall * frame_gap_s, free)
        } else {
            self.loom_frame(now, frame, yaw, standing, nearest, fall * frame_gap_s, free)
        };
        self.ttc_s = ttc;
        self.free_m = free;
        let in_view = ttc.is_some_and(|t| t < hazard::HAZARD_TTC_S)
            || free.is_some_and(|d| d < 2.0 * self.cfg.stop_free_m);
        if in_view {
            self.hazard_since.get_or_insert(now);
            self.hazard_last = Some(now);
        } else if self
            .hazard_last
            .is_none_or(|l| now.saturating_sub(l) >= self.stop_clear_us)
        {
            self.hazard_since = None;
        }
        if let Some(why) = hazard {
            self.stop_until = Some(now.saturating_add(self.stop_clear_us));
            self.stop_reason = why;
        }
        self.note_live(now);
        self.settle(now, out);
    }

    /// Today's guide (`guide = "looming"`): the goal's steering on the
    /// newest frame's people, STOP from looming and depth. Returns the hazard
    /// to STOP for.
    #[allow(clippy::too_many_arguments)] // one frame's inputs, each a plain value
    fn loom_frame(
        &mut self,
        now: Micros,
        frame: &Frame,
        yaw: Option<f32>,
        standing: bool,
        nearest: Option<hazard::Nearest>,
        ahead_s: f32,
        free: Option<f32>,
    ) -> Option<&'static str> {
        // With a goal to steer by, a standing wearer is not stopped (they
        // have stopped; the steering takes them out of the way); without
        // one, STOP stands as the spec says.
        let step_aside = self.goal.is_some() && self.goal_params.bend_rad > 0.0 && standing;
        // Nor is a standing wearer started into someone: while a person in
        // the cued path would be within `stop_ttc_s` of contact at a walking
        // pace, and `start_hold_s` after, WAIT (a start there would be
        // followed by a STOP too late to keep clear of them).
        if step_aside
            && self.cfg.hazards
            && self.start_hold_us > 0
            && nearest.is_some_and(|n| n.walking_ttc_s < self.cfg.stop_ttc_s)
        {
            self.hold_until = Some(now.saturating_add(self.start_hold_us));
        }
        if !step_aside {
            self.hold_until = None;
        }
        // With a goal: the target, bent around a person in the path or an
        // obstacle close ahead, and how far it turns from straight ahead.
        let mut goal_turn = None;
        if let (Some(g), Some(y)) = (self.goal.as_mut(), yaw) {
            let pos = [frame.pose.position[0], frame.pose.position[2]];
            self.looming
                .movers(frame.t_us, self.loom.min_span_us, &mut self.movers);
            let (camera, band) = (self.camera, self.cfg.depth_band);
            let free_at =
                |b: f32| hazard::free_toward_m(&frame.depth, &frame.semantics, &camera, b, band);
            match g.target(&self.goal_params, now, pos, y, &self.movers, free_at) {
                Some(t) => {
                    self.heading.set_world(t);
                    goal_turn = Some(wrap_pi(t - y).abs());
                }
                None => self.heading.forget(),
            }
        }
        // An obstacle ahead that the goal's target turns away from is walked
        // around, not stopped for: STOP gives no direction, and a wearer
        // stopped facing a wall would stand there for ever.
        let obstacle = !step_aside
            && free.is_some_and(|d| d < self.cfg.stop_free_m)
            && goal_turn.is_none_or(|a| a < GOAL_AROUND_OBSTACLE_RAD);
        let hazard = if !self.cfg.hazards {
            None
        } else if obstacle {
            Some("obstacle ahead")
        } else if !step_aside && nearest.is_some_and(|n| n.ttc_s < self.cfg.stop_ttc_s + ahead_s) {
            Some(PERSON_STOP)
        } else {
            None
        };
        // With a goal, a STOP ends as soon as the wearer stands: each second
        // more standing in a person's way is a second less to get out of it,
        // and the goal's steering turns the wearer away from an obstacle
        // (STOP gives no direction: held, it would hold them there for ever).
        if step_aside && hazard.is_none() {
            self.stop_until = None;
        }
        hazard
    }

    /// The planner (`guide = "planner"`): the people model runs on every
    /// frame; with a goal the planner chooses among the cues, without one it
    /// warns of a walk into someone. Looming stays the backstop for a frame
    /// whose pose cannot place anyone on the ground. Returns the hazard to
    /// STOP for.
    #[allow(clippy::too_many_arguments)] // one frame's inputs, each a plain value
    fn plan_frame(
        &mut self,
        now: Micros,
        frame: &Frame,
        yaw: Option<f32>,
        standing: bool,
        ttc: Option<f32>,
        ahead_s: f32,
        free: Option<f32>,
    ) -> Option<&'static str> {
        let ps = self.plan.as_mut()?;
        let p = ps.params;
        let pose_speed = self.pace.speed_mps();
        let pose_dir = self.pace.direction();
        let walking = pose_speed.is_some_and(|v| v >= STAND_MPS);
        let walking_dir = pose_dir.filter(|_| walking);
        // Without a goal the wearer walks on their own intent, and the
        // warnings check the way the forecast (the model's or constant
        // velocity's) says they are walking; without a recent forecast, the
        // way the frame poses move. (The wearer's velocity now, which the
        // people model's ground velocities rest on, stays the poses'.)
        let fresh = self
            .own_way
            .filter(|&(t, _)| now.saturating_sub(t) <= OWN_WAY_FRESH_US)
            .map(|(_, y)| y);
        let own_way = fresh
            .filter(|_| self.goal.is_none())
            .or(pose_dir)
            .filter(|_| walking);
        let sighted = fresh.filter(|_| self.goal.is_some());
        // The velocity the cue shown asks for (what the wearer reacts to).
        let response = &mut ps.planner.response;
        let asked = if self.goal.is_some() {
            let cmd = match (self.state.is_directional(), self.heading.world_yaw(), yaw) {
                (true, Some(th), Some(y)) => Command {
                    heading: th,
                    speed: planner::pace_for(&p, wrap_pi(th - y)),
                },
                _ => Command {
                    heading: yaw.unwrap_or(0.0),
                    speed: 0.0,
                },
            };
            response.asked(now, cmd, pose_speed);
            response.step(&p, now, pose_speed.zip(pose_dir.or(yaw)));
            cmd
        } else {
            // On their own intent the wearer keeps on as they walk now.
            let cmd = Command {
                heading: walking_dir.or(yaw).unwrap_or(0.0),
                speed: if walking_dir.is_some() {
                    p.pace_mps
                } else {
                    0.0
                },
            };
            response.assume(now, cmd);
            cmd
        };
        ps.people.shift_velocity(response.take_correction());
        let wv = response.velocity();
        ps.people.observe(
            &self.camera,
            self.cfg.camera_height_m,
            now,
            yaw.unwrap_or(f32::NAN),
            wv,
            &frame.people,
        );
        let Some(y) = yaw else {
            // No usable pose: nobody has a ground position on this frame;
            // the looming and the depth map still STOP from the frame alone.
            return if free.is_some_and(|d| d < self.cfg.stop_free_m) {
                Some("obstacle ahead")
            } else if ttc.is_some_and(|t| t < self.cfg.stop_ttc_s + ahead_s) {
                Some(PERSON_STOP)
            } else {
                None
            };
        };
        let plan = [
            asked.speed * asked.heading.sin(),
            asked.speed * asked.heading.cos(),
        ];
        ps.people
            .forecast(&mut *ps.forecaster, now, wv, plan, &mut ps.forecasts);
        if let Some(cv) = ps.union.as_mut() {
            ps.people.forecast(&mut CvPeople, now, wv, plan, cv);
        }
        let also = ps.union.as_deref().unwrap_or(&[]);
        let (camera, band) = (self.camera, self.cfg.depth_band);
        let free_at =
            |b: f32| hazard::free_toward_m(&frame.depth, &frame.semantics, &camera, b, band);
        let decision = match self.goal {
            Some(g) => {
                let pos = [frame.pose.position[0], frame.pose.position[2]];
                let (dx, dz) = (g.point()[0] - pos[0], g.point()[1] - pos[1]);
                if !(dx.is_finite() && dz.is_finite()) || dx.hypot(dz) < 1e-3 {
                    self.heading.forget();
                    return None;
                }
                Some(ps.planner.decide(
                    &p,
                    now,
                    yaw_to(dx, dz),
                    y,
                    standing,
                    sighted,
                    &ps.forecasts,
                    also,
                    free_at,
                ))
            }
            None => ps
                .planner
                .warn(&p, now, own_way, y, &ps.forecasts, also, free_at),
        };
        match decision {
            Some(Decision::Go(th)) => {
                self.heading.set_world(th);
                self.hold_until = None;
                if self.goal.is_none() {
                    self.warn_until = Some(now.saturating_add(self.stop_clear_us));
                } else if standing {
                    // The planner found a way that keeps clear with room to
                    // spare: a standing wearer is not held in STOP for it.
                    self.stop_until = None;
                }
                None
            }
            Some(Decision::Wait(why)) => {
                self.hold_until = Some(now.saturating_add(self.stop_clear_us));
                self.hold_reason = why;
                None
            }
            Some(Decision::Stop(why)) => Some(why),
            None => {
                self.hold_until = None;
                None
            }
        }
    }

    /// Every prediction; `path` is None when the predictor failed.
    pub fn on_prediction(
        &mut self,
        now: Micros,
        input: &ModelInput,
        path: Option<&Path>,
        out: &mut Events,
    ) {
        let now = self.advance(now, out);
        self.last_pred = Some(now);
        let toward_goal = path.is_some_and(|p| p.toward_goal);
        let verdict = if input.degraded_ticks > 0 || self.frame_degraded {
            Err("degraded input")
        } else {
            match path {
                None => Err("prediction failed"),
                Some(p) => match aim(&self.aim, input, p) {
                    Ok(_) if !self.agrees_with_cv(input, p) => {
                        Err("disagrees with constant velocity")
                    }
                    r => r,
                },
            }
        };
        self.frame_degraded = false;
        match verdict {
            Ok(a) => {
                self.good_run = self.good_run.saturating_add(1);
                self.bad_run = 0;
                if self.uncertain && self.good_run >= self.cfg.certain_after {
                    self.uncertain = false;
                }
                let limit = if self.waiting {
                    self.cfg.wait_leave_m
                } else {
                    self.cfg.wait_travel_m
                };
                // With a goal the direction comes from it (each frame), and
                // standing still is no reason to wait: the goal says where to go.
                // The warning mode gives no direction and no "standing" WAIT:
                // the wearer walks on their own intent (`warning_only`).
                let warning_only = self.warning_only();
                self.waiting = self.goal.is_none() && !warning_only && a.travel_m < limit;
                let follow_forecast =
                    self.goal.is_none() && self.warn_until.is_none_or(|u| now >= u);
                if self.goal.is_some() {
                    self.own_way = (toward_goal && a.has_direction())
                        .then(|| (now, self.heading.world_of(input.t0_us, a.bearing)));
                }
                if warning_only {
                    self.own_way = a
                        .has_direction()
                        .then(|| (now, self.heading.world_of(input.t0_us, a.bearing)));
                    if self.warn_until.is_none_or(|u| now >= u) {
                        self.heading.forget();
                    }
                } else if follow_forecast && self.waiting {
                    // Where the walker was heading before standing still says
                    // little about where they will go next.
                    self.heading.forget();
                } else if follow_forecast && a.has_direction() {
                    self.heading
                        .on_aim(input.t0_us, a.bearing, self.cfg.bearing_smoothing);
                }
            }
            Err(why) => {
                // An untrusted forecast says nothing of the wearer's way.
                self.own_way = None;
                self.bad_run = self.bad_run.saturating_add(1);
                self.good_run = 0;
                if !self.uncertain && self.bad_run >= self.cfg.uncertain_after {
                    self.uncertain = true;
                    self.uncertain_reason = why;
                }
            }
        }
        self.note_live(now);
        self.settle(now, out);
    }

    /// Whether the path's first step is within `max_cv_gap_m` of what constant
    /// velocity predicts: a model that jumps away from the walker's own
    /// momentum is more likely wrong than right. Unknown (too few ticks) agrees.
    fn agrees_with_cv(&mut self, input: &ModelInput, path: &Path) -> bool {
        if ConstantVelocity.predict(input, &mut self.cv_path).is_err() {
            return true;
        }
        let (Some(a), Some(b)) = (path.poses().first(), self.cv_path.poses().first()) else {
            return true;
        };
        let gap = (a[0] - b[0]).hypot(a[2] - b[2]);
        !gap.is_finite() || gap <= self.cfg.max_cv_gap_m
    }

    /// The pipeline stalled (the watchdog saw a stage busy past its budget):
    /// FAIL at once, left as any FAIL is, after `fail_recover_s` of input.
    pub fn on_stall(&mut self, now: Micros, out: &mut Events) {
        self.fail_now(now, "pipeline stalled", out);
    }

    /// FAIL at once for `reason` (a stall, input too old to direct by), left
    /// as any FAIL is, after `fail_recover_s` of input.
    pub fn fail_now(&mut self, now: Micros, reason: &'static str, out: &mut Events) {
        let now = self.advance(now, out);
        self.failing = true;
        self.recover_since = None;
        self.fail_reason = reason;
        self.heading.forget();
        self.settle(now, out);
    }

    /// Time passing, with or without input (timeouts such as FAIL).
    pub fn on_time(&mut self, now: Micros, out: &mut Events) {
        self.advance(now, out);
    }

    /// Fires every timeout up to `now` at its own time; returns `now`, held
    /// back to the clock if it ran backwards.
    fn advance(&mut self, now: Micros, out: &mut Events) -> Micros {
        let now = now.max(self.clock);
        for _ in 0..MAX_STEPS {
            match self.next_deadline() {
                Some(d) if d <= now => self.fire(d.max(self.clock), out),
                _ => break,
            }
        }
        self.clock = now;
        now
    }

    fn stale(&self, t: Micros) -> bool {
        match (self.last_frame, self.last_pred) {
            (Some(f), Some(p)) => t.saturating_sub(f.min(p)) >= self.fail_after_us,
            _ => true,
        }
    }

    fn stale_at(&self) -> Option<Micros> {
        let (f, p) = (self.last_frame?, self.last_pred?);
        Some(f.min(p).saturating_add(self.fail_after_us))
    }

    fn next_deadline(&self) -> Option<Micros> {
        let mut next: Option<Micros> = None;
        let mut consider = |t: Option<Micros>| {
            if let Some(t) = t {
                next = Some(next.map_or(t, |n| n.min(t)));
            }
        };
        if !self.failing || self.recover_since.is_some() {
            consider(self.stale_at());
        }
        if self.failing {
            consider(
                self.recover_since
                    .map(|s| s.saturating_add(self.fail_recover_us)),
            );
        }
        consider(self.stop_until);
        if let Some(z) = &self.zones {
            consider(z.due(&self.th));
        }
        next
    }

    fn fire(&mut self, t: Micros, out: &mut Events) {
        self.clock = t;
        if !self.failing {
            if self.stale(t) {
                self.failing = true;
                self.recover_since = None;
                let frames = self
                    .last_frame
                    .is_none_or(|f| t - f.min(t) >= self.fail_after_us);
                let preds = self
                    .last_pred
                    .is_none_or(|p| t - p.min(t) >= self.fail_after_us);
                self.fail_reason = match (frames, preds) {
                    (true, true) => "no input",
                    (true, false) => "no frames",
                    _ => "no predictions",
                };
                self.heading.forget();
            }
        } else if let Some(since) = self.recover_since {
            if self.stale(t) {
                self.recover_since = None;
            } else if t >= since.saturating_add(self.fail_recover_us) {
                self.failing = false;
                self.recover_since = None;
            }
        }
        if self.stop_until.is_some_and(|u| u <= t) {
            self.stop_until = None;
        }
        self.settle(t, out);
    }

    fn note_live(&mut self, now: Micros) {
        if self.failing && self.recover_since.is_none() && !self.stale(now) {
            self.recover_since = Some(now);
        }
    }

    /// The planner without a goal: the warning mode. It says only STOP,
    /// WAIT ("person in the way") and a BEAR away; otherwise it is silent
    /// (ON), since the wearer, not the device, chooses the way.
    fn warning_only(&self) -> bool {
        self.goal.is_none() && self.plan.is_some()
    }

    /// Puts the guide in the state its conditions ask for at `t`.
    fn settle(&mut self, t: Micros, out: &mut Events) {
        // A STOP comes from the frames alone: while frames are fresh it is
        // shown even in FAIL (at start-up, or while predictions are missing),
        // since telling the wearer to stop for someone approaching matters
        // more than saying guidance is off.
        let stop = self.stop_until.is_some_and(|u| t < u);
        let frames_fresh = self
            .last_frame
            .is_some_and(|f| t.saturating_sub(f) < self.fail_after_us);
        let top = if stop && frames_fresh {
            Some((CueState::Stop, self.stop_reason))
        } else if self.failing {
            Some((CueState::Fail, self.fail_reason))
        } else if stop {
            Some((CueState::Stop, self.stop_reason))
        } else if self.uncertain {
            Some((CueState::Uncertain, self.uncertain_reason))
        } else if self.hold_until.is_some_and(|u| t < u) {
            Some((CueState::Wait, self.hold_reason))
        } else if self.waiting {
            Some((CueState::Wait, "standing still"))
        } else {
            None
        };
        let bearing = self.heading.bearing().map(f32::to_degrees);
        let (state, b, reason) = match (top, bearing) {
            (Some((s, why)), _) => {
                self.zones = None;
                (s, None, why)
            }
            (None, None) if self.warning_only() => {
                self.zones = None;
                (CueState::On, None, "no warning")
            }
            (None, None) => {
                self.zones = None;
                (CueState::Uncertain, None, "no direction")
            }
            (None, Some(b)) => match &mut self.zones {
                None => {
                    let z = Zones::start(&self.th, b, t);
                    self.zones = Some(z);
                    (z.shown.zone, Some(b), "direction")
                }
                Some(z) => match z.update(&self.th, b, t) {
                    Some(change) => {
                        let why = match change {
                            Change::Zone => "bearing zone changed",
                            Change::Side => "bearing side changed",
                        };
                        self.state = z.shown.zone;
                        push(
                            out,
                            CueEvent {
                                t_us: t,
                                state: self.state,
                                bearing_deg: Some(b),
                                reason: why,
                                by: None,
                            },
                        );
                        return;
                    }
                    None => return,
                },
            },
        };
        if state != self.state {
            self.state = state;
            push(
                out,
                CueEvent {
                    t_us: t,
                    state,
                    bearing_deg: b,
                    reason,
                    by: None,
                },
            );
        }
    }
}
