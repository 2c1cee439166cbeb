//! Pose conventions in one place. Camera axes (ORB-SLAM / OpenCV): x right,
//! y down, z forward; the walking plane is x-z. Bearings and yaws are positive
//! to the wearer's right. It imports only `frame` and `io` and holds no stage's
//! logic.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::frame::WearerPose;
use crate::io::Pose7;

/// Camera-to-world transform of a frame's pose (quaternion normalised).
pub(crate) fn iso_of(p: &WearerPose) -> Isometry3<f32> {
    let [x, y, z] = p.position;
    let [qx, qy, qz, qw] = p.orientation;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz)),
    )
}

/// The model's 7-vector `[px, py, pz, qx, qy, qz, qw]` of a transform.
pub fn pose7_of(iso: &Isometry3<f32>) -> Pose7 {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    [t.x, t.y, t.z, q.i, q.j, q.k, q.w]
}

/// The transform of a model 7-vector (quaternion normalised).
pub fn iso_of7(p: &Pose7) -> Isometry3<f32> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(p[6], p[3], p[4], p[5])),
    )
}

/// Heading of a rotation in the walking plane: the angle of its forward (z)
/// axis from the reference z axis, radians, positive to the right (towards +x).
pub fn yaw_of(q: &UnitQuaternion<f32>) -> f32 {
    let f = q * Vector3::z();
    f.x.atan2(f.z)
}

/// Rotation by `yaw` radians about the vertical (camera y, pointing down), so
/// that a positive yaw turns the forward axis towards +x (right).
pub fn yaw_rotation(yaw: f32) -> UnitQuaternion<f32> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw)
}

/// Bearing of a point (x right, z forward) in the wearer's frame, radians,
/// positive to the right, in (-π, π].
pub(crate) fn bearing(x: f32, z: f32) -> f32 {
    x.atan2(z)
}

/// Wrap an angle to (-π, π].
pub(crate) fn wrap_pi(a: f32) -> f32 {
    let mut a = a % core::f32::consts::TAU;
    if a > core::f32::consts::PI {
        a -= core::f32::consts::TAU;
    } else if a <= -core::f32::consts::PI {
        a += core::f32::consts::TAU;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_rotation_turns_forward_to_the_right() {
        let q = yaw_rotation(0.5);
        assert!((yaw_of(&q) - 0.5).abs() < 1e-6);
        let f = q * Vector3::z();
        assert!(
            f.x > 0.0,
            "positive yaw must point forward towards +x (right), got {f:?}"
        );
    }

    #[test]
    fn wrap_pi_stays_in_range() {
        for a in [-10.0f32, -3.2, 0.0, 3.2, 7.0, 100.0] {
            let w = wrap_pi(a);
            assert!(w > -core::f32::consts::PI - 1e-6 && w <= core::f32::consts::PI + 1e-6);
            assert!(
                ((w - a) / core::f32::consts::TAU).fract().abs() < 1e-4
                    || ((w - a) / core::f32::consts::TAU).fract().abs() > 1.0 - 1e-4
            );
        }
    }
}
