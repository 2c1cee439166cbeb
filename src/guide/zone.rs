//! Bearing zones (ON / BEAR / TURN / BACK) and their debounce.
//!
//! Kept apart from the top-level state machine because zones carry their own
//! memory: angle hysteresis on the ON and BACK edges, the "raise urgency now,
//! lower it only after 1 s" rule, and the rule that a change lands only on a
//! pulse boundary of the pattern being played. Together these stop a bearing
//! that dithers around a threshold from making the cues stutter.
//!
//! Pulse periods follow the haptic patterns of `docs/cues.md`: BEAR and TURN repeat
//! every 1 s, BACK every 2 s. ON is silent on the haptics, so its period is its
//! audio beat (1 per second); taking the optional 3 s front tick instead would
//! delay a raise out of ON by up to 3 s, too slow for a walker.

use super::CueState;
use crate::frame::Micros;

/// Near the rear, a BACK cue keeps its turn side until the bearing is this far
/// past 180°, so a target straight behind does not flip the side every update.
const BACK_SIDE_MARGIN_DEG: f32 = 10.0;

/// A directional cue: zone and side (-1 left, +1 right; ignored for ON).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Dir {
    pub zone: CueState,
    pub side: i8,
}

impl Dir {
    fn same(self, o: Dir) -> bool {
        self.zone == o.zone && (self.zone == CueState::On || self.side == o.side)
    }
    fn sided(self) -> bool {
        self.zone != CueState::On
    }
}

fn urgency(z: CueState) -> u8 {
    match z {
        CueState::Bear => 1,
        CueState::Turn => 2,
        CueState::Back => 3,
        _ => 0,
    }
}

/// Pulse (or beat) period of a directional state's pattern.
pub(crate) fn period_us(z: CueState) -> Micros {
    match z {
        CueState::Back => 2_000_000,
        _ => 1_000_000,
    }
}

/// Zone edges in degrees of |bearing|, and the hold for lowering urgency.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Thresholds {
    pub on_enter: f32,
    pub on_leave: f32,
    pub turn: f32,
    pub back_enter: f32,
    pub back_leave: f32,
    pub lower_hold_us: Micros,
}

/// The zone a bearing asks for, given the zone shown now (for hysteresis).
pub(crate) fn classify(th: &Thresholds, b_deg: f32, shown: Option<Dir>) -> Dir {
    let a = b_deg.abs();
    let prev = shown.map(|d| d.zone);
    let zone = if a < th.on_enter || (a <= th.on_leave && prev == Some(CueState::On)) {
        CueState::On
    } else if a < th.turn {
        CueState::Bear
    } else if a > th.back_enter || (a >= th.back_leave && prev == Some(CueState::Back)) {
        CueState::Back
    } else {
        CueState::Turn
    };
    let side = match shown {
        Some(d)
            if zone == CueState::Back
                && d.zone == CueState::Back
                && a > 180.0 - BACK_SIDE_MARGIN_DEG =>
        {
            d.side
        }
        _ if b_deg < 0.0 => -1,
        _ => 1,
    };
    Dir { zone, side }
}

/// What the directional cue shows, and what it is waiting to change to.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Zones {
    pub shown: Dir,
    /// Start of the pattern being played; boundaries are `phase + k * period`.
    phase: Micros,
    /// A raise (or side change) waiting for the next boundary: since when, to what.
    raise: Option<(Micros, Dir)>,
    /// Asked-for zones have been less urgent since this time; the most urgent of them.
    lower: Option<(Micros, CueState)>,
}

/// Why the shown zone changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Change {
    Zone,
    Side,
}

impl Zones {
    pub fn start(th: &Thresholds, b_deg: f32, t: Micros) -> Zones {
        Zones {
            shown: classify(th, b_deg, None),
            phase: t,
            raise: None,
            lower: None,
        }
    }

    /// Feeds the current bearing at time `t`; returns the change if the shown
    /// zone switched at `t` (only possible on a pulse boundary).
    pub fn update(&mut self, th: &Thresholds, b_deg: f32, t: Micros) -> Option<Change> {
        self.ask(th, b_deg, t);
        let due = self.due(th)?;
        if due > t {
            return None;
        }
        let new = match (self.raise, self.lower) {
            (Some((_, d)), _) => d,
            (None, Some((_, z))) => Dir {
                zone: z,
                side: self.shown.side,
            },
            (None, None) => return None,
        };
        let change = if new.zone == self.shown.zone {
            Change::Side
        } else {
            Change::Zone
        };
        self.shown = new;
        self.phase = t;
        self.raise = None;
        self.lower = None;
        // A lowering may continue (BACK held to TURN while the bearing is in
        // BEAR); its 1 s starts afresh, which can only make it more cautious.
        self.ask(th, b_deg, t);
        Some(change)
    }

    fn ask(&mut self, th: &Thresholds, b_deg: f32, t: Micros) {
        let cand = classify(th, b_deg, Some(self.shown));
        // Pointing the wrong way is worse than a too-urgent cue, so a side
        // change is never held back by the lowering rule.
        let side_change = cand.sided() && self.shown.sided() && cand.side != self.shown.side;
        if side_change || urgency(cand.zone) > urgency(self.shown.zone) {
            let since = self.raise.map_or(t, |r| r.0);
            self.raise = Some((since, cand));
            self.lower = None;
        } else if cand.same(self.shown) {
            self.raise = None;
            self.lower = None;
        } else {
            self.raise = None;
            self.lower = Some(match self.lower {
                Some((s, m)) if urgency(m) >= urgency(cand.zone) => (s, m),
                Some((s, _)) => (s, cand.zone),
                None => (t, cand.zone),
            });
        }
    }

    /// When the pending change (if any) takes effect.
    pub fn due(&self, th: &Thresholds) -> Option<Micros> {
        let from = match (self.raise, self.lower) {
            (Some((s, _)), _) => s,
            (None, Some((s, _))) => s.saturating_add(th.lower_hold_us),
            (None, None) => return None,
        };
        Some(self.next_boundary(from))
    }

    /// The first pulse boundary at or after `from`, but never the start of
    /// the pattern itself: every shown zone plays at least one full pulse.
    fn next_boundary(&self, from: Micros) -> Micros {
        let p = period_us(self.shown.zone);
        let k = from.saturating_sub(self.phase).div_ceil(p).max(1);
        self.phase.saturating_add(k.saturating_mul(p))
    }
}
