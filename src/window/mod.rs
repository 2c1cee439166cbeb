//! The observation window: resamples the pose stream to exact ticks and builds
//! the model inputs as the paper defines them.
//!
//! STUB: interface fixed, body to be written.

use serde::Deserialize;

use crate::config::Invalid;
use crate::frame::Frame;
use crate::frame::validate::Quality;
use crate::predict::ModelInput;

/// `[window]` section.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindowConfig {
    /// History and prediction rate (2 Hz in the paper).
    pub tick_hz: f32,
    /// Observed ticks (3 in the paper).
    pub t_obs: usize,
    /// Predicted ticks (7 in the paper).
    pub t_pred: usize,
}

impl Default for WindowConfig {
    fn default() -> Self {
        WindowConfig {
            tick_hz: 2.0,
            t_obs: 3,
            t_pred: 7,
        }
    }
}

impl WindowConfig {
    pub fn validate(&self) -> Result<(), Invalid> {
        crate::config::in_range("tick_hz", self.tick_hz, 0.5, 10.0)?;
        crate::config::in_range("t_obs", self.t_obs, 2, crate::predict::MAX_OBS)?;
        crate::config::in_range("t_pred", self.t_pred, 1, crate::predict::MAX_PRED)?;
        Ok(())
    }
}

pub struct Window {
    input: ModelInput,
}

impl Window {
    /// `code_dim`: floats per scene code in use (from the recording header / model).
    pub fn new(cfg: &WindowConfig, _code_dim: usize) -> Self {
        Window {
            input: ModelInput::zeroed(cfg.t_obs, cfg.t_pred, 1.0 / cfg.tick_hz),
        }
    }

    /// Adds an accepted frame. Returns true when a new tick completed and
    /// `input()` holds a full observation ending at that tick.
    pub fn push(&mut self, _frame: &Frame, _quality: Quality) -> bool {
        todo!()
    }

    pub fn input(&self) -> &ModelInput {
        &self.input
    }

    /// Forgets the history (after a time or pose jump).
    pub fn reset(&mut self) {
        todo!()
    }
}
