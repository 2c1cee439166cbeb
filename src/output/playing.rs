//! What the renderers share: the cue being played, and how directional
//! output fades when frames stop coming.

use crate::frame::Micros;
use crate::guide::CueState;

/// The cue being played: state, when it started (its pattern's phase), and
/// for directional states the side (-1 left, +1 right) the guide chose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Playing {
    pub state: CueState,
    pub(crate) since_us: Micros,
    pub side: i8,
}

impl Playing {
    pub(crate) fn from_event(t_us: Micros, state: CueState, bearing_deg: Option<f32>) -> Self {
        let side = match bearing_deg {
            Some(b) if b < 0.0 => -1,
            _ => 1,
        };
        Playing {
            state,
            since_us: t_us,
            side,
        }
    }
}

/// Directional cues fade out when frames stop: full for this long after the
/// newest frame, then linearly to silence at `FADE_END_US` (the spec asks for
/// directional cues gone within 0.5 s, before FAIL takes over at 1 s).
pub(crate) const FADE_START_US: Micros = 250_000;
pub(crate) const FADE_END_US: Micros = 500_000;

/// Gain of directional output at `t` given the newest frame's time.
pub(crate) fn freshness(t: Micros, last_input_us: Option<Micros>) -> f32 {
    let Some(last) = last_input_us else {
        return 0.0;
    };
    let age = t.saturating_sub(last);
    if age <= FADE_START_US {
        1.0
    } else if age >= FADE_END_US {
        0.0
    } else {
        1.0 - (age - FADE_START_US) as f32 / (FADE_END_US - FADE_START_US) as f32
    }
}
