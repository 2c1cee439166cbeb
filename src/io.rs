//! The model's inputs and outputs: the window's `ModelInput`, the predicted
//! `Path`, and the dimensions they are built from. At the bottom of the
//! imports (only `frame` below it), so the window, the predictors, the model
//! file's architecture and the outputs all read one definition without
//! importing each other.

use crate::frame::{KEYPOINTS, MAX_CODE, MAX_PEOPLE};

/// Most observed ticks a window can hold (the paper uses 3).
pub const MAX_OBS: usize = 8;
/// Most predicted ticks a path can hold (the paper uses 7).
pub(crate) const MAX_PRED: usize = 16;
/// Per-tick feature widths, as the paper defines them (5 people, zero padded).
pub(crate) const C_DIM: usize = 2 * MAX_PEOPLE;
pub(crate) const B_DIM: usize = 4 * MAX_PEOPLE;
pub(crate) const P_DIM: usize = 2 * KEYPOINTS * MAX_PEOPLE;
/// Width of the goal token G: unit direction (x, z) from the observed pose
/// to the goal, the distance clipped to `GOAL_RANGE_M`, and 1 (0 for the
/// whole row when there is no goal).
pub(crate) const G_DIM: usize = 4;
/// Goals further than this read as this far (direction is what matters there).
pub(crate) const GOAL_RANGE_M: f32 = 20.0;

/// The goal token of one observed tick: where the goal lies from the pose
/// `p` (both in the window's frame, walking plane x, z). The window and the
/// trainer's samples both build it here, so the model sees one definition.
pub fn goal_row(p: &Pose7, goal: Option<[f32; 2]>) -> [f32; G_DIM] {
    let Some(g) = goal else {
        return [0.0; G_DIM];
    };
    let (dx, dz) = (g[0] - p[0], g[1] - p[2]);
    let d = dx.hypot(dz);
    if !d.is_finite() {
        return [0.0; G_DIM];
    }
    let (ux, uz) = if d > 1e-3 {
        (dx / d, dz / d)
    } else {
        (0.0, 0.0)
    };
    [ux, uz, d.min(GOAL_RANGE_M), 1.0]
}

/// A pose as the model sees it: `[px, py, pz, qx, qy, qz, qw]`, relative to
/// the first observed pose (camera axes: x right, y down, z forward).
pub type Pose7 = [f32; 7];

/// The model inputs of one prediction, built by the window at a 2 Hz tick.
#[derive(Clone, Debug)]
pub struct ModelInput {
    /// Observed ticks in use (`t_obs` of the config), ≤ `MAX_OBS`.
    pub t_obs: usize,
    /// Ticks to predict (`t_pred` of the config), ≤ `MAX_PRED`.
    pub t_pred: usize,
    /// Seconds between ticks (0.5 at 2 Hz).
    pub dt: f32,
    /// Time of the newest observed tick (t0), on the frame clock.
    pub t0_us: u64,
    /// Wearer poses Y relative to the first observed pose.
    pub y: [Pose7; MAX_OBS],
    /// Nearby people per tick, slot n = the same track across ticks, zero padded.
    pub centers: [[f32; C_DIM]; MAX_OBS],
    pub boxes: [[f32; B_DIM]; MAX_OBS],
    pub keypoints: [[f32; P_DIM]; MAX_OBS],
    /// Number of people slots in use (0 = no people seen).
    pub people: usize,
    /// Scene codes per tick, when every observed tick had one (`code_dim` floats used).
    pub semantics: Option<[[f32; MAX_CODE]; MAX_OBS]>,
    pub depth: Option<[[f32; MAX_CODE]; MAX_OBS]>,
    pub code_dim: usize,
    /// Observed ticks built from degraded frames (tracker relocalising/lost, jumps, clipped keypoints).
    pub degraded_ticks: usize,
    /// The navigation app's goal in the window's frame (walking plane x, z),
    /// if it has one: the goal-aware model's G stream (`goal_row`).
    pub goal: Option<[f32; 2]>,
}

impl ModelInput {
    pub fn zeroed(t_obs: usize, t_pred: usize, dt: f32) -> Self {
        ModelInput {
            t_obs,
            t_pred,
            dt,
            t0_us: 0,
            y: [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]; MAX_OBS],
            centers: [[0.0; C_DIM]; MAX_OBS],
            boxes: [[0.0; B_DIM]; MAX_OBS],
            keypoints: [[0.0; P_DIM]; MAX_OBS],
            people: 0,
            semantics: None,
            depth: None,
            code_dim: 0,
            degraded_ticks: 0,
            goal: None,
        }
    }

    /// The observed poses in use.
    pub fn observed(&self) -> &[Pose7] {
        &self.y[..self.t_obs]
    }
}

/// A predicted future: `len` poses at ticks t0 + dt, t0 + 2 dt, ... in the same
/// frame as the inputs (relative to the first observed pose).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Path {
    pub len: usize,
    pub poses: [Pose7; MAX_PRED],
    /// Made by a model that read the input's goal: the path a sighted walker
    /// would take towards it, which the planner may take as a candidate.
    pub toward_goal: bool,
}

impl Default for Path {
    fn default() -> Self {
        Path {
            len: 0,
            poses: [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]; MAX_PRED],
            toward_goal: false,
        }
    }
}

impl Path {
    pub fn poses(&self) -> &[Pose7] {
        &self.poses[..self.len]
    }
}
