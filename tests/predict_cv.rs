//! The constant-velocity fallback against hand-computed and analytic paths.

use egonav::geom;
use egonav::predict::cv::ConstantVelocity;
use egonav::predict::{ModelInput, Path, Pose7, PredictError, Predictor};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

const DT: f32 = 0.5;

fn input_of(poses: &[Pose7], t_pred: usize) -> ModelInput {
    let mut m = ModelInput::zeroed(poses.len(), t_pred, DT);
    m.y[..poses.len()].copy_from_slice(poses);
    m
}

fn predict(m: &ModelInput) -> Result<Path, PredictError> {
    let mut out = Path::default();
    ConstantVelocity.predict(m, &mut out).map(|()| out)
}

fn pose(p: [f32; 3], yaw: f32) -> Pose7 {
    let q = geom::yaw_rotation(yaw);
    [p[0], p[1], p[2], q.i, q.j, q.k, q.w]
}

fn assert_close(a: f32, b: f32, tol: f32, what: &str) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tol {tol})");
}

#[test]
fn straight_walk_extrapolates_linearly() {
    // 1.2 m/s forward: 0.6 m per 0.5 s tick.
    let m = input_of(
        &[
            pose([0.0, 0.0, 0.0], 0.0),
            pose([0.0, 0.0, 0.6], 0.0),
            pose([0.0, 0.0, 1.2], 0.0),
        ],
        7,
    );
    let out = predict(&m).unwrap();
    assert_eq!(out.len, 7);
    let expected_z = [1.8, 2.4, 3.0, 3.6, 4.2, 4.8, 5.4];
    for (p, z) in out.poses().iter().zip(expected_z) {
        assert_close(p[0], 0.0, 1e-6, "x");
        assert_close(p[1], 0.0, 1e-6, "y");
        assert_close(p[2], z, 1e-5, "z");
        assert_eq!(&p[3..], &[0.0, 0.0, 0.0, 1.0]);
    }
}

#[test]
fn diagonal_walk_holds_height_and_heading() {
    // Heading 45° right, 0.3 m along x and z per tick; the height bobs and is
    // held at the last tick's value (-0.01), not extrapolated.
    let yaw = core::f32::consts::FRAC_PI_4;
    let m = input_of(
        &[pose([0.0, 0.02, 0.0], yaw), pose([0.3, -0.01, 0.3], yaw)],
        4,
    );
    let out = predict(&m).unwrap();
    assert_eq!(out.len, 4);
    for (k, p) in out.poses().iter().enumerate() {
        let s = 0.3 * (k + 2) as f32;
        assert_close(p[0], s, 1e-5, "x");
        assert_close(p[1], -0.01, 1e-6, "y");
        assert_close(p[2], s, 1e-5, "z");
        let q = geom::iso_of7(p).rotation;
        assert_close(geom::yaw_of(&q), yaw, 1e-6, "yaw");
    }
}

#[test]
fn standing_still_stays_put() {
    let still = pose([0.4, -0.1, 0.7], 0.3);
    let m = input_of(&[still, still, still], 7);
    let out = predict(&m).unwrap();
    assert_eq!(out.len, 7);
    for p in out.poses() {
        for (a, b) in p.iter().zip(&still) {
            assert_close(*a, *b, 1e-6, "pose");
        }
    }
}

/// A walker on a circle of radius `r` at speed `v`, starting at the origin
/// heading +z; positive `v / r` turns right (towards +x, centre at (r, 0, 0)).
fn on_circle(r: f32, omega: f32, t: f32) -> Isometry3<f32> {
    let th = omega * t;
    let p = if omega > 0.0 {
        Vector3::new(r - r * th.cos(), 0.0, r * th.sin())
    } else {
        Vector3::new(-r + r * th.cos(), 0.0, -r * th.sin())
    };
    Isometry3::from_parts(Translation3::from(p), geom::yaw_rotation(th))
}

/// On a turn the fallback does not continue the turn (see `predict::cv`): it
/// goes straight on with the last step's velocity and holds the orientation.
fn check_turn_not_continued(r: f32, omega: f32) {
    let obs: Vec<Pose7> = (0..3)
        .map(|i| geom::pose7_of(&on_circle(r, omega, i as f32 * DT)))
        .collect();
    let out = predict(&input_of(&obs, 7)).unwrap();
    let (a, b) = (geom::iso_of7(&obs[1]), geom::iso_of7(&obs[2]));
    let step = b.translation.vector - a.translation.vector;
    for (k, p) in out.poses().iter().enumerate() {
        let got = geom::iso_of7(p);
        let want = b.translation.vector + step * (k + 1) as f32;
        let err = (got.translation.vector - want).norm();
        assert!(err < 1e-4, "step {k}: {err} m off the straight line");
        assert!(
            got.rotation.angle_to(&b.rotation) < 1e-5,
            "step {k}: orientation not held"
        );
    }
    // And that straight line does leave the circle: the turn really is dropped.
    let last = geom::iso_of7(&out.poses[6]).translation.vector;
    let dist_to_centre = (last - Vector3::new(r * omega.signum(), 0.0, 0.0)).norm();
    assert!(
        dist_to_centre > r + 0.5,
        "still on the circle ({dist_to_centre} vs {r})"
    );
}

#[test]
fn a_right_turn_is_not_continued() {
    // 1.2 m/s on a 4 m radius: 0.3 rad/s.
    check_turn_not_continued(4.0, 0.3);
}

#[test]
fn a_left_turn_is_not_continued() {
    check_turn_not_continued(2.5, -0.48);
}

#[test]
fn relative_input_from_a_moved_start_works() {
    // A straight walk from a rotated and translated world pose. The window
    // hands over T0⁻¹ Ti; mapped back with T0 the prediction must match the
    // world truth.
    let world = Isometry3::from_parts(
        Translation3::new(3.0, 0.1, -2.0),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 1.0),
    );
    let at = |t: f32| {
        world
            * Isometry3::from_parts(
                Translation3::new(0.2 * t, 0.0, 1.3 * t),
                geom::yaw_rotation(0.15),
            )
    };
    let t0 = at(2.0);
    let obs: Vec<Pose7> = (0..3)
        .map(|i| geom::pose7_of(&(t0.inverse() * at(2.0 + i as f32 * DT))))
        .collect();
    assert!(obs[0][..3].iter().all(|v| v.abs() < 1e-6));
    let out = predict(&input_of(&obs, 7)).unwrap();
    for (k, p) in out.poses().iter().enumerate() {
        let got = t0 * geom::iso_of7(p);
        let truth = at(2.0 + (k + 3) as f32 * DT);
        let err = (got.translation.vector - truth.translation.vector).norm();
        assert!(err < 1e-4, "step {k}: {err} m");
        assert!(got.rotation.angle_to(&truth.rotation) < 1e-4);
        assert!(p[6] >= 0.0, "w >= 0 convention");
    }
}

#[test]
fn orientation_is_held_with_w_non_negative_across_pi() {
    // The last tick faces just right of −π; the prediction keeps that heading
    // (as the w ≥ 0 quaternion), whatever the previous tick's heading was.
    let a = pose([0.0, 0.0, 0.0], 3.1);
    let b = pose([0.0, 0.0, -0.6], -3.1);
    let out = predict(&input_of(&[a, b], 2)).unwrap();
    for p in out.poses() {
        assert!(p[6] >= 0.0);
        let q = geom::iso_of7(p).rotation;
        assert!(q.angle_to(&geom::iso_of7(&b).rotation) < 1e-5);
    }
}

#[test]
fn errors() {
    let one = input_of(&[pose([0.0; 3], 0.0)], 7);
    let mut out = Path {
        len: 3,
        ..Path::default()
    };
    assert!(matches!(
        ConstantVelocity.predict(&one, &mut out),
        Err(PredictError::BadInput(_))
    ));
    assert_eq!(out.len, 0, "no stale path on error");

    let nan = input_of(&[pose([0.0; 3], 0.0), pose([f32::NAN, 0.0, 0.0], 0.0)], 7);
    assert!(matches!(predict(&nan), Err(PredictError::BadInput(_))));

    // Finite inputs whose velocity overflows f32.
    let huge = input_of(
        &[pose([-3e38, 0.0, 0.0], 0.0), pose([3e38, 0.0, 0.0], 0.0)],
        7,
    );
    assert!(matches!(predict(&huge), Err(PredictError::BadOutput(_))));

    let mut bad_dt = input_of(&[pose([0.0; 3], 0.0), pose([0.0, 0.0, 0.6], 0.0)], 7);
    bad_dt.dt = 0.0;
    assert!(matches!(predict(&bad_dt), Err(PredictError::BadInput(_))));
}

#[test]
fn name_and_zero_length_path() {
    assert_eq!(ConstantVelocity.name(), "constant-velocity");
    let m = input_of(&[pose([0.0; 3], 0.0), pose([0.0, 0.0, 0.6], 0.0)], 0);
    assert_eq!(predict(&m).unwrap().len, 0);
}
