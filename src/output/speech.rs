//! Phrases for cue events, under the spec's rate limits: speech always after
//! the state's earcon, at least 5 s between utterances, the same message at
//! most every 15 s; STOP interrupts, clears what is waiting, and is always said.
//!
//! Words are the slowest channel, so only one phrase waits at a time and a
//! newer one replaces it: a direction said late would be wrong. Phrases are
//! `&'static str`, so queueing them never allocates.

use std::io;

use serde::Deserialize;

use super::audio::{FAIL_FIGURE_MS, STOP_BURST_MS};
use crate::frame::Micros;
use crate::guide::CueState;

use crate::check::{Invalid, in_range};
use crate::output::control::Gate;
use crate::output::pace::Budget;

/// How much is said (user setting).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Verbosity {
    /// Nothing at all.
    Off,
    /// Only alarms: "stop", "guidance paused".
    Alarms,
    /// Alarms, turns and turning back, uncertainty.
    #[default]
    Normal,
    /// Also bearing corrections and "on course".
    Verbose,
}

/// Where phrases go (a text-to-speech thread, a log).
pub trait SpeechOut {
    /// `interrupt`: cut off whatever is being said.
    fn say(&mut self, t_us: Micros, phrase: &'static str, interrupt: bool) -> io::Result<()>;
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// The phrase for entering a state, the least verbosity that says it, and
/// how long its earcon lasts.
pub(crate) fn phrase(
    state: CueState,
    side: i8,
    from_fail: bool,
) -> Option<(&'static str, Verbosity, u32)> {
    let left = side < 0;
    Some(match state {
        CueState::Stop => ("stop", Verbosity::Alarms, STOP_BURST_MS),
        CueState::Fail => ("guidance paused", Verbosity::Alarms, FAIL_FIGURE_MS),
        CueState::Uncertain => ("unsure, hold your course", Verbosity::Normal, 150),
        CueState::Back => ("turn around", Verbosity::Normal, 100),
        CueState::Turn if left => ("turn left", Verbosity::Normal, 100),
        CueState::Turn => ("turn right", Verbosity::Normal, 100),
        _ if from_fail => ("guidance resumed", Verbosity::Alarms, 100),
        CueState::Bear if left => ("bear left", Verbosity::Verbose, 100),
        CueState::Bear => ("bear right", Verbosity::Verbose, 100),
        CueState::On => ("on course", Verbosity::Verbose, 100),
        CueState::Wait => return None,
    })
}

/// Rate limits (from `SpeechConfig`).
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    pub(crate) min_gap_us: Micros,
    pub(crate) same_gap_us: Micros,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            min_gap_us: 5_000_000,
            same_gap_us: 15_000_000,
        }
    }
}

#[derive(Clone, Copy, Debug)]
struct Pending {
    due_us: Micros,
    phrase: &'static str,
    interrupt: bool,
    /// Asked for by the wearer (repeat-last, heading): exempt from the
    /// same-message rule, the budget and a pause.
    asked: bool,
    /// An alarm phrase (exempt from the budget).
    alarm: bool,
}

pub struct Speaker {
    verbosity: Verbosity,
    limits: Limits,
    pending: Option<Pending>,
    last: Option<(Micros, &'static str)>,
    /// When each recent message was last said (a few distinct ones suffice).
    said: heapless::Vec<(&'static str, Micros), 8>,
    state: Option<CueState>,
    /// Paused or muted: only the alarms kept on are said.
    gate: Gate,
    /// Callouts a minute (`[output.budget] phrases_per_min`).
    budget: Budget,
}

impl Speaker {
    pub fn new(verbosity: Verbosity, limits: Limits) -> Self {
        Speaker {
            verbosity,
            limits,
            pending: None,
            last: None,
            said: heapless::Vec::new(),
            state: None,
            gate: Gate::default(),
            budget: Budget::default(),
        }
    }

    /// At most `per_min` callouts a minute (0: no limit; alarms and asked phrases pass).
    pub fn with_budget(mut self, per_min: u32) -> Self {
        self.budget = Budget::new(per_min);
        self
    }

    pub(crate) fn set_gate(&mut self, gate: Gate) {
        self.gate = gate;
        if self
            .pending
            .is_some_and(|p| !p.asked && self.state.is_some_and(|s| !gate.allows(s)))
        {
            self.pending = None;
        }
    }

    pub(crate) fn verbosity(&self) -> Verbosity {
        self.verbosity
    }

    pub(crate) fn set_verbosity(&mut self, v: Verbosity) {
        self.verbosity = v;
    }

    /// A phrase the wearer asked for (e.g. the heading), said as soon as the gaps allow.
    pub(crate) fn say_asked(&mut self, t_us: Micros, phrase: &'static str) {
        self.pending = Some(Pending {
            due_us: t_us,
            phrase,
            interrupt: false,
            asked: true,
            alarm: false,
        });
    }

    /// A cue event: queues its phrase after its earcon, if the verbosity says it.
    pub fn on_event(&mut self, t_us: Micros, state: CueState, bearing_deg: Option<f32>) {
        let side = if bearing_deg.is_some_and(|b| b < 0.0) {
            -1
        } else {
            1
        };
        let from_fail = self.state == Some(CueState::Fail);
        let was = self.state.replace(state);
        if was == Some(state) && state != CueState::Turn && state != CueState::Bear {
            return;
        }
        let Some((phrase, least, earcon_ms)) = phrase(state, side, from_fail) else {
            self.pending = None;
            return;
        };
        if self.verbosity < least || !self.gate.allows(state) {
            // A stale direction must not be said after the state moved on.
            self.pending = None;
            return;
        }
        let interrupt = state == CueState::Stop;
        self.pending = Some(Pending {
            due_us: t_us.saturating_add(earcon_ms as Micros * 1000),
            phrase,
            interrupt,
            asked: false,
            alarm: least == Verbosity::Alarms,
        });
    }

    /// The wearer asked to hear the last phrase again (a button).
    pub fn repeat_last(&mut self, t_us: Micros) {
        if let Some((_, phrase)) = self.last {
            self.pending = Some(Pending {
                due_us: t_us,
                phrase,
                interrupt: false,
                asked: true,
                alarm: false,
            });
        }
    }

    /// Says the waiting phrase once its time and the rate limits allow;
    /// returns what was said.
    pub fn advance(
        &mut self,
        now: Micros,
        out: &mut dyn SpeechOut,
    ) -> io::Result<Option<(Micros, &'static str)>> {
        let Some(p) = self.pending else {
            return Ok(None);
        };
        let mut at = p.due_us;
        if let (false, Some((t, _))) = (p.interrupt, self.last) {
            at = at.max(t.saturating_add(self.limits.min_gap_us));
        }
        if now < at {
            return Ok(None);
        }
        self.pending = None;
        let recent = self
            .said
            .iter()
            .find(|(m, _)| *m == p.phrase)
            .is_some_and(|&(_, t)| at < t.saturating_add(self.limits.same_gap_us));
        if recent && !p.interrupt && !p.asked {
            return Ok(None);
        }
        if !p.alarm && !p.asked && !self.budget.spend(at) {
            return Ok(None);
        }
        out.say(at, p.phrase, p.interrupt)?;
        self.last = Some((at, p.phrase));
        if let Some(e) = self.said.iter_mut().find(|(m, _)| *m == p.phrase) {
            e.1 = at;
        } else {
            if self.said.is_full() {
                // Forget the message said longest ago.
                if let Some(i) = (0..self.said.len()).min_by_key(|&i| self.said[i].1) {
                    self.said.swap_remove(i);
                }
            }
            let _ = self.said.push((p.phrase, at));
        }
        Ok(Some((at, p.phrase)))
    }
}

/// Text to speech: a command run per phrase on its own thread, or a log.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpeechConfig {
    /// Program given each phrase as its last argument (e.g. `espeak-ng`); none: phrases are logged.
    pub command: Option<String>,
    pub args: Vec<String>,
    /// Least time between two utterances, seconds.
    pub min_gap_s: f32,
    /// Least time before the same message again, seconds.
    pub same_gap_s: f32,
}

impl Default for SpeechConfig {
    fn default() -> Self {
        SpeechConfig {
            command: None,
            args: Vec::new(),
            min_gap_s: 5.0,
            same_gap_s: 15.0,
        }
    }
}

impl SpeechConfig {
    /// `[output.speech]`: the gaps, and a command that can be named.
    pub(crate) fn validate(&self) -> Result<(), Invalid> {
        in_range("min_gap_s", self.min_gap_s, 0.5, 60.0)?;
        in_range("same_gap_s", self.same_gap_s, self.min_gap_s, 600.0)?;
        if self.command.as_deref().is_some_and(|c| c.trim().is_empty()) {
            return Err(Invalid::new(
                "command",
                "must name a program, or be left out",
            ));
        }
        Ok(())
    }

    /// The speaker's rate limits in the frame clock's microseconds.
    pub(crate) fn limits(&self) -> Limits {
        Limits {
            min_gap_us: (self.min_gap_s as f64 * 1e6) as u64,
            same_gap_us: (self.same_gap_s as f64 * 1e6) as u64,
        }
    }
}
