//! Left-right mirror augmentation: the sample a walker would give in the
//! mirror image of the same place. People walk as readily left as right, so
//! the mirror of a training sample is as plausible as the sample, and it
//! doubles a small training set (ETH/UCY: five scenes) without new data.
//!
//! The reflection is x → −x in the camera axes (x right, y down, z forward):
//! positions negate x; a rotation R becomes M R M (M = diag(−1, 1, 1)), i.e.
//! quaternion (x, y, z, w) → (x, −y, −z, w), so yaw and roll turn the other
//! way and pitch stays; pixels mirror about the principal point, u → 2 cx − u,
//! with the left and right body keypoints swapped; maps reverse each row;
//! ground truth negates x and headings. Precomputed scene codes cannot be
//! mirrored (the encoder is not equivariant), so a sample with codes is refused.

use super::{Observation, Sample, SceneSeq};
use crate::frame::SceneMap;

/// The 26-keypoint layout's left/right pairs (Halpe 26: eyes, ears,
/// shoulders, elbows, wrists, hips, knees, ankles, big toes, small toes, heels).
pub const LEFT_RIGHT: [(usize, usize); 11] = [
    (1, 2),
    (3, 4),
    (5, 6),
    (7, 8),
    (9, 10),
    (11, 12),
    (13, 14),
    (15, 16),
    (20, 21),
    (22, 23),
    (24, 25),
];

/// The mirror image of `s` for a camera whose principal point is at `cx`
/// pixels; its id gets the suffix `/mirror`.
pub fn mirrored(s: &Sample, cx: f32) -> Result<Sample, String> {
    let mut m = s.clone();
    for seq in [&mut m.semantics, &mut m.depth] {
        match seq {
            SceneSeq::Absent => {}
            SceneSeq::Maps(maps) => maps.iter_mut().for_each(mirror_map),
            SceneSeq::Codes(_) => {
                return Err(format!(
                    "sample {}: scene codes cannot be mirrored (mirror the maps before encoding)",
                    s.meta.id
                ));
            }
        }
    }
    m.poses.iter_mut().for_each(mirror_pose);
    for t in &mut m.people {
        for o in t.obs.iter_mut().flatten() {
            mirror_person(o, cx);
        }
    }
    if let Some(t) = &mut m.truth {
        for w in &mut t.wearer {
            w[0] = -w[0];
            w[2] = -w[2];
        }
        for p in &mut t.people {
            for xz in p.xz.iter_mut().flatten() {
                xz[0] = -xz[0];
            }
        }
        for w in &mut t.walls {
            w[0] = -w[0];
            w[2] = -w[2];
        }
        for o in &mut t.obstacles {
            o[0] = -o[0];
        }
    }
    m.meta.id = format!("{}/mirror", s.meta.id);
    Ok(m)
}

/// A pose `[x, y, z, qx, qy, qz, qw]` in the mirror: x, qy and qz negate.
pub(crate) fn mirror_pose(p: &mut [f32; 7]) {
    for i in [0, 4, 5] {
        p[i] = -p[i];
    }
}

fn mirror_person(o: &mut Observation, cx: f32) {
    let u = |x: f32| 2.0 * cx - x;
    o.center[0] = u(o.center[0]);
    let [x0, y0, x1, y1] = o.bbox;
    o.bbox = [u(x1), y0, u(x0), y1];
    for k in &mut o.keypoints {
        // [0, 0] is "not found" and stays so.
        if *k != [0.0, 0.0] {
            k[0] = u(k[0]);
        }
    }
    for (l, r) in LEFT_RIGHT {
        o.keypoints.swap(l, r);
    }
}

fn mirror_map(m: &mut SceneMap) {
    let w = m.width as usize;
    if w > 0 {
        m.cells.chunks_mut(w).for_each(|row| row.reverse());
    }
}

/// Appends the mirror image of every sample (see [`mirrored`]).
pub(crate) fn add_mirrors(samples: &mut Vec<Sample>, cx: f32) -> Result<(), String> {
    let m = samples
        .iter()
        .map(|s| mirrored(s, cx))
        .collect::<Result<Vec<_>, _>>()?;
    samples.extend(m);
    Ok(())
}
