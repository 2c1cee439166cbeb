//! The planner over the cue set (`[cues] guide = "planner"`): each frame it
//! rolls the wearer's response to every candidate cue forward and picks the
//! cue that keeps clear of the people's forecasts and the depth map's
//! obstacles; the single source of STOP, WAIT and the direction.
//!
//! Why a response model: a blind wearer does not move the moment a cue
//! changes. They go on doing what the previous cue asked for a reaction
//! delay longer, then turn at a limited rate, speed up or brake. A candidate
//! judged as if the wearer were on it at once accepts near misses that a
//! real response turns into contacts. The model starts from the velocity the
//! last cue asked for (metric by construction), not the frame-pose velocity
//! (noisy, and in SLAM units), and its delay is measured online (cue to
//! motion onset).

use core::f32::consts::{FRAC_PI_4, FRAC_PI_6};

use crate::forecast::PersonForecast;
use crate::frame::Micros;
use crate::geom::wrap_pi;

use super::STAND_MPS;

/// Bodies touch with centres this far apart, metres (two 0.25 m radii).
pub(crate) const BODY_M: f32 = 0.5;
/// Rollout step, seconds.
const DT_S: f32 = 0.1;
/// Rollouts look this far ahead, seconds.
const HORIZON_S: f32 = 4.0;
/// Candidate directions are this far apart, radians (15°: people's own
/// turn-execution error).
const STEP_RAD: f32 = 0.2618;
/// Cost of a candidate's conflict with one person, in radians off the goal.
const PERSON_COST: f32 = 4.0;
/// A conflict costs while the gap beyond the margin is under this, metres.
const SOFT_M: f32 = 0.8;
/// Directions further than this off the camera axis are out of view, radians.
const VIEW_RAD: f32 = 0.87;
/// Leaving STOP or WAIT needs this much more gap than keeping a direction, metres.
const LEAVE_EXTRA_M: f32 = 0.15;
/// A forecast's uncertainty widens the clearance by at most this, metres:
/// beyond it the velocity is as good as unknown, and widening further would
/// block every direction near anyone just seen.
const WIDEN_MAX_M: f32 = 0.6;
/// Changing to another direction needs its cost this much lower, radians.
const SWITCH_COST: f32 = 0.15;
/// A wearer slows to turn: the fraction of the pace the response model
/// walks at on a TURN (45–110° off the heading) and a BACK cue.
const TURN_PACE: f32 = 0.6;
const BACK_PACE: f32 = 0.2;
/// Measured delays are kept within this range, seconds.
const DELAY_RANGE: [f32; 2] = [0.2, 2.0];
/// Weight of a new delay measurement in its running mean.
const DELAY_GAIN: f32 = 0.3;

/// Planner parameters (from `CueConfig`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct PlanParams {
    pub pace_mps: f32,
    pub reaction_s: f32,
    pub turn_rate_rad_s: f32,
    pub accel_mps2: f32,
    pub brake_mps2: f32,
    /// Clearance beyond bodies touching, metres.
    pub margin_m: f32,
    /// Forecast standard deviations the clearance is widened by.
    pub widen_sd: f32,
    /// Seconds of clearance asked beyond the reaction and the stopping time.
    pub safe_extra_s: f32,
    /// Candidates up to this far off the goal, radians.
    pub bend_rad: f32,
    /// A direction chosen off the goal is kept this long unless unsafe.
    pub hold_us: Micros,
    /// A depth return closer than this along a direction blocks it, metres.
    pub stop_free_m: f32,
    /// What a radian off the goal costs the way a goal-aware forecast
    /// takes, against 1 for every other candidate (0: free when clear).
    pub sighted_weight: f32,
}

/// What the wearer is asked to do: walk along world yaw `heading` at `speed`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Command {
    pub heading: f32,
    pub speed: f32,
}

/// The response model's state now, and the commands of the last seconds
/// (those the wearer is still reacting to).
pub(crate) struct Response {
    commands: heapless::Deque<(Micros, Command), 16>,
    /// The command the cues asked for last (the history may hold an
    /// assumed one instead, see `step`).
    last_asked: Option<Command>,
    /// Velocity changes made to follow the wearer since last taken, m/s.
    correction: [f32; 2],
    heading: f32,
    speed: f32,
    last_us: Option<Micros>,
    delay_s: f32,
    /// A start asked of a standing wearer, waiting for them to move.
    start_asked: Option<Micros>,
    stand_since: Option<Micros>,
}

impl Response {
    pub fn new(reaction_s: f32) -> Self {
        Response {
            commands: heapless::Deque::new(),
            last_asked: None,
            correction: [0.0; 2],
            heading: 0.0,
            speed: 0.0,
            last_us: None,
            delay_s: reaction_s.clamp(DELAY_RANGE[0], DELAY_RANGE[1]),
            start_asked: None,
            stand_since: None,
        }
    }

    /// The reaction delay in use, seconds (measured online).
    pub fn delay_s(&self) -> f32 {
        self.delay_s
    }

    /// The wearer's modelled velocity now (world-stable x, z), m/s.
    pub fn velocity(&self) -> [f32; 2] {
        [
            self.speed * self.heading.sin(),
            self.speed * self.heading.cos(),
        ]
    }

    pub fn speed(&self) -> f32 {
        self.speed
    }

    fn command_at(&self, t: Micros) -> Option<Command> {
        self.commands
            .iter()
            .rev()
            .find(|(s, _)| *s <= t)
            .map(|c| c.1)
    }

    /// The cue shown at `now` asks for `cmd` (None: no command yet).
    pub fn asked(&mut self, now: Micros, cmd: Command, pose_speed: Option<f32>) {
        let prev = self.last_asked;
        if prev.is_some_and(|p| p == cmd) {
            return;
        }
        self.last_asked = Some(cmd);
        if prev.is_none_or(|p| p.speed <= 0.0)
            && cmd.speed > 0.0
            && pose_speed.is_some_and(|v| v < STAND_MPS)
        {
            self.start_asked = Some(now);
        } else if cmd.speed <= 0.0 {
            self.start_asked = None;
        }
        if self.commands.is_full() {
            self.commands.pop_front();
        }
        let _ = self.commands.push_back((now, cmd));
    }

    /// Without a goal the wearer walks on their own intent: the model keeps
    /// on as `cmd` (the frame poses' direction at the pace, or standing).
    pub fn assume(&mut self, now: Micros, cmd: Command) {
        let before = self.velocity();
        self.keep_on(cmd);
        self.last_us = Some(now);
        self.start_asked = None;
        let after = self.velocity();
        self.correction[0] += after[0] - before[0];
        self.correction[1] += after[1] - before[1];
    }

    /// Runs the model to `now`; `pose` is the frame poses' speed (SLAM
    /// units; only onsets and standing are read from it) and direction.
    pub fn step(&mut self, p: &PlanParams, now: Micros, pose: Option<(f32, f32)>) {
        let dt = match self.last_us {
            Some(l) if now > l => (now - l) as f32 * 1e-6,
            _ => 0.0,
        };
        self.last_us = Some(now);
        let delay_us = (self.delay_s as f64 * 1e6) as Micros;
        let mut t = 0.0;
        while t < dt {
            let h = DT_S.min(dt - t);
            let at = now.saturating_sub(((dt - t) as f64 * 1e6) as Micros);
            let cmd = self.command_at(at.saturating_sub(delay_us));
            let (hd, sp) = advance(p, self.heading, self.speed, cmd, h);
            self.heading = hd;
            self.speed = sp;
            t += h;
        }
        // Keep only the commands still to come into effect, and the one in effect.
        let effect = now.saturating_sub(delay_us);
        while self.commands.len() > 1 && self.commands.get(1).is_some_and(|c| c.0 <= effect) {
            self.commands.pop_front();
        }
        let Some((v, dir)) = pose else {
            return;
        };
        // Motion onset after a start: the delay, less the time to reach the
        // standing threshold at the model's acceleration.
        if v >= STAND_MPS
            && let Some(asked) = self.start_asked.take()
        {
            let d = (now.saturating_sub(asked)) as f32 * 1e-6 - STAND_MPS / p.accel_mps2.max(0.1);
            if d.is_finite() {
                let d = d.clamp(DELAY_RANGE[0], DELAY_RANGE[1]);
                self.delay_s += DELAY_GAIN * (d - self.delay_s);
            }
        }
        // The model follows the wearer where they plainly do not follow it:
        // standing for half a second while it walks, or walking while it
        // stands. It then assumes they keep on so (until the next cue), and
        // the change is handed to the people model (`take_correction`).
        let before = self.velocity();
        if v < 0.5 * STAND_MPS {
            let since = *self.stand_since.get_or_insert(now);
            if now.saturating_sub(since) >= 500_000 && self.speed > STAND_MPS {
                self.keep_on(Command {
                    heading: self.heading,
                    speed: 0.0,
                });
            }
        } else {
            self.stand_since = None;
        }
        if v > 2.0 * STAND_MPS && self.speed < 0.5 * STAND_MPS && dir.is_finite() {
            self.keep_on(Command {
                heading: dir,
                speed: p.pace_mps,
            });
        }
        let after = self.velocity();
        self.correction[0] += after[0] - before[0];
        self.correction[1] += after[1] - before[1];
    }

    /// The wearer is taken to keep on as `cmd`.
    fn keep_on(&mut self, cmd: Command) {
        self.commands.clear();
        let _ = self.commands.push_back((0, cmd));
        self.heading = cmd.heading;
        self.speed = cmd.speed;
    }

    /// The velocity changes made to follow the wearer since the last call:
    /// the people model's ground velocities were estimated against the old
    /// one and move by as much.
    pub fn take_correction(&mut self) -> [f32; 2] {
        std::mem::take(&mut self.correction)
    }

    /// The wearer's positions (relative to now) every `DT_S` over the horizon
    /// if the cue now became `cand`, into `out`.
    pub fn rollout(&self, p: &PlanParams, now: Micros, cand: Command, out: &mut Rollout) {
        let delay_us = (self.delay_s as f64 * 1e6) as Micros;
        let (mut hd, mut sp) = (self.heading, self.speed);
        let mut pos = [0.0f32; 2];
        for (k, slot) in out.iter_mut().enumerate() {
            let t = k as f32 * DT_S;
            let at = now + (t as f64 * 1e6) as Micros;
            // What the wearer reacts to at `at`: the cue shown a delay earlier.
            let cmd = if at < now + delay_us {
                self.command_at(at.saturating_sub(delay_us))
            } else {
                Some(cand)
            };
            let (h2, s2) = advance(p, hd, sp, cmd, DT_S);
            let v = 0.5 * (sp + s2);
            let hm = hd + 0.5 * wrap_pi(h2 - hd);
            pos[0] += v * hm.sin() * DT_S;
            pos[1] += v * hm.cos() * DT_S;
            hd = h2;
            sp = s2;
            *slot = pos;
        }
    }
}

/// Rollout steps (`HORIZON_S / DT_S`).
pub(crate) const STEPS: usize = 40;
/// A wearer's rolled-out positions at (k + 1) × `DT_S`, metres.
pub(crate) type Rollout = [[f32; 2]; STEPS];

/// One step of the response to `cmd` (None: keep on).
fn advance(p: &PlanParams, heading: f32, speed: f32, cmd: Option<Command>, dt: f32) -> (f32, f32) {
    let Some(c) = cmd else {
        return (heading, speed);
    };
    let off = wrap_pi(c.heading - heading);
    let turn = p.turn_rate_rad_s * dt;
    let heading = if c.speed > 0.0 {
        wrap_pi(heading + off.clamp(-turn, turn))
    } else {
        heading
    };
    // Far off the wanted heading a wearer turns before walking on.
    let target = if c.speed > 0.0 && off.abs() > 1.22 {
        0.0
    } else {
        c.speed
    };
    let speed = if target > speed {
        (speed + p.accel_mps2 * dt).min(target)
    } else {
        (speed - p.brake_mps2 * dt).max(target)
    };
    (heading, speed)
}

/// The speed the response model walks a direction `off` radians from the
/// wearer's heading at (the zones of `docs/cues.md`: a TURN slows them).
pub(crate) fn pace_for(p: &PlanParams, off: f32) -> f32 {
    let a = off.abs().to_degrees();
    if a > 110.0 {
        BACK_PACE * p.pace_mps
    } else if a > 45.0 {
        TURN_PACE * p.pace_mps
    } else {
        p.pace_mps
    }
}

/// How a rollout fares: the smallest gap beyond the margin within the safe
/// time (negative: unsafe), and its soft cost over the horizon.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Judged {
    pub min_gap_m: f32,
    /// The same over the whole horizon.
    pub min_gap_all_m: f32,
    pub cost: f32,
}

/// Judges a rollout against every person's forecast (widened by its
/// uncertainty) within `safe_s` for safety and over the horizon for cost;
/// `also` are more forecasts of the same people that count for safety
/// alone (the conservative union: constant velocity's beside a learned
/// forecaster's, so a learned forecast may add a STOP, never remove one).
pub(crate) fn judge(
    p: &PlanParams,
    path: &Rollout,
    people: &[PersonForecast],
    also: &[PersonForecast],
    safe_s: f32,
) -> Judged {
    let mut min_gap = f32::INFINITY;
    let mut min_all = f32::INFINITY;
    let mut cost = 0.0;
    for (i, pf) in people.iter().chain(also).enumerate() {
        // Someone already inside the margin (walking alongside in a crowd)
        // cannot be helped by any cue: a candidate only has to bring them
        // no closer than they are now.
        let widen = |sd: f32| p.widen_sd * sd.min(WIDEN_MAX_M);
        let gap0 = pf.now[0].hypot(pf.now[1]) - BODY_M - widen(pf.now_sd) - p.margin_m;
        let floor = gap0.min(0.0);
        let mut worst = f32::INFINITY;
        let mut worst_t = 0.0;
        for (k, w) in path.iter().enumerate() {
            let t = (k + 1) as f32 * DT_S;
            let (q, sd) = pf.at_time(t);
            let d = (q[0] - w[0]).hypot(q[1] - w[1]);
            let gap = d - BODY_M - widen(sd) - p.margin_m - floor;
            if t <= safe_s {
                min_gap = min_gap.min(gap);
            }
            if gap < worst {
                worst = gap;
                worst_t = t;
            }
        }
        min_all = min_all.min(worst);
        if i < people.len() && worst.is_finite() && worst < SOFT_M {
            cost +=
                PERSON_COST * (1.0 - worst.max(0.0) / SOFT_M) * (1.0 - 0.5 * worst_t / HORIZON_S);
        }
    }
    Judged {
        min_gap_m: min_gap,
        min_gap_all_m: min_all,
        cost,
    }
}

/// What the planner decides for this frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Decision {
    /// Walk along this world yaw.
    Go(f32),
    /// Nothing that moves keeps clear: STOP a walking wearer...
    Stop(&'static str),
    /// ...and hold a standing one.
    Wait(&'static str),
}

/// The planner's memory between frames (hysteresis).
pub(crate) struct Planner {
    pub response: Response,
    /// Offset from the goal chosen last, radians, and until when it is held.
    offset: Option<f32>,
    until: Micros,
    halted: bool,
    scratch: Rollout,
}

/// The seconds a candidate must keep clear: the reaction, the stopping
/// time from the model's speed, and `safe_extra_s`.
pub(crate) fn safe_s(p: &PlanParams, delay_s: f32, speed: f32) -> f32 {
    delay_s + speed.max(p.pace_mps) / p.brake_mps2.max(0.1) + p.safe_extra_s
}

impl Planner {
    pub fn new(p: &PlanParams) -> Self {
        Planner {
            response: Response::new(p.reaction_s),
            offset: None,
            until: 0,
            halted: false,
            scratch: [[0.0; 2]; STEPS],
        }
    }

    /// With a goal at world yaw `to_goal`: the cue for a wearer facing `yaw`
    /// (`standing` from the frame poses), given the people's forecasts and
    /// the free distance along a camera bearing (`free_at`).
    #[allow(clippy::too_many_arguments)] // one frame's inputs, each a plain value
    pub fn decide(
        &mut self,
        p: &PlanParams,
        now: Micros,
        to_goal: f32,
        yaw: f32,
        standing: bool,
        sighted: Option<f32>,
        people: &[PersonForecast],
        also: &[PersonForecast],
        free_at: impl Fn(f32) -> Option<f32>,
    ) -> Decision {
        let safe = safe_s(p, self.response.delay_s(), self.response.speed());
        let steps = (p.bend_rad / STEP_RAD + 1e-3).floor() as i32;
        // Leaving a STOP or WAIT asks for more room than walking on (hysteresis).
        let need = if self.halted { LEAVE_EXTRA_M } else { 0.0 };
        let mut best: Option<(f32, f32, f32)> = None; // (cost, offset, gap)
        let mut escape: Option<(f32, f32)> = None; // (gap, offset)
        let mut obstacle_only = true;
        // The directions either side of the goal, then the way a sighted
        // walker would take (the goal-aware forecast's), within the bend.
        let sighted_off = sighted
            .map(|h| wrap_pi(h - to_goal))
            .filter(|o| o.is_finite() && o.abs() <= p.bend_rad);
        let grid = (0..=2 * steps).map(|k| {
            let n = (k + 1) / 2;
            let off =
                (if k % 2 == 1 { n } else { -n } as f32 * STEP_RAD).clamp(-p.bend_rad, p.bend_rad);
            (off, 1.0)
        });
        for (off, weight) in grid.chain(sighted_off.map(|o| (o, p.sighted_weight))) {
            let th = wrap_pi(to_goal + off);
            let cam = wrap_pi(th - yaw);
            let cmd = Command {
                heading: th,
                speed: pace_for(p, cam),
            };
            self.response.rollout(p, now, cmd, &mut self.scratch);
            let j = judge(p, &self.scratch, people, also, safe);
            // A sighted walker's way costs its turn off the goal at `weight`.
            let mut cost = weight * off.abs() + j.cost;
            let mut blocked = false;
            if cam.abs() < VIEW_RAD
                && let Some(f) = free_at(cam)
                && f < 2.0 * p.stop_free_m
            {
                cost += PERSON_COST * (1.0 - f / (2.0 * p.stop_free_m));
                blocked = f < p.stop_free_m;
            }
            let same = self.offset.is_some_and(|o| (o - off).abs() < 1e-3);
            if same && now < self.until {
                cost -= SWITCH_COST + 0.5;
            } else if same {
                cost -= SWITCH_COST;
            }
            if j.min_gap_m >= 0.0 {
                obstacle_only &= blocked;
            }
            if escape.is_none_or(|e| j.min_gap_m > e.0) && !blocked {
                escape = Some((j.min_gap_m, off));
            }
            if blocked || j.min_gap_m < need {
                continue;
            }
            if best.is_none_or(|b| cost < b.0) {
                best = Some((cost, off, j.min_gap_m));
            }
        }
        if let Some((_, off, _)) = best {
            if off != 0.0 && self.offset.is_none_or(|o| (o - off).abs() > 1e-3) {
                self.until = now.saturating_add(p.hold_us);
            }
            self.offset = Some(off);
            self.halted = false;
            return Decision::Go(wrap_pi(to_goal + off));
        }
        // Nothing that moves keeps clear. A standing wearer someone is
        // walking into is moved out of the way if a direction does better.
        let stand = Command {
            heading: self.response.heading,
            speed: 0.0,
        };
        self.response.rollout(p, now, stand, &mut self.scratch);
        let j_stop = judge(p, &self.scratch, people, also, safe);
        if let Some((gap, off)) = escape
            && standing
            && j_stop.min_gap_m < 0.0
            && gap > j_stop.min_gap_m + 0.3
        {
            self.offset = Some(off);
            self.until = now.saturating_add(p.hold_us);
            self.halted = false;
            return Decision::Go(wrap_pi(to_goal + off));
        }
        self.halted = true;
        self.offset = None;
        let why = if obstacle_only && people.is_empty() {
            "obstacle ahead"
        } else {
            "person in the way"
        };
        if standing {
            Decision::Wait(why)
        } else {
            Decision::Stop(why)
        }
    }

    /// Without a goal: whether walking on as the wearer does now (constant
    /// velocity along `heading` at the pace; None: standing) keeps clear over
    /// the horizon; if not, a BEAR either side that does, else, once the
    /// conflict is within the safe time, STOP. None: no warning.
    #[allow(clippy::too_many_arguments)] // one frame's inputs, each a plain value
    pub fn warn(
        &mut self,
        p: &PlanParams,
        now: Micros,
        heading: Option<f32>,
        yaw: f32,
        people: &[PersonForecast],
        also: &[PersonForecast],
        free_at: impl Fn(f32) -> Option<f32>,
    ) -> Option<Decision> {
        let Some(h) = heading else {
            self.halted = false;
            return None;
        };
        let safe = safe_s(p, self.response.delay_s(), self.response.speed());
        let need0 = if self.halted { LEAVE_EXTRA_M } else { 0.0 };
        let mut on: Option<Judged> = None;
        let mut best: Option<(f32, f32)> = None;
        for off in [0.0f32, FRAC_PI_6, -FRAC_PI_6, FRAC_PI_4, -FRAC_PI_4] {
            let th = wrap_pi(h + off);
            let cmd = Command {
                heading: th,
                speed: p.pace_mps,
            };
            self.response.rollout(p, now, cmd, &mut self.scratch);
            let j = judge(p, &self.scratch, people, also, safe);
            let cam = wrap_pi(th - yaw);
            let blocked = cam.abs() < VIEW_RAD && free_at(cam).is_some_and(|f| f < p.stop_free_m);
            if off == 0.0 {
                if !blocked && j.min_gap_all_m >= need0 {
                    self.halted = false;
                    return None;
                }
                on = Some(Judged {
                    min_gap_m: if blocked { -1.0 } else { j.min_gap_m },
                    ..j
                });
                continue;
            }
            if blocked || j.min_gap_all_m < LEAVE_EXTRA_M {
                continue;
            }
            if best.is_none_or(|b| j.cost + off.abs() < b.0) {
                best = Some((j.cost + off.abs(), th));
            }
        }
        if let Some((_, th)) = best {
            self.halted = true;
            return Some(Decision::Go(th));
        }
        if on.is_some_and(|j| j.min_gap_m < need0) {
            self.halted = true;
            return Some(Decision::Stop("person in the way"));
        }
        // A conflict further ahead with no way round yet: later frames decide.
        self.halted = false;
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forecast::{ConstantVelocity, Forecast, TrackEstimate, Wearer};

    fn params() -> PlanParams {
        PlanParams {
            pace_mps: 1.2,
            reaction_s: 0.7,
            turn_rate_rad_s: 1.57,
            accel_mps2: 1.0,
            brake_mps2: 2.0,
            margin_m: 0.3,
            widen_sd: 1.0,
            safe_extra_s: 1.0,
            bend_rad: 60f32.to_radians(),
            hold_us: 3_000_000,
            stop_free_m: 1.5,
            sighted_weight: 0.5,
        }
    }

    fn person(id: u32, pos: [f32; 2], vel: [f32; 2]) -> PersonForecast {
        let mut f = PersonForecast::default();
        let e = TrackEstimate {
            id,
            pos,
            vel,
            pos_sd: 0.1,
            vel_sd: 0.1,
            unseen_s: 0.0,
        };
        ConstantVelocity.forecast(&Wearer::default(), &e, &[], &mut f);
        f
    }

    /// A wearer walking at the pace towards the goal straight ahead.
    fn walking(p: &PlanParams) -> Planner {
        let mut pl = Planner::new(p);
        pl.response.asked(
            0,
            Command {
                heading: 0.0,
                speed: 1.2,
            },
            Some(1.2),
        );
        pl.response.heading = 0.0;
        pl.response.speed = 1.2;
        pl.response.step(p, 5_000_000, None);
        pl
    }

    #[test]
    fn the_rollout_keeps_on_for_the_reaction_delay_then_turns_at_the_turn_rate() {
        let p = params();
        let pl = walking(&p);
        let mut r = [[0.0; 2]; STEPS];
        pl.response.rollout(
            &p,
            5_000_000,
            Command {
                heading: 1.57,
                speed: 1.2,
            },
            &mut r,
        );
        // During the 0.7 s delay: straight on.
        assert!(
            r[5][0].abs() < 1e-3 && (r[5][1] - 0.72).abs() < 0.02,
            "{:?}",
            r[5]
        );
        // After it, turning right; a quarter turn takes a second more.
        assert!(r[39][0] > 1.5, "{:?}", r[39]);
    }

    #[test]
    fn a_clear_goal_is_walked_straight_at() {
        let p = params();
        let mut pl = walking(&p);
        let d = pl.decide(
            &p,
            5_000_000,
            0.0,
            0.0,
            false,
            None,
            &[person(1, [3.0, 6.0], [0.0, 0.0])],
            &[],
            |_| None,
        );
        assert_eq!(d, Decision::Go(0.0));
    }

    #[test]
    fn a_sighted_walkers_way_is_taken_where_clear_and_cheaper() {
        let p = params();
        let decide = |sighted: f32, people: &[PersonForecast]| {
            walking(&p).decide(
                &p,
                5_000_000,
                0.0,
                0.0,
                false,
                Some(sighted),
                people,
                &[],
                |_| None,
            )
        };
        let sighted = 0.95; // radians right of the goal, off the 15° grid
        // Nobody about: straight at the goal is cheaper than any turn.
        assert_eq!(decide(sighted, &[]), Decision::Go(0.0));
        // Someone coming head on: the grid's way around costs its whole turn,
        // the sighted way half of it.
        let head_on = [person(1, [0.0, 6.0], [0.0, -1.2])];
        assert_eq!(decide(sighted, &head_on), Decision::Go(sighted));
        // The same way with someone on it is judged like any other candidate.
        let on_it = [head_on[0], person(2, [1.3, 2.1], [0.0, 0.0])];
        let d = decide(sighted, &on_it);
        assert_ne!(d, Decision::Go(sighted), "{d:?}");
        // A way beyond the bend is not a candidate.
        assert_ne!(decide(2.0, &head_on), Decision::Go(2.0));
    }

    #[test]
    fn a_forecast_for_safety_alone_may_add_a_stop_but_never_remove_one() {
        let p = params();
        // A row across the whole fan by constant velocity; a learned
        // forecast that has them all step aside does not clear it.
        let row: heapless::Vec<PersonForecast, 10> = (0..10)
            .map(|i| person(i, [-2.7 + 0.6 * i as f32, 3.5], [0.0, -0.5]))
            .collect();
        let aside: heapless::Vec<PersonForecast, 10> = (0..10)
            .map(|i| person(i, [-2.7 + 0.6 * i as f32, 3.5], [4.0, 0.0]))
            .collect();
        let mut pl = walking(&p);
        let d = pl.decide(&p, 5_000_000, 0.0, 0.0, false, None, &aside, &[], |_| None);
        assert!(
            matches!(d, Decision::Go(_)),
            "the learned alone walks on: {d:?}"
        );
        let mut pl = walking(&p);
        let d = pl.decide(&p, 5_000_000, 0.0, 0.0, false, None, &aside, &row, |_| None);
        assert!(matches!(d, Decision::Stop(_)), "the union stops: {d:?}");
        // And a person constant velocity leaves clear whom the learned
        // forecast puts in the way is kept clear of.
        let clear = [person(1, [2.5, 4.0], [0.0, 0.0])];
        let crossing = [person(1, [2.5, 4.0], [-1.0, -0.3])];
        let mut pl = walking(&p);
        let d = pl.decide(&p, 5_000_000, 0.0, 0.0, false, None, &clear, &[], |_| None);
        assert_eq!(d, Decision::Go(0.0));
        let mut pl = walking(&p);
        let d = pl.decide(
            &p,
            5_000_000,
            0.0,
            0.0,
            false,
            None,
            &crossing,
            &clear,
            |_| None,
        );
        assert_ne!(
            d,
            Decision::Go(0.0),
            "the learned forecast's conflict counts"
        );
    }

    #[test]
    fn someone_head_on_is_walked_around_and_a_crowd_wall_stops() {
        let p = params();
        let mut pl = walking(&p);
        let head_on = [person(1, [0.0, 6.0], [0.0, -1.2])];
        match pl.decide(&p, 5_000_000, 0.0, 0.0, false, None, &head_on, &[], |_| {
            None
        }) {
            Decision::Go(th) => assert!(th.abs() > 0.2, "must turn off the goal: {th}"),
            d => panic!("expected a direction, got {d:?}"),
        }
        // A row of people coming across the whole fan: STOP.
        let mut pl = walking(&p);
        let row: heapless::Vec<PersonForecast, 10> = (0..10)
            .map(|i| person(i, [-2.7 + 0.6 * i as f32, 3.5], [0.0, -0.5]))
            .collect();
        let d = pl.decide(&p, 5_000_000, 0.0, 0.0, false, None, &row, &[], |_| None);
        assert!(matches!(d, Decision::Stop(_)), "{d:?}");
        // The same for a standing wearer is WAIT, never a direction into them.
        let mut pl = Planner::new(&p);
        let row: heapless::Vec<PersonForecast, 10> = (0..9)
            .map(|i| person(i, [-2.4 + 0.6 * i as f32, 1.2], [0.0, 0.0]))
            .collect();
        let d = pl.decide(&p, 5_000_000, 0.0, 0.0, true, None, &row, &[], |_| None);
        assert!(matches!(d, Decision::Wait(_)), "{d:?}");
    }

    #[test]
    fn an_obstacle_along_the_goal_is_walked_around() {
        let p = params();
        let mut pl = walking(&p);
        let d = pl.decide(&p, 5_000_000, 0.0, 0.0, false, None, &[], &[], |b| {
            (b.abs() < 0.3).then_some(1.0)
        });
        match d {
            Decision::Go(th) => assert!(th.abs() >= 0.26, "{th}"),
            d => panic!("{d:?}"),
        }
    }

    #[test]
    fn the_reaction_delay_is_measured_from_cue_to_motion_onset() {
        let p = params();
        let mut r = Response::new(0.7);
        r.step(&p, 1_000_000, Some((0.0, 0.0)));
        r.asked(
            1_000_000,
            Command {
                heading: 0.0,
                speed: 1.2,
            },
            Some(0.0),
        );
        // The wearer starts 1.5 s after the cue (onset 1.5 + 0.3 s to reach the threshold).
        for k in 1..=20u64 {
            let t = 1_000_000 + k * 100_000;
            let v = if k >= 18 { 0.35 } else { 0.0 };
            r.step(&p, t, Some((v, 0.0)));
        }
        assert!(r.delay_s() > 0.75, "{}", r.delay_s());
    }

    #[test]
    fn without_a_goal_a_walk_into_someone_is_warned_of() {
        let p = params();
        let mut pl = walking(&p);
        assert_eq!(
            pl.warn(
                &p,
                5_000_000,
                Some(0.0),
                0.0,
                &[person(1, [3.0, 6.0], [0.0; 2])],
                &[],
                |_| None
            ),
            None
        );
        let d = pl.warn(
            &p,
            5_000_000,
            Some(0.0),
            0.0,
            &[person(1, [0.0, 8.0], [0.0, -1.0])],
            &[],
            |_| None,
        );
        assert!(
            matches!(d, Some(Decision::Go(th)) if th.abs() > 0.4),
            "{d:?}"
        );
        let mut pl = walking(&p);
        let d = pl.warn(
            &p,
            5_000_000,
            Some(0.0),
            0.0,
            &[person(1, [0.0, 1.3], [0.0, 0.0])],
            &[],
            |_| None,
        );
        assert!(matches!(d, Some(Decision::Stop(_))), "{d:?}");
    }
}
