//! From completed ticks to the model inputs of Section III of the paper.

use nalgebra::Isometry3;

use super::{Code, Shape, Tick};
use crate::frame::{KEYPOINTS, MAX_CODE, MAX_PEOPLE, Person};
use crate::geom;
use crate::predict::{MAX_OBS, ModelInput, Pose7};

const IDENTITY: Pose7 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];

/// Writes the observation of the `shape.t_obs` ticks ending at `last_k` into
/// `input`. The caller guarantees those ticks are in the ring.
pub(super) fn fill(
    input: &mut ModelInput,
    ticks: &[Tick; MAX_OBS],
    last_k: u64,
    shape: &Shape,
    goal: Option<[f32; 2]>,
) {
    let n = shape.t_obs;
    let first_k = last_k - (n as u64 - 1);
    let at = |i: usize| &ticks[((first_k + i as u64) % MAX_OBS as u64) as usize];

    input.t_obs = n;
    input.t_pred = shape.t_pred;
    input.dt = shape.dt;
    input.t0_us = last_k * shape.period_us;
    input.code_dim = shape.code_dim;

    let origin_inv = at(0).pose.inverse();
    input.goal = goal.map(|g| goal_in(&at(0).pose, g));
    for i in 0..MAX_OBS {
        input.y[i] = if i < n {
            relative_pose7(&origin_inv, &at(i).pose)
        } else {
            IDENTITY
        };
    }

    let mut slots = [0u32; MAX_PEOPLE];
    let used = choose_slots(&at(n - 1).ctx.people, &mut slots);
    input.people = used;
    for i in 0..n {
        let people = &at(i).ctx.people;
        input.centers[i].fill(0.0);
        input.boxes[i].fill(0.0);
        input.keypoints[i].fill(0.0);
        for (s, id) in slots[..used].iter().enumerate() {
            // The same track in the same slot at every tick; absent → zeros.
            let Some(p) = people.iter().find(|p| p.track_id == *id) else {
                continue;
            };
            input.centers[i][2 * s..2 * s + 2].copy_from_slice(&p.center);
            input.boxes[i][4 * s..4 * s + 4].copy_from_slice(&p.bbox);
            let kp = &mut input.keypoints[i][2 * KEYPOINTS * s..2 * KEYPOINTS * (s + 1)];
            for (j, k) in p.keypoints.iter().enumerate() {
                // A keypoint the detector did not find carries no position.
                if k.conf > 0.0 {
                    kp[2 * j] = k.x;
                    kp[2 * j + 1] = k.y;
                }
            }
        }
    }
    for i in n..MAX_OBS {
        input.centers[i].fill(0.0);
        input.boxes[i].fill(0.0);
        input.keypoints[i].fill(0.0);
    }

    let dim = shape.code_dim;
    fill_codes(&mut input.semantics, n, dim, |i| &at(i).ctx.semantics);
    fill_codes(&mut input.depth, n, dim, |i| &at(i).ctx.depth);

    input.degraded_ticks = (0..n).filter(|&i| at(i).degraded).count();
}

/// A world goal (x, z) in the frame of the observation's first pose
/// `origin`, walking plane (x, z): the point at the camera's height, so a
/// level camera sees it as a position the poses could reach. The sample
/// builder uses it too, so training goals and the runtime's agree.
pub(crate) fn goal_in(origin: &Isometry3<f64>, g: [f32; 2]) -> [f32; 2] {
    let p = nalgebra::Point3::new(
        f64::from(g[0]),
        origin.translation.vector.y,
        f64::from(g[1]),
    );
    let l = origin.inverse_transform_point(&p);
    [l.x as f32, l.z as f32]
}

/// `origin_inv · pose` as a Pose7 with `w ≥ 0`: q and −q are the same
/// rotation, and one sign keeps the model's inputs on one hemisphere.
fn relative_pose7(origin_inv: &Isometry3<f64>, pose: &Isometry3<f64>) -> Pose7 {
    let rel = (origin_inv * pose).cast::<f32>();
    let mut p = geom::pose7_of(&rel);
    if p[6] < 0.0 {
        for v in &mut p[3..7] {
            *v = -*v;
        }
    }
    p
}

/// Picks the slots from the newest tick's people: nearest first (largest box
/// height, as the paper keeps the nearest people), ties by track id so the
/// order never depends on the tracker's listing order. Returns slots in use.
fn choose_slots(people: &[Person], slots: &mut [u32; MAX_PEOPLE]) -> usize {
    let mut order: [(f32, u32); MAX_PEOPLE] = [(0.0, 0); MAX_PEOPLE];
    let n = people.len().min(MAX_PEOPLE);
    for (o, p) in order.iter_mut().zip(people) {
        let h = p.bbox[3] - p.bbox[1];
        *o = (if h.is_finite() { h } else { f32::MIN }, p.track_id);
    }
    order[..n].sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    for (s, o) in slots.iter_mut().zip(&order[..n]) {
        *s = o.1;
    }
    n
}

/// Some(codes) only when every observed tick has one; otherwise None, since
/// the model's scene stream cannot take a partial sequence.
fn fill_codes<'a>(
    out: &mut Option<[[f32; MAX_CODE]; MAX_OBS]>,
    n: usize,
    dim: usize,
    code: impl Fn(usize) -> &'a Code,
) {
    if dim == 0 || !(0..n).all(|i| code(i).present) {
        *out = None;
        return;
    }
    let rows = out.get_or_insert_with(|| [[0.0; MAX_CODE]; MAX_OBS]);
    for (i, row) in rows.iter_mut().enumerate() {
        if i < n {
            row[..dim].copy_from_slice(&code(i).v[..dim]);
            row[dim..].fill(0.0);
        } else {
            row.fill(0.0);
        }
    }
}
