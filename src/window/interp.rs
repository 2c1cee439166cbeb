//! Pose interpolation between the two frames bracketing a tick.
//!
//! Done in f64: at 30 Hz consecutive orientations differ by a few
//! milliradians, where an f32 `acos` inside slerp loses most of its digits.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use crate::frame::WearerPose;
use crate::geom;

/// The frame's camera-to-world pose, or None when it cannot be trusted as a
/// number (non-finite, or a quaternion too short to normalise).
pub(crate) fn finite_pose(p: &WearerPose) -> Option<Isometry3<f64>> {
    let finite = p
        .position
        .iter()
        .chain(&p.orientation)
        .all(|v| v.is_finite());
    let n2: f32 = p.orientation.iter().map(|v| v * v).sum();
    if !(finite && n2 > 1e-12 && n2.is_finite()) {
        return None;
    }
    let iso = geom::iso_of(p).cast::<f64>();
    // Renormalise after widening, so later slerps see an exact unit quaternion.
    let q = UnitQuaternion::new_normalize(iso.rotation.into_inner());
    Some(Isometry3::from_parts(iso.translation, q))
}

/// The pose a fraction `alpha` ∈ [0, 1] of the way from `a` to `b`: linear in
/// position, slerp in orientation along the shorter arc.
pub(crate) fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, alpha: f64) -> Isometry3<f64> {
    let alpha = if alpha.is_finite() {
        alpha.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let pa = a.translation.vector;
    let pb = b.translation.vector;
    let p = pa + (pb - pa) * alpha;
    Isometry3::from_parts(
        Translation3::from(p),
        slerp(&a.rotation, &b.rotation, alpha),
    )
}

fn slerp(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>, alpha: f64) -> UnitQuaternion<f64> {
    // q and −q are one rotation; without aligning the signs the interpolation
    // would take the long way round (nalgebra aligns too, but the sign is
    // ours to own, not an implementation detail to rely on).
    let qa = a.as_ref();
    let qb = if qa.coords.dot(&b.as_ref().coords) < 0.0 {
        -*b.as_ref()
    } else {
        *b.as_ref()
    };
    let qb = UnitQuaternion::new_unchecked(qb);
    // After alignment the half-angle is at most π/2, so try_slerp only gives
    // up when both are (numerically) the same: then a normalised lerp is exact.
    a.try_slerp(&qb, alpha, 1e-12).unwrap_or_else(|| {
        let c: Quaternion<f64> = qa * (1.0 - alpha) + qb.as_ref() * alpha;
        UnitQuaternion::new_normalize(c)
    })
}
