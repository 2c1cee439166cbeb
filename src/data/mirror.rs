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
pub(crate) const LEFT_RIGHT: [(usize, usize); 11] = [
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
pub(crate) fn mirrored(s: &Sample, cx: f32) -> Result<Sample, String> {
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
    for g in [&mut m.goal, &mut m.later].into_iter().flatten() {
        g[0] = -g[0];
    }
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

#[cfg(test)]
pub(crate) mod tests {
    //! Mirror augmentation: an involution, consistent with constant velocity (the
    //! mirror of a forecast is the forecast of the mirror), pixels about the
    //! principal point with left and right swapped, maps reversed, and codes
    //! refused (moved from tests/mirror.rs).

    use super::{LEFT_RIGHT, mirrored};
    use crate::data::synth::{GenConfig, generate};
    use crate::data::{SceneSeq, Split, format::Manifest};
    use crate::predict::cv::ConstantVelocity;
    use crate::predict::{ModelInput, Path, Predictor};

    /// Training samples of a small synthetic set (also for `train::eval`'s tests).
    pub(crate) fn samples() -> Vec<crate::data::Sample> {
        let dir = tempfile::tempdir().unwrap();
        generate(
            &GenConfig {
                seed: 3,
                train: 60,
                test: 10,
                ..GenConfig::default()
            },
            dir.path(),
            &mut |_, _, _| {},
        )
        .unwrap();
        let m = Manifest::load(dir.path()).unwrap();
        let (r, _) = m.open_split(dir.path(), Split::Train).unwrap();
        r.map(|s| s.unwrap()).collect()
    }

    /// Constant velocity's forecast of a sample.
    pub(crate) fn cv(s: &crate::data::Sample) -> Vec<[f32; 7]> {
        let mut m = ModelInput::zeroed(s.t_obs(), s.t_pred(), s.dt);
        for t in 0..s.t_obs() {
            m.y[t] = s.observed()[t];
        }
        let mut out = Path::default();
        ConstantVelocity.predict(&m, &mut out).unwrap();
        out.poses().to_vec()
    }

    #[test]
    fn mirror_is_an_involution_and_commutes_with_constant_velocity() {
        let cx = 240.0;
        let all = samples();
        assert!(all.len() >= 60);
        let mut people_seen = 0;
        for s in &all {
            let m = mirrored(s, cx).unwrap();
            // Mirroring twice: exact but for pixel rounding (2cx − (2cx − u)).
            let back = mirrored(&m, cx).unwrap();
            assert_eq!(back.meta.id, format!("{}/mirror/mirror", s.meta.id));
            assert!(
                back.poses == s.poses && back.semantics == s.semantics && back.depth == s.depth
            );
            assert!(back.truth == s.truth, "{}: truth", s.meta.id);
            assert!(back.goal == s.goal && back.later == s.later);
            assert!(s.goal.is_some() && m.goal.map(|g| -g[0]) == s.goal.map(|g| g[0]));
            let px = |t: &crate::data::Track| -> Vec<f32> {
                t.obs
                    .iter()
                    .flatten()
                    .flat_map(|o| {
                        o.center
                            .iter()
                            .chain(&o.bbox)
                            .chain(o.keypoints.iter().flatten())
                            .copied()
                            .collect::<Vec<_>>()
                    })
                    .collect()
            };
            for (a, b) in back.people.iter().zip(&s.people) {
                assert!(
                    px(a).iter().zip(px(b)).all(|(x, y)| (x - y).abs() < 1e-3),
                    "{}: people",
                    s.meta.id
                );
            }

            // The mirrored walk's forecast is the mirror of the forecast.
            for (a, b) in cv(&m).iter().zip(cv(s)) {
                let want = [-b[0], b[1], b[2], b[3], -b[4], -b[5], b[6]];
                for j in 0..7 {
                    assert!(
                        (a[j] - want[j]).abs() < 1e-5,
                        "{}: {a:?} vs {want:?}",
                        s.meta.id
                    );
                }
            }
            for (tm, ts) in m.people.iter().zip(&s.people) {
                for (om, os) in tm.obs.iter().zip(&ts.obs) {
                    let (Some(om), Some(os)) = (om, os) else {
                        assert_eq!(om.is_some(), os.is_some());
                        continue;
                    };
                    people_seen += 1;
                    assert_eq!(om.center[0], 2.0 * cx - os.center[0]);
                    assert!(om.bbox[0] <= om.bbox[2] && om.bbox[0] == 2.0 * cx - os.bbox[2]);
                    for (l, r) in LEFT_RIGHT {
                        if os.keypoints[r] != [0.0, 0.0] {
                            assert_eq!(
                                om.keypoints[l],
                                [2.0 * cx - os.keypoints[r][0], os.keypoints[r][1]]
                            );
                        }
                    }
                }
            }
            if let (SceneSeq::Maps(a), SceneSeq::Maps(b)) = (&m.semantics, &s.semantics) {
                let w = b[0].width as usize;
                assert_eq!(a[0].cells[w - 1], b[0].cells[0]);
                assert_eq!(a[0].cells[w], b[0].cells[2 * w - 1]);
            } else {
                panic!("synthetic samples carry maps");
            }
        }
        assert!(people_seen > 50, "{people_seen} people observed");

        let mut coded = all[0].clone();
        coded.semantics = SceneSeq::Codes(vec![vec![0.0; 4]; 3]);
        assert!(
            mirrored(&coded, cx)
                .unwrap_err()
                .contains("cannot be mirrored")
        );
    }
}
