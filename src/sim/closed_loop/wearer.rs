//! The simulated blind wearer: perceives nothing but the cues and reacts to
//! them the way `docs/cues.md` intends, after a human reaction delay, with a
//! human turn rate, aim error and turning bias, veering while it walks, and
//! now and then missing a cue. By default it takes the cues from what the
//! board renders (`felt`: a two-actuator board tells a side and a zone, not
//! a bearing); `Sense::Exact` reads the guide's exact live bearing instead,
//! the kinder wearer of earlier tables, kept for comparison.
//!
//! Why its own model and not the world's social force: a blind walker does
//! not see the crowd, so every avoidance it makes must come from the cues.

use serde::{Deserialize, Serialize};

use crate::guide::CueState;
use crate::sim::world::Rng;

/// What the wearer perceives of the cues.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Sense {
    /// The patterns the output stage renders for the profile's board.
    Rendered,
    /// The guide's state and exact live beacon bearing at every frame.
    Exact,
}

impl Sense {
    pub fn name(self) -> &'static str {
        match self {
            Sense::Rendered => "rendered",
            Sense::Exact => "exact",
        }
    }
}

/// How the simulated wearer reacts (seeded per walk). Defaults and their
/// sources: `docs/closed-loop.md`, "The wearer".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WearerConfig {
    pub sense: Sense,
    /// Reaction delay drawn per walk, uniform in this range, seconds (a
    /// tactile cue takes 1–2 s to act on).
    pub reaction_s: [f32; 2],
    /// Aim error on each cue that changes the direction, degrees (standard
    /// deviation; people's own turn-execution error is about 15°).
    pub aim_noise_deg: f32,
    /// Per-wearer turning bias: a constant offset (standard deviation,
    /// degrees) and a gain on every turn (mean and standard deviation;
    /// turn-by-turn users over-rotate).
    pub bias_deg: f32,
    pub turn_gain: [f32; 2],
    /// Random walk of the intended direction while walking without sight
    /// (veering), degrees per square root of a second.
    pub veer_deg: f32,
    /// Chance that a cue change is missed (the wearer keeps the previous one).
    pub miss_chance: f32,
    /// Turning rate, degrees per second.
    pub turn_rate_deg_s: f32,
    /// Deceleration on STOP, m/s².
    pub stop_decel: f32,
    /// Deceleration on UNCERTAIN / FAIL (slow down, then stand), m/s².
    pub slow_decel: f32,
    /// Acceleration back to walking, m/s².
    pub accel: f32,
    /// Ignores STOP altogether (for the test that shows STOP matters).
    pub ignore_stop: bool,
}

impl WearerConfig {
    /// The wearer of the tables before the honest loop: the guide's exact
    /// bearing 15 times a second, a 0.4–1.0 s reaction, 8° aim error drawn
    /// on state changes only, no bias, no veer, no missed cue.
    pub fn exact() -> Self {
        WearerConfig {
            sense: Sense::Exact,
            reaction_s: [0.4, 1.0],
            aim_noise_deg: 8.0,
            bias_deg: 0.0,
            turn_gain: [1.0, 0.0],
            veer_deg: 0.0,
            miss_chance: 0.0,
            ..WearerConfig::default()
        }
    }
}

impl Default for WearerConfig {
    fn default() -> Self {
        WearerConfig {
            sense: Sense::Rendered,
            reaction_s: [0.5, 2.0],
            aim_noise_deg: 15.0,
            bias_deg: 5.0,
            turn_gain: [1.1, 0.1],
            veer_deg: 2.0,
            miss_chance: 0.05,
            turn_rate_deg_s: 90.0,
            stop_decel: 2.0,
            slow_decel: 0.6,
            accel: 1.0,
            ignore_stop: false,
        }
    }
}

/// What the wearer is doing, from the cue it reacted to last.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Act {
    /// Standing (start-up: nothing cued yet).
    Stand,
    Stop,
    Hold,
    Slow,
    /// Walk towards a world yaw at this fraction of the preferred speed.
    Walk {
        yaw: f32,
        pace: f32,
    },
}

/// Cue perceived at a time, to be acted on after the reaction delay.
#[derive(Clone, Copy, Debug)]
struct Seen {
    due_s: f32,
    state: CueState,
    /// World yaw the cue asks for, as this wearer turns (directional states).
    yaw: Option<f32>,
    /// The side felt: -1 left, 1 right, 0 ahead or none.
    side: i8,
}

pub struct Wearer {
    cfg: WearerConfig,
    rng: Rng,
    pub pos: [f32; 2],
    pub heading: f32,
    pub speed: f32,
    pub v0: f32,
    delay_s: f32,
    /// This wearer's turning bias: offset (rad) and gain.
    bias: f32,
    gain: f32,
    /// A two-actuator board: a cue gives a side and a zone, not a bearing.
    coarse: bool,
    queue: std::collections::VecDeque<Seen>,
    act: Act,
    /// The cue acted on last (state and side) and its aim error.
    acted: Option<(CueState, i8)>,
    missed: bool,
    aim_err: f32,
    /// When the wearer last finished turning onto the direction it walks.
    turned_at: Option<f32>,
    /// When the wearer walking on its own last re-oriented to its goal.
    oriented_at: Option<f32>,
}

/// How often a wearer walking on its own re-orients to its goal, seconds
/// (a cane traveller checks a landmark, a wall or the traffic's sound).
pub const REORIENT_S: f32 = 5.0;

fn wrap(a: f32) -> f32 {
    crate::geom::wrap_pi(a)
}

/// How much further a wearer turns when a coarse cue keeps saying the same
/// side after its turn is done, radians.
fn nudge(state: CueState) -> f32 {
    match state {
        CueState::Bear => 15f32.to_radians(),
        CueState::Turn => 30f32.to_radians(),
        _ => 45f32.to_radians(),
    }
}

impl Wearer {
    pub fn new(cfg: &WearerConfig, seed: u64, pos: [f32; 2], heading: f32, v0: f32) -> Wearer {
        let mut rng = Rng::new(seed);
        let [lo, hi] = cfg.reaction_s;
        let delay_s = if hi > lo { rng.range(lo, hi) } else { lo }.max(0.0);
        // Its own stream, so the reaction and aim draws are as before it.
        let mut bias_rng = Rng::new(seed ^ 0x6269_6173);
        let bias = cfg.bias_deg.to_radians() * bias_rng.normal();
        let gain = (cfg.turn_gain[0] + cfg.turn_gain[1] * bias_rng.normal()).clamp(0.5, 1.5);
        // On the rendered cues the walk starts as the navigation app says
        // "go": walking the way the wearer faces, the goal's way (ON, the
        // board's "on course", is silent).
        let act = match cfg.sense {
            Sense::Rendered => Act::Walk {
                yaw: heading,
                pace: 1.0,
            },
            Sense::Exact => Act::Stand,
        };
        Wearer {
            cfg: cfg.clone(),
            rng,
            pos,
            heading,
            speed: 0.0,
            v0,
            delay_s,
            bias,
            gain,
            coarse: false,
            queue: std::collections::VecDeque::with_capacity(64),
            act,
            acted: None,
            missed: false,
            aim_err: 0.0,
            turned_at: None,
            oriented_at: None,
        }
    }

    /// The cues come from a two-actuator board (a side and a zone).
    pub fn with_coarse_cues(mut self, coarse: bool) -> Self {
        self.coarse = coarse;
        self
    }

    pub fn delay_s(&self) -> f32 {
        self.delay_s
    }

    /// The cue at time `t_s`: its state and, for directional states, the
    /// bearing relative to the wearer (degrees, positive right): the guide's
    /// exact one (`Sense::Exact`) or the one felt (`Sense::Rendered`).
    pub fn perceive(&mut self, t_s: f32, state: CueState, bearing_deg: Option<f32>) {
        let rel = bearing_deg.filter(|b| b.is_finite()).map(f32::to_radians);
        let yaw = rel.map(|r| {
            // A turn as this wearer makes it; "straight on" is no turn.
            let turn = if r == 0.0 {
                0.0
            } else {
                self.gain * r + self.bias
            };
            wrap(self.heading + turn)
        });
        let side = rel.map_or(0, |r| {
            if r > 0.0 {
                1
            } else if r < 0.0 {
                -1
            } else {
                0
            }
        });
        if self.queue.len() >= 256 {
            self.queue.pop_front();
        }
        self.queue.push_back(Seen {
            due_s: t_s + self.delay_s,
            state,
            yaw,
            side,
        });
    }

    /// Walk blind straight at a world yaw (the no-guidance baseline: no delay, no cues).
    pub fn steer_blind(&mut self, yaw: f32) {
        self.act = Act::Walk { yaw, pace: 1.0 };
    }

    /// Walk on its own towards a world yaw (the unaided baseline, and the
    /// warning mode's wearer): every `REORIENT_S` it aims at it again, with
    /// its aim error and bias, and veers in between.
    /// A wearer held by a cue (STOP, WAIT, slow down) re-orients once it
    /// walks again.
    pub fn steer_own(&mut self, t_s: f32, yaw: f32) {
        let held = matches!(self.act, Act::Stop | Act::Hold | Act::Slow);
        if held || self.oriented_at.is_some_and(|t| t_s - t < REORIENT_S) {
            return;
        }
        self.oriented_at = Some(t_s);
        let err = self.cfg.aim_noise_deg.to_radians() * self.rng.normal() + self.bias;
        self.act = Act::Walk {
            yaw: wrap(yaw + err),
            pace: 1.0,
        };
    }

    fn pace(state: CueState) -> f32 {
        match state {
            CueState::On | CueState::Bear => 1.0,
            CueState::Turn => 0.6,
            _ => 0.2,
        }
    }

    fn react(&mut self, s: Seen) {
        let exact = self.cfg.sense == Sense::Exact;
        // The exact wearer follows the live bearing of one state; on the
        // rendered cues a change of side is a new cue too.
        let key = (s.state, if exact { 0 } else { s.side });
        let changed = self.acted != Some(key);
        if changed {
            self.acted = Some(key);
            // A missed cue stays missed while it lasts.
            self.missed = self.cfg.miss_chance > 0.0 && self.rng.chance(self.cfg.miss_chance);
            self.aim_err = self.cfg.aim_noise_deg.to_radians() * self.rng.normal();
        }
        if self.missed {
            return;
        }
        let act = match s.state {
            CueState::Stop if self.cfg.ignore_stop => return,
            CueState::Stop => Act::Stop,
            CueState::Wait => Act::Hold,
            CueState::Uncertain | CueState::Fail => Act::Slow,
            // Felt ON is silence: walk on the way the wearer faces.
            CueState::On if !exact => Act::Walk {
                yaw: if changed {
                    self.heading
                } else {
                    match self.act {
                        Act::Walk { yaw, .. } => yaw,
                        _ => self.heading,
                    }
                },
                pace: 1.0,
            },
            CueState::On | CueState::Bear | CueState::Turn | CueState::Back => {
                let Some(yaw) = s.yaw else { return };
                let pace = Self::pace(s.state);
                if exact || changed {
                    Act::Walk {
                        yaw: wrap(yaw + self.aim_err),
                        pace,
                    }
                } else if self.turned_at.is_some_and(|t| s.due_s - t >= 1.0) {
                    // The same cue again a second after the turn was done:
                    // a side and zone alone say "more that way"; a bearing
                    // says where.
                    let yaw = if self.coarse {
                        self.heading + s.side as f32 * nudge(s.state)
                    } else {
                        yaw + self.aim_err
                    };
                    Act::Walk {
                        yaw: wrap(yaw),
                        pace,
                    }
                } else {
                    return;
                }
            }
        };
        if act != self.act {
            self.turned_at = None;
        }
        self.act = act;
    }

    /// Moves the wearer on by `dt` at time `t_s` (acting on every cue now due).
    /// Returns the velocity.
    pub fn step(&mut self, t_s: f32, dt: f32) -> [f32; 2] {
        while let Some(s) = self.queue.front().copied() {
            if s.due_s > t_s {
                break;
            }
            self.queue.pop_front();
            self.react(s);
        }
        let veer = self.cfg.veer_deg.to_radians() * dt.max(0.0).sqrt();
        let walking = self.speed > 0.1;
        let (target, decel) = match &mut self.act {
            Act::Stand | Act::Hold => (0.0, self.cfg.stop_decel),
            Act::Stop => (0.0, self.cfg.stop_decel),
            Act::Slow => (0.0, self.cfg.slow_decel),
            Act::Walk { yaw, pace } => {
                // Without sight the intended direction drifts (veering).
                if walking && veer > 0.0 {
                    *yaw = wrap(*yaw + veer * self.rng.normal());
                }
                let err = wrap(*yaw - self.heading);
                let max = self.cfg.turn_rate_deg_s.to_radians() * dt;
                self.heading = wrap(self.heading + err.clamp(-max, max));
                if err.abs() < 3f32.to_radians() {
                    self.turned_at.get_or_insert(t_s);
                }
                // Far off the aim, people turn before they walk on.
                let pace = if err.abs() > 1.2 {
                    pace.min(0.3)
                } else {
                    *pace
                };
                (pace * self.v0, self.cfg.stop_decel)
            }
        };
        if self.speed < target {
            self.speed = (self.speed + self.cfg.accel * dt).min(target);
        } else {
            self.speed = (self.speed - decel * dt).max(target);
        }
        let v = [
            self.speed * self.heading.sin(),
            self.speed * self.heading.cos(),
        ];
        self.pos = [self.pos[0] + v[0] * dt, self.pos[1] + v[1] * dt];
        v
    }
}
