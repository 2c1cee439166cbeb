//! The simulated blind wearer: perceives nothing but the cues (state and
//! beacon bearing) and reacts to them the way `docs/cues.md` intends,
//! after a human reaction delay and with a human turn rate and aim error.
//!
//! Why its own model and not the world's social force: a blind walker does
//! not see the crowd, so every avoidance it makes must come from the cues.

use serde::{Deserialize, Serialize};

use crate::guide::CueState;
use crate::sim::world::Rng;

/// How the simulated wearer reacts (seeded per walk).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WearerConfig {
    /// Reaction delay drawn per walk, uniform in this range, seconds.
    pub reaction_s: [f32; 2],
    /// Aim error on each new cue, degrees (standard deviation; people's own
    /// turn-execution error is about 15°).
    pub aim_noise_deg: f32,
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

impl Default for WearerConfig {
    fn default() -> Self {
        WearerConfig {
            reaction_s: [0.4, 1.0],
            aim_noise_deg: 8.0,
            miss_chance: 0.0,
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
    /// World yaw of the beacon when perceived (directional states).
    yaw: Option<f32>,
}

pub struct Wearer {
    cfg: WearerConfig,
    rng: Rng,
    pub pos: [f32; 2],
    pub heading: f32,
    pub speed: f32,
    pub v0: f32,
    delay_s: f32,
    queue: std::collections::VecDeque<Seen>,
    act: Act,
    /// The cue state acted on last and its aim error.
    acted: Option<CueState>,
    missed: bool,
    aim_err: f32,
}

fn wrap(a: f32) -> f32 {
    crate::geom::wrap_pi(a)
}

impl Wearer {
    pub fn new(cfg: &WearerConfig, seed: u64, pos: [f32; 2], heading: f32, v0: f32) -> Wearer {
        let mut rng = Rng::new(seed);
        let [lo, hi] = cfg.reaction_s;
        let delay_s = if hi > lo { rng.range(lo, hi) } else { lo }.max(0.0);
        Wearer {
            cfg: cfg.clone(),
            rng,
            pos,
            heading,
            speed: 0.0,
            v0,
            delay_s,
            queue: std::collections::VecDeque::with_capacity(64),
            act: Act::Stand,
            acted: None,
            missed: false,
            aim_err: 0.0,
        }
    }

    pub fn delay_s(&self) -> f32 {
        self.delay_s
    }

    /// The cue at time `t_s`: its state and, for directional states, the
    /// beacon's bearing relative to the wearer (degrees, positive right).
    pub fn perceive(&mut self, t_s: f32, state: CueState, bearing_deg: Option<f32>) {
        let yaw = bearing_deg
            .filter(|b| b.is_finite())
            .map(|b| wrap(self.heading + b.to_radians()));
        if self.queue.len() >= 256 {
            self.queue.pop_front();
        }
        self.queue.push_back(Seen {
            due_s: t_s + self.delay_s,
            state,
            yaw,
        });
    }

    /// Walk blind straight at a world yaw (the no-guidance baseline: no delay, no cues).
    pub fn steer_blind(&mut self, yaw: f32) {
        self.act = Act::Walk { yaw, pace: 1.0 };
    }

    fn react(&mut self, s: Seen) {
        if self.acted != Some(s.state) {
            self.acted = Some(s.state);
            // A missed cue stays missed while it lasts.
            self.missed = self.cfg.miss_chance > 0.0 && self.rng.chance(self.cfg.miss_chance);
            self.aim_err = self.cfg.aim_noise_deg.to_radians() * self.rng.normal();
        }
        if self.missed {
            return;
        }
        self.act = match s.state {
            CueState::Stop if self.cfg.ignore_stop => return,
            CueState::Stop => Act::Stop,
            CueState::Wait => Act::Hold,
            CueState::Uncertain | CueState::Fail => Act::Slow,
            CueState::On | CueState::Bear | CueState::Turn | CueState::Back => {
                let Some(yaw) = s.yaw else { return };
                let pace = match s.state {
                    CueState::On | CueState::Bear => 1.0,
                    CueState::Turn => 0.6,
                    _ => 0.2,
                };
                Act::Walk {
                    yaw: wrap(yaw + self.aim_err),
                    pace,
                }
            }
        };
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
        let (target, decel) = match self.act {
            Act::Stand | Act::Hold => (0.0, self.cfg.stop_decel),
            Act::Stop => (0.0, self.cfg.stop_decel),
            Act::Slow => (0.0, self.cfg.slow_decel),
            Act::Walk { yaw, pace } => {
                let err = wrap(yaw - self.heading);
                let max = self.cfg.turn_rate_deg_s.to_radians() * dt;
                self.heading = wrap(self.heading + err.clamp(-max, max));
                // Far off the aim, people turn before they walk on.
                let pace = if err.abs() > 1.2 { pace.min(0.3) } else { pace };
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
