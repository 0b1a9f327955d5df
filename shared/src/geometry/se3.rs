//! SE(3) helpers on `Isometry3<f64>`: input checks, log/exp maps, interpolation, distances and
//! weighted pose averaging.
//!
//! Twists are `Vector6` ordered `[ρ; φ]` (translational part first, then the rotation vector),
//! the convention of Barfoot, "State Estimation for Robotics" (2017), §7.1.9, so that
//! `exp(log(T)) = T`. Poses are named by the caller (`world_from_gripper`).

use nalgebra::{
    Isometry3, Matrix3, Matrix4, Translation3, UnitQuaternion, Vector3, Vector4, Vector6,
};

use super::error::{GeometryError, GeometryResult};

/// Largest deviation of `|q|` from 1 that [`check_pose`] accepts.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-6;

/// Below this rotation angle (radians) the closed forms switch to their Taylor series.
const SMALL_ANGLE_RAD: f64 = 1e-6;

/// Refuses a pose with a non-finite entry or a rotation quaternion that is not normalised.
pub fn check_pose(pose: &Isometry3<f64>, what: &'static str) -> GeometryResult<()> {
    check_pose_at(pose, what, 0)
}

/// [`check_pose`] over a slice; the error names the first bad index. Refuses an empty slice.
pub fn check_poses(poses: &[Isometry3<f64>], what: &'static str) -> GeometryResult<()> {
    if poses.is_empty() {
        return Err(GeometryError::EmptyInput { what });
    }
    poses
        .iter()
        .enumerate()
        .try_for_each(|(index, pose)| check_pose_at(pose, what, index))
}

fn check_pose_at(pose: &Isometry3<f64>, what: &'static str, index: usize) -> GeometryResult<()> {
    let q = pose.rotation.quaternion();
    let finite = pose
        .translation
        .vector
        .iter()
        .chain(q.coords.iter())
        .all(|v| v.is_finite());
    if !finite {
        return Err(GeometryError::NonFinite { what, index });
    }
    if (q.norm() - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(GeometryError::Degenerate {
            what,
            reason: "rotation quaternion is not normalised",
        });
    }
    Ok(())
}

/// Skew-symmetric matrix `φ^` with `φ^ v = φ × v`.
fn hat(phi: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -phi.z, phi.y, phi.z, 0.0, -phi.x, -phi.y, phi.x, 0.0)
}

/// Left Jacobian of SO(3), `J(φ) = I + (1 − cos θ)/θ² φ^ + (θ − sin θ)/θ³ φ^²` (Barfoot eq. 7.77a).
fn left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta = phi.norm();
    let w = hat(phi);
    let (a, b) = if theta < SMALL_ANGLE_RAD {
        (
            0.5 - theta * theta / 24.0,
            1.0 / 6.0 - theta * theta / 120.0,
        )
    } else {
        let t2 = theta * theta;
        (
            (1.0 - theta.cos()) / t2,
            (theta - theta.sin()) / (t2 * theta),
        )
    };
    Matrix3::identity() + w * a + w * w * b
}

/// Inverse left Jacobian, `J⁻¹(φ) = I − ½ φ^ + (1/θ² − cot(θ/2)/(2θ)) φ^²` (Barfoot eq. 7.77b).
///
/// The `cot(θ/2)` form stays finite up to θ = π, where the usual `(1 + cos θ)/(2θ sin θ)` is 0/0.
fn left_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta = phi.norm();
    let w = hat(phi);
    let c = if theta < SMALL_ANGLE_RAD {
        1.0 / 12.0 + theta * theta / 720.0
    } else {
        1.0 / (theta * theta) - 1.0 / ((theta / 2.0).tan() * 2.0 * theta)
    };
    Matrix3::identity() - w * 0.5 + w * w * c
}

/// The exponential map se(3) → SE(3) of the twist `[ρ; φ]`: `R = exp(φ^)`, `t = J(φ) ρ`.
pub fn exp_se3(twist: &Vector6<f64>) -> Isometry3<f64> {
    let rho = twist.fixed_rows::<3>(0).into_owned();
    let phi = twist.fixed_rows::<3>(3).into_owned();
    let rotation = UnitQuaternion::from_scaled_axis(phi);
    Isometry3::from_parts(Translation3::from(left_jacobian(&phi) * rho), rotation)
}

/// The logarithm map SE(3) → se(3), the twist `[ρ; φ]` with `|φ| ≤ π`; `exp_se3(log_se3(T)) = T`.
pub fn log_se3(pose: &Isometry3<f64>) -> Vector6<f64> {
    let phi = pose.rotation.scaled_axis();
    let rho = left_jacobian_inverse(&phi) * pose.translation.vector;
    Vector6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
}

/// Spherical linear interpolation on the shortest arc, `q_a exp(s log(q_a⁻¹ q_b))`.
///
/// Unlike `UnitQuaternion::slerp` this never panics: at exactly π apart the arc is the one
/// `scaled_axis` picks.
pub fn slerp(q_a: &UnitQuaternion<f64>, q_b: &UnitQuaternion<f64>, s: f64) -> UnitQuaternion<f64> {
    let a_from_b = q_a.inverse() * q_b;
    q_a * UnitQuaternion::from_scaled_axis(a_from_b.scaled_axis() * s)
}

/// Decoupled interpolation: slerp of the rotation, lerp of the translation; `s = 0` gives `a`,
/// `s = 1` gives `b`.
pub fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    let translation = a.translation.vector.lerp(&b.translation.vector, s);
    Isometry3::from_parts(
        Translation3::from(translation),
        slerp(&a.rotation, &b.rotation, s),
    )
}

/// Screw-motion interpolation `a exp(s log(a⁻¹ b))`: a constant twist in the body frame of `a`,
/// so the frame origin moves on a helix rather than a straight line.
pub fn interpolate_screw(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    a * exp_se3(&(log_se3(&(a.inverse() * b)) * s))
}

/// Euclidean distance between the two frame origins (metres).
pub fn translation_distance(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}

/// Angle (radians, in [0, π]) of the relative rotation `a⁻¹ b`.
pub fn rotation_angle(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    a.rotation.angle_to(&b.rotation)
}

/// Weighted mean pose: Markley's quaternion average for the rotation (the eigenvector of the
/// largest eigenvalue of `M = Σ wᵢ qᵢ qᵢᵀ`, Markley et al. 2007, "Averaging Quaternions", eq. 13),
/// which is sign-invariant and minimises the weighted chordal distance; weighted arithmetic mean
/// for the translation.
///
/// `weights = None` weighs all poses equally. Refuses empty or non-finite input, negative or
/// non-finite weights, a zero total weight, and rotations whose mean is not unique (two top
/// eigenvalues equal, e.g. two rotations π apart with equal weight).
pub fn average_poses(
    poses: &[Isometry3<f64>],
    weights: Option<&[f64]>,
) -> GeometryResult<Isometry3<f64>> {
    const WHAT: &str = "pose average";
    check_poses(poses, WHAT)?;
    if let Some(ws) = weights {
        if ws.len() != poses.len() {
            return Err(GeometryError::LengthMismatch {
                what: WHAT,
                left: poses.len(),
                right: ws.len(),
            });
        }
        if let Some(index) = ws.iter().position(|w| !w.is_finite()) {
            return Err(GeometryError::NonFinite { what: WHAT, index });
        }
        if let Some(&w) = ws.iter().find(|w| **w < 0.0) {
            return Err(GeometryError::InvalidParameter {
                name: "weight",
                value: w,
                expected: "≥ 0",
            });
        }
    }
    let weight = |i: usize| weights.map_or(1.0, |ws| ws[i]);
    let total: f64 = (0..poses.len()).map(weight).sum();
    if total <= 0.0 {
        return Err(GeometryError::InvalidParameter {
            name: "total weight",
            value: total,
            expected: "> 0",
        });
    }

    let mut m = Matrix4::zeros();
    let mut translation = Vector3::zeros();
    for (i, pose) in poses.iter().enumerate() {
        let q: Vector4<f64> = pose.rotation.quaternion().coords;
        m += q * q.transpose() * (weight(i) / total);
        translation += pose.translation.vector * (weight(i) / total);
    }
    let eigen = m.symmetric_eigen();
    let mut order: Vec<usize> = (0..4).collect();
    order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
    let (top, second) = (eigen.eigenvalues[order[0]], eigen.eigenvalues[order[1]]);
    // M has trace 1; a gap this small means the maximiser is a whole subspace, not a rotation.
    if top - second < 1e-9 {
        return Err(GeometryError::Degenerate {
            what: WHAT,
            reason: "the mean rotation is not unique",
        });
    }
    let q = eigen.eigenvectors.column(order[0]).into_owned();
    let rotation = UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(q));
    Ok(Isometry3::from_parts(
        Translation3::from(translation),
        rotation,
    ))
}

/// `p` as a parry3d pose (single precision, the collision queries' own), its rotation
/// renormalised after the cast.
pub fn to_parry(p: &Isometry3<f64>) -> parry3d::math::Pose {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    parry3d::math::Pose::from_parts(
        parry3d::math::Vec3::new(t.x as f32, t.y as f32, t.z as f32),
        parry3d::math::Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use approx::assert_relative_eq;
    use proptest::prelude::*;

    use super::*;

    fn pose(t: [f64; 3], rv: [f64; 3]) -> Isometry3<f64> {
        Isometry3::new(Vector3::from(t), Vector3::from(rv))
    }

    fn assert_pose_eq(a: &Isometry3<f64>, b: &Isometry3<f64>, eps: f64) {
        assert!(translation_distance(a, b) < eps, "translation {a} vs {b}");
        assert!(rotation_angle(a, b) < eps, "rotation {a} vs {b}");
    }

    #[test]
    fn exp_of_pure_rotation_about_z_is_known() {
        let t = exp_se3(&Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, PI / 2.0));
        assert_relative_eq!(t.translation.vector, Vector3::zeros(), epsilon = 1e-12);
        assert_relative_eq!(t.rotation * Vector3::x(), Vector3::y(), epsilon = 1e-12);
    }

    #[test]
    fn exp_of_screw_is_known() {
        // Unit angular rate about z with linear rate ρ = (1, 0, 0) for θ = π: the origin follows
        // the circle of radius 1 centred at (0, 1, 0), ending at (0, 2, 0).
        let t = exp_se3(&Vector6::new(PI, 0.0, 0.0, 0.0, 0.0, PI));
        assert_relative_eq!(
            t.translation.vector,
            Vector3::new(0.0, 2.0, 0.0),
            epsilon = 1e-12
        );
    }

    #[test]
    fn log_at_pi_is_finite() {
        let t = pose([0.3, -0.2, 0.5], [PI, 0.0, 0.0]);
        let xi = log_se3(&t);
        assert!(xi.iter().all(|v| v.is_finite()));
        assert_pose_eq(&exp_se3(&xi), &t, 1e-9);
    }

    #[test]
    fn screw_interpolation_follows_the_helix() {
        let a = Isometry3::identity();
        let b = exp_se3(&Vector6::new(PI, 0.0, 0.0, 0.0, 0.0, PI));
        let mid = interpolate_screw(&a, &b, 0.5);
        // Half way round the circle of radius 1 about (0, 1, 0): (1, 1, 0), rotated by π/2.
        assert_relative_eq!(
            mid.translation.vector,
            Vector3::new(1.0, 1.0, 0.0),
            epsilon = 1e-12
        );
        assert_relative_eq!(mid.rotation.angle(), PI / 2.0, epsilon = 1e-12);
        // The decoupled interpolation goes straight instead.
        let straight = interpolate(&a, &b, 0.5);
        assert_relative_eq!(
            straight.translation.vector,
            Vector3::new(0.0, 1.0, 0.0),
            epsilon = 1e-12
        );
    }

    #[test]
    fn slerp_takes_the_short_arc_for_negated_quaternions() {
        let q_a = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.2));
        let q_b = UnitQuaternion::new_unchecked(
            -UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.6)).into_inner(),
        );
        let mid = slerp(&q_a, &q_b, 0.5);
        assert_relative_eq!(
            mid.angle_to(&UnitQuaternion::from_scaled_axis(Vector3::new(
                0.0, 0.0, 0.4
            ))),
            0.0,
            epsilon = 1e-12
        );
    }

    #[test]
    fn distances_are_known() {
        let a = pose([1.0, 2.0, 3.0], [0.0, 0.0, 0.1]);
        let b = pose([1.0, 2.0, 5.0], [0.0, 0.0, -0.2]);
        assert_relative_eq!(translation_distance(&a, &b), 2.0, epsilon = 1e-12);
        assert_relative_eq!(rotation_angle(&a, &b), 0.3, epsilon = 1e-12);
    }

    #[test]
    fn average_of_symmetric_poses_is_the_middle() {
        let poses = [
            pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.3]),
            pose([2.0, 0.0, 0.0], [0.0, 0.0, -0.3]),
        ];
        let mean = average_poses(&poses, None).expect("mean");
        assert_pose_eq(&mean, &pose([1.0, 0.0, 0.0], [0.0, 0.0, 0.0]), 1e-12);
        // Weights 3 : 1 pull the mean towards the first pose. About one axis, qqᵀ holds the double
        // half-angle, so the chordal mean angle is atan2(Σ wᵢ sin θᵢ, Σ wᵢ cos θᵢ).
        let mean = average_poses(&poses, Some(&[3.0, 1.0])).expect("weighted mean");
        let expected = (0.75 * 0.3f64.sin() - 0.25 * 0.3f64.sin()).atan2(0.3f64.cos());
        assert_relative_eq!(mean.rotation.angle(), expected, epsilon = 1e-9);
        assert_relative_eq!(mean.translation.vector.x, 0.5, epsilon = 1e-12);
    }

    #[test]
    fn average_ignores_quaternion_sign() {
        let a = pose([0.0; 3], [0.1, 0.2, 0.3]);
        let mut b = a;
        b.rotation = UnitQuaternion::new_unchecked(-b.rotation.into_inner());
        let mean = average_poses(&[a, b], None).expect("mean");
        assert_pose_eq(&mean, &a, 1e-12);
    }

    #[test]
    fn refuses_bad_input() {
        let good = pose([0.0; 3], [0.0; 3]);
        let mut nan = good;
        nan.translation.vector.y = f64::NAN;
        assert!(matches!(
            check_pose(&nan, "t"),
            Err(GeometryError::NonFinite { .. })
        ));
        assert!(matches!(
            check_poses(&[good, nan], "t"),
            Err(GeometryError::NonFinite { index: 1, .. })
        ));
        let mut unnormalised = good;
        unnormalised.rotation =
            UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(2.0, 0.0, 0.0, 0.0));
        assert!(matches!(
            check_pose(&unnormalised, "t"),
            Err(GeometryError::Degenerate { .. })
        ));
        assert!(matches!(
            average_poses(&[], None),
            Err(GeometryError::EmptyInput { .. })
        ));
        assert!(matches!(
            average_poses(&[good], Some(&[1.0, 2.0])),
            Err(GeometryError::LengthMismatch { .. })
        ));
        assert!(matches!(
            average_poses(&[good], Some(&[-1.0])),
            Err(GeometryError::InvalidParameter { .. })
        ));
        assert!(matches!(
            average_poses(&[good], Some(&[0.0])),
            Err(GeometryError::InvalidParameter { .. })
        ));
        assert!(matches!(
            average_poses(&[good], Some(&[f64::NAN])),
            Err(GeometryError::NonFinite { .. })
        ));
        let opposite = [pose([0.0; 3], [0.0; 3]), pose([0.0; 3], [PI, 0.0, 0.0])];
        assert!(matches!(
            average_poses(&opposite, None),
            Err(GeometryError::Degenerate { .. })
        ));
    }

    fn arb_pose(max_angle: f64) -> impl Strategy<Value = Isometry3<f64>> {
        (
            prop::array::uniform3(-2.0..2.0f64),
            prop::array::uniform3(-1.0..1.0f64),
            0.0..max_angle,
        )
            .prop_map(|(t, axis, angle)| {
                let axis = Vector3::from(axis);
                let rv = if axis.norm() < 1e-3 {
                    Vector3::zeros()
                } else {
                    axis.normalize() * angle
                };
                pose(t, rv.into())
            })
    }

    proptest! {
        #[test]
        fn exp_of_log_is_identity(t in arb_pose(PI - 1e-6)) {
            assert_pose_eq(&exp_se3(&log_se3(&t)), &t, 1e-9);
        }

        #[test]
        fn log_of_exp_is_identity(t in arb_pose(PI - 1e-3)) {
            let xi = log_se3(&t);
            let back = log_se3(&exp_se3(&xi));
            prop_assert!((back - xi).norm() < 1e-9);
        }

        #[test]
        fn interpolations_hit_their_endpoints(a in arb_pose(3.0), b in arb_pose(3.0)) {
            for f in [interpolate, interpolate_screw] {
                assert_pose_eq(&f(&a, &b, 0.0), &a, 1e-9);
                assert_pose_eq(&f(&a, &b, 1.0), &b, 1e-9);
            }
        }

        #[test]
        fn slerp_moves_at_constant_angular_rate(a in arb_pose(3.0), b in arb_pose(3.0), s in 0.0..1.0f64) {
            let mid = interpolate(&a, &b, s);
            let total = rotation_angle(&a, &b);
            prop_assert!((rotation_angle(&a, &mid) - s * total).abs() < 1e-9);
            prop_assert!((rotation_angle(&mid, &b) - (1.0 - s) * total).abs() < 1e-9);
        }

        #[test]
        fn average_of_copies_is_the_pose(a in arb_pose(3.0), n in 1usize..5) {
            let mean = average_poses(&vec![a; n], None).expect("mean");
            assert_pose_eq(&mean, &a, 1e-9);
        }
    }
}
