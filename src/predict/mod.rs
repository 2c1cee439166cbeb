//! Predictors: from the window's model inputs to the wearer's future path.
//! It must not import `window`, `guide`, `output`, `runtime` or the tooling.
//!
//! `Predictor` is the one trait every forecaster implements (the CXA engine,
//! the constant-velocity fallback). Inputs and outputs are fixed-size, so a
//! prediction allocates nothing. The inputs and outputs themselves
//! (`ModelInput`, `Path`, their dimensions) live in `crate::io`, below both
//! this module and `model`, and are re-exported here.

pub mod arbiter;
pub mod cv;
pub mod engine;
pub mod fallback;
pub mod people;
pub mod select;

pub(crate) use crate::io::MAX_PRED;
pub use crate::io::{MAX_OBS, ModelInput, Path, Pose7};

/// Why a predictor gave no path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PredictError {
    /// The inputs cannot support a prediction (too few ticks, non-finite values).
    BadInput(&'static str),
    /// The predictor's output failed its sanity check.
    BadOutput(&'static str),
}

impl core::fmt::Display for PredictError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PredictError::BadInput(why) => write!(f, "bad input: {why}"),
            PredictError::BadOutput(why) => write!(f, "bad output: {why}"),
        }
    }
}

/// A forecaster. `predict` takes `&mut self` so implementations can keep
/// scratch buffers allocated at construction; it must not allocate.
pub trait Predictor {
    fn name(&self) -> &'static str;
    fn predict(&mut self, input: &ModelInput, out: &mut Path) -> Result<(), PredictError>;
    /// One line for the end-of-run summary (not called on the hot path).
    fn describe(&self) -> String {
        self.name().to_string()
    }
    /// Which predictor made the last path (the cue log's `by`).
    fn source(&self) -> &'static str {
        self.name()
    }
    /// The online score against the recorded future, for predictors that keep one.
    fn score(&self) -> Option<arbiter::Score> {
        None
    }
}

/// A predictor with the encoders that turn frames' scene maps into the
/// codes it reads (its model file's; none for constant velocity), and the
/// forecaster of the people around the planner uses (None: constant
/// velocity). The window runs the encoders, so the predictor keeps no
/// copy; `select` makes them all.
pub struct Forecaster {
    pub predictor: Box<dyn Predictor + Send>,
    pub scene: Vec<crate::model::SceneEncoder>,
    pub people: Option<Box<dyn crate::forecast::Forecast + Send>>,
}

impl From<Box<dyn Predictor + Send>> for Forecaster {
    fn from(predictor: Box<dyn Predictor + Send>) -> Self {
        Forecaster {
            predictor,
            scene: Vec::new(),
            people: None,
        }
    }
}

impl<P: Predictor + Send + 'static> From<Box<P>> for Forecaster {
    fn from(predictor: Box<P>) -> Self {
        Forecaster {
            predictor,
            scene: Vec::new(),
            people: None,
        }
    }
}
