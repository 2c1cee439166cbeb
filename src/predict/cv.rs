//! Constant velocity (and yaw rate): the fallback predictor.
//!
//! STUB: interface fixed, body to be written.

use super::{ModelInput, Path, PredictError, Predictor};

#[derive(Default)]
pub struct ConstantVelocity;

impl Predictor for ConstantVelocity {
    fn name(&self) -> &'static str {
        "constant-velocity"
    }
    fn predict(&mut self, _input: &ModelInput, _out: &mut Path) -> Result<(), PredictError> {
        todo!()
    }
}
