//! SE(3) exponential and logarithm with their Jacobians, tangent ordered `[ω; v]` (rotation
//! first, as GTSAM's `Pose3`), right perturbation `T ← T · Exp(δ)`. Formulas: Barfoot, "State
//! Estimation for Robotics" (2017), eqs. 7.83–7.86 (Q) and 7.95 (SE(3) Jacobians), written for
//! the `[ω; v]` order: J_l(ξ) = [[J_l(φ), 0], [Q(φ, ρ), J_l(φ)]] and J_r(ξ) = J_l(−ξ).

use nalgebra::{Isometry3, Matrix3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};

/// A tangent vector `[ω; v]`.
pub type Tangent = Vector6<f64>;

fn hat(w: &Vector3<f64>) -> Matrix3<f64> {
    w.cross_matrix()
}

/// Below this angle (rad) the series forms of the coefficients are used.
const SMALL_ANGLE: f64 = 1e-4;

/// SO(3) left Jacobian J_l(φ) (Barfoot eq. 7.77): maps ρ to the translation of Exp.
fn so3_left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta = phi.norm();
    let (a, b) = if theta < SMALL_ANGLE {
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
    let k = hat(phi);
    Matrix3::identity() + k * a + k * k * b
}

/// Inverse of the SO(3) left Jacobian.
fn so3_left_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta = phi.norm();
    let c = if theta < SMALL_ANGLE {
        1.0 / 12.0 + theta * theta / 720.0
    } else {
        1.0 / (theta * theta) - (1.0 + theta.cos()) / (2.0 * theta * theta.sin())
    };
    let k = hat(phi);
    Matrix3::identity() - k * 0.5 + k * k * c
}

/// Inverse of the SO(3) right Jacobian: `Log(Exp(φ) · Exp(δ)) ≈ φ + J_r⁻¹(φ) δ`.
pub fn so3_right_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
    so3_left_jacobian_inverse(&(-phi))
}

/// Barfoot's Q(φ, ρ) (eq. 7.86): the off-diagonal block of the SE(3) left Jacobian.
fn q_block(phi: &Vector3<f64>, rho: &Vector3<f64>) -> Matrix3<f64> {
    let theta = phi.norm();
    let (a, b, c) = if theta < SMALL_ANGLE {
        let t2 = theta * theta;
        (1.0 / 6.0 - t2 / 120.0, 1.0 / 24.0 - t2 / 720.0, 1.0 / 120.0)
    } else {
        let (s, co) = theta.sin_cos();
        let t2 = theta * theta;
        (
            (theta - s) / (t2 * theta),
            (t2 + 2.0 * co - 2.0) / (2.0 * t2 * t2),
            (2.0 * theta - 3.0 * s + theta * co) / (2.0 * t2 * t2 * theta),
        )
    };
    let p = hat(phi);
    let r = hat(rho);
    let prp = p * r * p;
    r * 0.5
        + (p * r + r * p + prp) * a
        + (p * p * r + r * p * p - prp * 3.0) * b
        + (prp * p + p * prp) * c
}

/// Exp: tangent → pose.
pub fn exp(xi: &Tangent) -> Isometry3<f64> {
    let phi = xi.fixed_rows::<3>(0).into_owned();
    let rho = xi.fixed_rows::<3>(3).into_owned();
    Isometry3::from_parts(
        Translation3::from(so3_left_jacobian(&phi) * rho),
        UnitQuaternion::from_scaled_axis(phi),
    )
}

/// Log: pose → tangent (rotation angle in [0, π]).
pub fn log(pose: &Isometry3<f64>) -> Tangent {
    let phi = pose.rotation.scaled_axis();
    let rho = so3_left_jacobian_inverse(&phi) * pose.translation.vector;
    let mut xi = Tangent::zeros();
    xi.fixed_rows_mut::<3>(0).copy_from(&phi);
    xi.fixed_rows_mut::<3>(3).copy_from(&rho);
    xi
}

/// Adjoint of a pose: `T · Exp(δ) · T⁻¹ = Exp(Ad_T δ)`.
pub fn adjoint(pose: &Isometry3<f64>) -> Matrix6<f64> {
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let t = hat(&pose.translation.vector);
    let mut ad = Matrix6::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    ad.fixed_view_mut::<3, 3>(3, 0).copy_from(&(t * r));
    ad
}

/// Inverse of the right Jacobian: `Log(Exp(ξ) · Exp(δ)) ≈ ξ + J_r⁻¹(ξ) δ`.
pub fn right_jacobian_inverse(xi: &Tangent) -> Matrix6<f64> {
    // J_r(ξ) = J_l(−ξ) = [[A, 0], [Q(−φ, −ρ), A]] with A = J_l(−φ).
    let phi = -xi.fixed_rows::<3>(0).into_owned();
    let rho = -xi.fixed_rows::<3>(3).into_owned();
    let a_inv = so3_left_jacobian_inverse(&phi);
    let q = q_block(&phi, &rho);
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&a_inv);
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(&a_inv);
    out.fixed_view_mut::<3, 3>(3, 0)
        .copy_from(&(-(a_inv * q * a_inv)));
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn samples() -> Vec<Tangent> {
        vec![
            Tangent::new(0.3, -0.5, 1.2, 0.1, 0.2, -0.3),
            Tangent::new(1e-6, 2e-6, -1e-6, 0.4, -0.1, 0.2),
            Tangent::new(0.0, 0.0, 0.0, 0.1, 0.0, 0.0),
            Tangent::new(2.9, 0.1, -0.2, -0.5, 0.3, 0.05),
            Tangent::new(5e-5, 0.0, 0.0, 0.2, 0.3, 0.4),
        ]
    }

    #[test]
    fn log_inverts_exp() {
        for xi in samples() {
            let back = log(&exp(&xi));
            assert!((back - xi).norm() < 1e-12, "{xi} → {back}");
        }
    }

    #[test]
    fn adjoint_moves_a_perturbation_across_a_pose() {
        let t = exp(&samples()[0]);
        let d = Tangent::new(0.01, -0.02, 0.03, 0.05, 0.01, -0.02);
        let lhs = t * exp(&d) * t.inverse();
        let rhs = exp(&(adjoint(&t) * d));
        assert!((log(&(lhs.inverse() * rhs))).norm() < 1e-12);
    }

    #[test]
    fn so3_right_jacobian_inverse_matches_finite_differences() {
        let h = 1e-6;
        for xi in samples() {
            let phi = xi.fixed_rows::<3>(0).into_owned();
            let base = UnitQuaternion::from_scaled_axis(phi);
            let mut numeric = Matrix3::zeros();
            for k in 0..3 {
                let mut d = Vector3::zeros();
                d[k] = h;
                let plus = (base * UnitQuaternion::from_scaled_axis(d)).scaled_axis();
                let minus = (base * UnitQuaternion::from_scaled_axis(-d)).scaled_axis();
                numeric.set_column(k, &((plus - minus) / (2.0 * h)));
            }
            let analytic = so3_right_jacobian_inverse(&phi);
            assert!((numeric - analytic).abs().max() < 1e-6, "{phi}");
        }
    }

    /// Central differences of Log(Exp(ξ) · Exp(δ)) against the analytic J_r⁻¹.
    #[test]
    fn right_jacobian_inverse_matches_finite_differences() {
        let h = 1e-6;
        for xi in samples() {
            let base = exp(&xi);
            let mut numeric = Matrix6::zeros();
            for k in 0..6 {
                let mut d = Tangent::zeros();
                d[k] = h;
                let plus = log(&(base * exp(&d)));
                let minus = log(&(base * exp(&(-d))));
                numeric.set_column(k, &((plus - minus) / (2.0 * h)));
            }
            let analytic = right_jacobian_inverse(&xi);
            assert!(
                (numeric - analytic).abs().max() < 1e-6,
                "{xi}: {numeric} vs {analytic}"
            );
        }
    }
}
