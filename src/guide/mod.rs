//! Guidance: from predicted paths and hazards to the cue state machine of
//! `../shared/notes/cues.md`.
//!
//! STUB: interface fixed, body to be written.

use serde::Deserialize;

use crate::config::Invalid;
use crate::frame::validate::Quality;
use crate::frame::{Frame, Micros};
use crate::predict::{ModelInput, Path};

/// `[cues]` section.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CueConfig {
    /// ON zone half-width on entry, degrees (user setting, 5–20).
    pub on_axis_deg: f32,
}

impl Default for CueConfig {
    fn default() -> Self {
        CueConfig { on_axis_deg: 10.0 }
    }
}

impl CueConfig {
    pub fn validate(&self) -> Result<(), Invalid> {
        crate::config::in_range("on_axis_deg", self.on_axis_deg, 5.0, 20.0)
    }
}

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
}

/// Events produced by one call.
pub type Events = heapless::Vec<CueEvent, 8>;

pub struct Guide {
    state: CueState,
}

impl Guide {
    pub fn new(_cfg: &CueConfig) -> Self {
        Guide {
            state: CueState::Fail,
        }
    }
    pub fn state(&self) -> CueState {
        self.state
    }
    /// Every accepted frame (liveness, hazards from looming people and depth).
    pub fn on_frame(&mut self, _now: Micros, _frame: &Frame, _quality: Quality, _out: &mut Events) {
        todo!()
    }
    /// Every prediction; `path` is None when the predictor failed.
    pub fn on_prediction(
        &mut self,
        _now: Micros,
        _input: &ModelInput,
        _path: Option<&Path>,
        _out: &mut Events,
    ) {
        todo!()
    }
    /// Time passing, with or without input (timeouts such as FAIL).
    pub fn on_time(&mut self, _now: Micros, _out: &mut Events) {
        todo!()
    }
}
