//! Constant velocity: the fallback predictor.
//!
//! Used when the model is unavailable or its output fails its checks, so it
//! must be simple, total and allocation free. It continues the last observed
//! step of the walker in a straight line:
//!
//! - velocity `v` in the walking plane (x-z of the first observed pose) from
//!   the last two ticks; the height (y) is held at the last tick's, because a
//!   chest camera's vertical motion is gait bob, not a trend to extrapolate;
//! - step k moves by `v·dt`; the orientation is held at the last one.
//!
//! Why not continue the yaw rate as well (constant turn rate): measured on the
//! ETH/UCY egocentric test sets it made ADE 12–35 % worse than a straight line
//! (zara1 0.380 vs 0.306 m, eth 0.494 vs 0.366, hotel 0.352 vs 0.261, zara2
//! 0.288 vs 0.254) and 44 % worse on the synthetic test set (0.722 vs 0.502):
//! walkers' turns do not persist over 3.5 s, and a chest camera's yaw sways.
//!
//! Output poses are in the input's frame (relative to the first observed pose).

use nalgebra::Vector3;

use super::{MAX_OBS, MAX_PRED, ModelInput, Path, PredictError, Predictor};
use crate::geom;

#[derive(Default)]
pub struct ConstantVelocity;

impl Predictor for ConstantVelocity {
    fn name(&self) -> &'static str {
        "constant-velocity"
    }

    /// On error `out.len` is set to 0, so a stale path is never mistaken for
    /// a fresh one.
    fn predict(&mut self, input: &ModelInput, out: &mut Path) -> Result<(), PredictError> {
        out.len = 0;
        let n = input.t_obs;
        if n < 2 {
            return Err(PredictError::BadInput(
                "constant velocity needs 2 observed ticks",
            ));
        }
        if n > MAX_OBS || input.t_pred > MAX_PRED {
            return Err(PredictError::BadInput("t_obs or t_pred beyond capacity"));
        }
        let dt = input.dt;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(PredictError::BadInput("dt must be positive"));
        }
        let (a, b) = (&input.y[n - 2], &input.y[n - 1]);
        if !a.iter().chain(b).all(|v| v.is_finite()) {
            return Err(PredictError::BadInput("non-finite observed pose"));
        }

        let pa = geom::iso_of7(a);
        let pb = geom::iso_of7(b);
        let d = pb.translation.vector - pa.translation.vector;
        let v = Vector3::new(d.x / dt, 0.0, d.z / dt);
        let mut p = pb.translation.vector;
        for k in 0..input.t_pred {
            p += v * dt;
            let q = pb.rotation.into_inner();
            // One sign for all quaternions, as the window gives them.
            let s = if q.w < 0.0 { -1.0 } else { 1.0 };
            let pose = [p.x, p.y, p.z, s * q.i, s * q.j, s * q.k, s * q.w];
            if !pose.iter().all(|v| v.is_finite()) {
                return Err(PredictError::BadOutput("non-finite predicted pose"));
            }
            out.poses[k] = pose;
        }
        for pose in &mut out.poses[input.t_pred..] {
            *pose = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        }
        out.len = input.t_pred;
        out.toward_goal = false;
        Ok(())
    }
}
