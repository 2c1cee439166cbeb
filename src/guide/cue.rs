//! What the guide says: the cue states in priority order, and the
//! timestamped events it emits on every change. The renderers and sinks
//! consume these and nothing else of the guide.

use crate::frame::Micros;

/// Guidance states, highest priority first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CueState {
    Fail,
    Stop,
    Uncertain,
    Wait,
    On,
    Bear,
    Turn,
    Back,
}

impl CueState {
    pub const ALL: [CueState; 8] = [
        CueState::Fail,
        CueState::Stop,
        CueState::Uncertain,
        CueState::Wait,
        CueState::On,
        CueState::Bear,
        CueState::Turn,
        CueState::Back,
    ];
    pub fn name(self) -> &'static str {
        match self {
            CueState::Fail => "FAIL",
            CueState::Stop => "STOP",
            CueState::Uncertain => "UNCERTAIN",
            CueState::Wait => "WAIT",
            CueState::On => "ON",
            CueState::Bear => "BEAR",
            CueState::Turn => "TURN",
            CueState::Back => "BACK",
        }
    }
    /// Only the bearing states point anywhere.
    pub fn is_directional(self) -> bool {
        matches!(
            self,
            CueState::On | CueState::Bear | CueState::Turn | CueState::Back
        )
    }
}

/// One timestamped cue: the state entered, and for directional states the bearing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CueEvent {
    pub t_us: Micros,
    pub state: CueState,
    /// Degrees, positive to the right; `None` for non-directional states.
    pub bearing_deg: Option<f32>,
    pub reason: &'static str,
    /// The predictor whose path gave a directional cue (set by the pipeline).
    pub by: Option<&'static str>,
}

/// Events produced by one call. Should one call ever produce more (a very
/// late `on_time` after many expiries), the oldest are dropped, so the last
/// event always tells the state the guide is in.
pub type Events = heapless::Vec<CueEvent, 8>;
