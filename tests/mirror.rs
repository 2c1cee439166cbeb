//! Mirror augmentation (`data::mirror`): an involution, consistent with
//! constant velocity (the mirror of a forecast is the forecast of the
//! mirror), pixels about the principal point with left and right swapped,
//! maps reversed, and codes refused.

use egonav::data::mirror::{LEFT_RIGHT, mirrored};
use egonav::data::synth::{GenConfig, generate};
use egonav::data::{SceneSeq, Split, format::Manifest};
use egonav::predict::cv::ConstantVelocity;
use egonav::predict::{ModelInput, Path, Predictor};

fn samples() -> Vec<egonav::data::Sample> {
    let dir = tempfile::tempdir().unwrap();
    generate(&GenConfig { seed: 3, train: 60, test: 10, ..GenConfig::default() }, dir.path(), &mut |_, _, _| {}).unwrap();
    let m = Manifest::load(dir.path()).unwrap();
    let (r, _) = m.open_split(dir.path(), Split::Train).unwrap();
    r.map(|s| s.unwrap()).collect()
}

fn cv(s: &egonav::data::Sample) -> Vec<[f32; 7]> {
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
        assert!(back.poses == s.poses && back.semantics == s.semantics && back.depth == s.depth);
        assert!(back.truth == s.truth, "{}: truth", s.meta.id);
        let px = |t: &egonav::data::Track| -> Vec<f32> {
            t.obs.iter().flatten().flat_map(|o| o.center.iter().chain(&o.bbox).chain(o.keypoints.iter().flatten()).copied().collect::<Vec<_>>()).collect()
        };
        for (a, b) in back.people.iter().zip(&s.people) {
            assert!(px(a).iter().zip(px(b)).all(|(x, y)| (x - y).abs() < 1e-3), "{}: people", s.meta.id);
        }

        // The mirrored walk's forecast is the mirror of the forecast.
        for (a, b) in cv(&m).iter().zip(cv(s)) {
            let want = [-b[0], b[1], b[2], b[3], -b[4], -b[5], b[6]];
            for j in 0..7 {
                assert!((a[j] - want[j]).abs() < 1e-5, "{}: {a:?} vs {want:?}", s.meta.id);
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
                        assert_eq!(om.keypoints[l], [2.0 * cx - os.keypoints[r][0], os.keypoints[r][1]]);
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
    assert!(mirrored(&coded, cx).unwrap_err().contains("cannot be mirrored"));
}
