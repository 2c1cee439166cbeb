//! How often the wearer is told things: the heartbeat (`[output.heartbeat]`,
//! a faint tick on a fixed grid that says "alive" while guidance is on, so
//! a silence means "clear", never "dead") and the cue-rate budget
//! (`[output.budget]`, at most K direction changes and K' callouts a
//! minute; STOP, FAIL and every change out of or into a non-directional
//! state pass always). Both are fixed-size, so they cost no allocation.

use serde::Deserialize;

use crate::check::{Invalid, in_range};
use crate::frame::Micros;
use crate::guide::{CueEvent, CueState};

/// `[output.heartbeat]`: a tick every `period_s` on each channel named.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeartbeatConfig {
    pub period_s: f32,
    pub haptic: bool,
    pub audio: bool,
}

impl Default for HeartbeatConfig {
    fn default() -> Self {
        HeartbeatConfig {
            period_s: 5.0,
            haptic: false,
            audio: false,
        }
    }
}

impl HeartbeatConfig {
    pub(crate) fn validate(&self) -> Result<(), Invalid> {
        in_range("period_s", self.period_s, 1.0, 60.0)
    }

    pub(crate) fn period_us(&self) -> Micros {
        (self.period_s as f64 * 1e6) as Micros
    }
}

/// The heartbeat tick: 40 ms (audio: a soft 300 Hz note, under every cue's
/// pitch; haptics: the front motor(s) at 35 %).
pub(crate) const BEAT_US: Micros = 40_000;
pub(crate) const BEAT_HZ: f32 = 300.0;
pub(crate) const BEAT_AUDIO_LEVEL: f32 = 0.25;
pub(crate) const BEAT_HAPTIC_LEVEL: f32 = 0.35;
/// `[output.haptic] on_tick = true` (the old ON tick) is this heartbeat on haptics.
pub(crate) const ON_TICK_PERIOD_US: Micros = 3_000_000;

/// Whether the heartbeat plays in `state` (FAIL has its own figure).
pub(crate) fn beats_in(state: CueState) -> bool {
    state != CueState::Fail
}

/// `[output.budget]`: most non-safety cues a minute (0: no limit).
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct BudgetConfig {
    /// Changes between ON, BEAR, TURN and BACK (or of their side).
    pub changes_per_min: u32,
    /// Speech callouts other than alarms ("stop", "guidance paused",
    /// "guidance resumed") and the ones the wearer asks for.
    pub phrases_per_min: u32,
}

impl BudgetConfig {
    pub(crate) fn validate(&self) -> Result<(), Invalid> {
        in_range("changes_per_min", self.changes_per_min, 0, MAX_PER_MIN)?;
        in_range("phrases_per_min", self.phrases_per_min, 0, MAX_PER_MIN)
    }
}

const MAX_PER_MIN: u32 = 60;
const MINUTE_US: Micros = 60_000_000;

/// A sliding minute of spent cues.
#[derive(Debug, Default)]
pub(crate) struct Budget {
    per_min: u32,
    spent: heapless::Deque<Micros, { MAX_PER_MIN as usize }>,
}

impl Budget {
    pub(crate) fn new(per_min: u32) -> Self {
        Budget {
            per_min: per_min.min(MAX_PER_MIN),
            spent: heapless::Deque::new(),
        }
    }

    /// Spends one cue at `t` if the last minute has room.
    pub(crate) fn spend(&mut self, t: Micros) -> bool {
        if self.per_min == 0 {
            return true;
        }
        while self
            .spent
            .front()
            .is_some_and(|&s| t.saturating_sub(s) >= MINUTE_US)
        {
            self.spent.pop_front();
        }
        if self.spent.len() >= self.per_min as usize {
            return false;
        }
        let _ = self.spent.push_back(t);
        true
    }
}

/// The direction-change budget in front of the renderers: a change it has
/// no room for waits (the newest wins), and is played when room comes, at
/// that time; the live bearing keeps steering the cue being played meanwhile.
#[derive(Debug, Default)]
pub(crate) struct ChangeBudget {
    budget: Budget,
    playing: Option<CueState>,
    waiting: Option<CueEvent>,
}

impl ChangeBudget {
    pub(crate) fn new(per_min: u32) -> Self {
        ChangeBudget {
            budget: Budget::new(per_min),
            playing: None,
            waiting: None,
        }
    }

    /// Whether `ev` plays now (else it waits).
    pub(crate) fn admit(&mut self, ev: &CueEvent) -> bool {
        let change = ev.state.is_directional() && self.playing.is_some_and(|s| s.is_directional());
        if change && !self.budget.spend(ev.t_us) {
            self.waiting = Some(*ev);
            return false;
        }
        self.waiting = None;
        self.playing = Some(ev.state);
        true
    }

    /// A waiting change the budget has room for at `now`, timed `now`.
    pub(crate) fn release(&mut self, now: Micros) -> Option<CueEvent> {
        let ev = self.waiting?;
        if !self.budget.spend(now) {
            return None;
        }
        self.waiting = None;
        self.playing = Some(ev.state);
        Some(CueEvent { t_us: now, ..ev })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(t_s: f64, state: CueState) -> CueEvent {
        CueEvent {
            t_us: (t_s * 1e6) as Micros,
            state,
            bearing_deg: state.is_directional().then_some(10.0),
            reason: "test",
            by: None,
        }
    }

    #[test]
    fn a_budget_spends_at_most_k_a_minute_on_a_sliding_minute() {
        let mut b = Budget::new(2);
        assert!(b.spend(0));
        assert!(b.spend(10_000_000));
        assert!(!b.spend(59_999_999));
        assert!(b.spend(60_000_000));
        assert!(!b.spend(61_000_000));
        let mut free = Budget::new(0);
        assert!((0..1000).all(|i| free.spend(i)));
    }

    #[test]
    fn changes_wait_for_room_and_safety_never_waits() {
        use CueState::*;
        let mut c = ChangeBudget::new(1);
        assert!(c.admit(&ev(0.0, On)));
        assert!(c.admit(&ev(1.0, Bear)), "the first change of the minute");
        assert!(!c.admit(&ev(2.0, Turn)), "the second waits");
        assert!(!c.admit(&ev(3.0, Bear)), "the newest waits instead");
        assert_eq!(c.release(30_000_000), None);
        // STOP and FAIL, and leaving them, pass at once and drop the wait.
        assert!(c.admit(&ev(4.0, Stop)));
        assert_eq!(c.release(61_000_000), None);
        assert!(
            c.admit(&ev(5.0, Turn)),
            "out of STOP is no direction change"
        );
        assert!(!c.admit(&ev(6.0, On)));
        let got = c.release(61_000_000).expect("room again");
        assert_eq!((got.t_us, got.state), (61_000_000, On));
        assert!(c.admit(&ev(62.0, Fail)));
    }
}
