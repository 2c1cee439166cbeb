//! The trainer (feature `train`): the CXA-Transformer in burn on the ndarray
//! backend, its training loop and the export to the model file the runtime
//! loads. Nothing here is compiled into the runtime binary.

pub mod ablate;
pub mod baselines;
pub mod charts;
pub mod export;
pub mod features;
pub mod cli;
pub mod eval;
pub mod fit;
pub mod metrics;
pub mod model;
pub mod scene_ae;

/// The training backend: burn's ndarray CPU backend.
pub type Backend = burn::backend::NdArray<f32>;
pub type AutodiffBackend = burn::backend::Autodiff<Backend>;
