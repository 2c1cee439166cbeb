//! egonav: egocentric trajectory forecasting and guidance cues on a wearable board.
//!
//! One frame's way through the runtime, a folder per stage:
//!
//! ```text
//! source ──frames──▶ frame::validate ──▶ window (2 Hz ticks) ──▶ predict ──path──▶ guide ──cues──▶ output
//! (recording, socket,  (typed errors,      (fixed history,        (CXA engine,       (state machine,    (JSON lines, ...)
//!  serial: frame::codec) degraded flags)     model inputs)          CV fallback)       hysteresis, rates)
//! ```
//!
//! `runtime` runs that flow on two threads joined by bounded channels, with the
//! clock passed in so replays and tests are deterministic. Everything on the
//! per-frame path is fixed capacity and allocated once at start-up.
//!
//! The tooling sits behind cargo features, so the board's build compiles only
//! the runtime: `data` (dataset formats and converters) and `sim` (the crowd
//! world and virtual camera) behind `data`, the trainer (`train`, burn) behind
//! `train`, which enables `data`.

#[cfg(feature = "data")]
pub mod charts;
pub mod check;
pub mod config;
pub mod cpu;
#[cfg(feature = "data")]
pub mod data;
pub mod file;
pub mod forecast;
pub mod frame;
pub mod geom;
pub mod guide;
pub mod io;
pub mod log;
pub mod model;
pub mod output;
pub mod predict;
pub mod runtime;
#[cfg(feature = "data")]
pub mod sim;
#[cfg(feature = "train")]
pub mod train;
#[cfg(feature = "data")]
pub mod truth;
pub mod window;
