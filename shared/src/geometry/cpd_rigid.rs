//! Rigid Coherent Point Drift with optional scale (Myronenko & Song 2010, Fig. 2): `T(y) = s R y + t`.

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3,
};

use super::cpd::{CpdConfig, CpdRegistration, check_and_init, expectation, weighted_row_norms};
use super::error::{GeometryError, GeometryResult};

/// Parameters of [`cpd_rigid`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CpdRigidConfig {
    pub em: CpdConfig,
    /// Estimate the scale `s` (pycpd always does); `false` keeps `s = 1`.
    pub estimate_scale: bool,
}

impl Default for CpdRigidConfig {
    fn default() -> Self {
        Self {
            em: CpdConfig::default(),
            estimate_scale: true,
        }
    }
}

/// A rigid CPD result: `x ≈ scale · rotation · y + translation` (column vectors; pycpd's `R` is
/// the transpose of `rotation` because it multiplies row vectors from the right).
#[derive(Debug, Clone, PartialEq)]
pub struct CpdRigidResult {
    pub registration: CpdRegistration,
    /// `R` (D×D, det +1).
    pub rotation: DMatrix<f64>,
    /// `t` (D).
    pub translation: DVector<f64>,
    /// `s`.
    pub scale: f64,
}

impl CpdRigidResult {
    /// `s R y + t` for every row `y` of `points`.
    pub fn transform(&self, points: &DMatrix<f64>) -> DMatrix<f64> {
        let mut moved = points * self.rotation.transpose() * self.scale;
        for mut row in moved.row_iter_mut() {
            row += self.translation.transpose();
        }
        moved
    }

    /// The rigid part as `target_from_source` for 3-D clouds (the scale is not in it); `None`
    /// for another dimension.
    pub fn target_from_source(&self) -> Option<Isometry3<f64>> {
        if self.rotation.shape() != (3, 3) {
            return None;
        }
        let r = Matrix3::from_iterator(self.rotation.iter().copied());
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        let t = Vector3::new(
            self.translation[0],
            self.translation[1],
            self.translation[2],
        );
        Some(Isometry3::from_parts(Translation3::from(t), rotation))
    }
}

/// Registers source `y` (M×D) onto target `x` (N×D) with rigid CPD.
///
/// Each iteration (Myronenko & Song 2010, Fig. 2): E-step for `P`; then
/// `μx = Xᵀ Pᵀ1 / N_P`, `μy = Yᵀ P1 / N_P`, `A = X̂ᵀ Pᵀ Ŷ`, `A = U S Vᵀ`,
/// `R = U diag(1, …, 1, det(U Vᵀ)) Vᵀ`, `s = tr(Aᵀ R) / tr(Ŷᵀ d(P1) Ŷ)`, `t = μx − s R μy`, and
/// `σ² = (tr(X̂ᵀ d(Pᵀ1) X̂) − s tr(Aᵀ R)) / (N_P D)`. Convergence is measured on the negative
/// log-likelihood `Q` (as pycpd), which is evaluated with the σ² of the E-step.
pub fn cpd_rigid(
    x: &DMatrix<f64>,
    y: &DMatrix<f64>,
    config: &CpdRigidConfig,
) -> GeometryResult<CpdRigidResult> {
    let em = &config.em;
    let mut sigma2 = check_and_init(x, y, em)?;
    let d = x.ncols();
    let mut rotation = DMatrix::<f64>::identity(d, d);
    let mut translation = DVector::<f64>::zeros(d);
    let mut scale = 1.0;
    let mut result = CpdRigidResult {
        registration: CpdRegistration {
            transformed: y.clone(),
            probabilities: DMatrix::zeros(y.nrows(), x.nrows()),
            sigma2,
            iterations: 0,
        },
        rotation: rotation.clone(),
        translation: translation.clone(),
        scale,
    };
    let (mut q, mut diff) = (f64::INFINITY, f64::INFINITY);
    while result.registration.iterations < em.max_iterations && diff > em.tolerance {
        let e = expectation(x, &result.registration.transformed, sigma2, em.w)?;
        let mu_x = x.transpose() * &e.pt1 / e.np;
        let mu_y = y.transpose() * &e.p1 / e.np;
        let x_hat = centred(x, &mu_x);
        let y_hat = centred(y, &mu_y);
        // A = X̂ᵀ Pᵀ Ŷ = (P X̂)ᵀ Ŷ, and P X̂ = P X − (P1) μxᵀ.
        let p_x_hat = &e.px - &e.p1 * mu_x.transpose();
        let a = p_x_hat.transpose() * &y_hat;
        let y_p_y = weighted_row_norms(&e.p1, &y_hat);
        let x_p_x = weighted_row_norms(&e.pt1, &x_hat);

        let svd = a.clone().svd(true, true);
        let (u, v_t) = match (svd.u, svd.v_t) {
            (Some(u), Some(v_t)) => (u, v_t),
            _ => {
                return Err(GeometryError::Degenerate {
                    what: "cpd rigid",
                    reason: "SVD of A did not converge",
                });
            }
        };
        let mut c = DVector::from_element(d, 1.0);
        c[d - 1] = (&u * &v_t).determinant();
        rotation = &u * DMatrix::from_diagonal(&c) * &v_t;
        let tr_a_r = (a.transpose() * &rotation).trace();
        if config.estimate_scale {
            if y_p_y <= 0.0 {
                return Err(GeometryError::Degenerate {
                    what: "cpd rigid",
                    reason: "source has no weighted spread",
                });
            }
            scale = tr_a_r / y_p_y;
        }
        translation = &mu_x - &rotation * &mu_y * scale;

        let q_prev = q;
        q = (x_p_x - 2.0 * scale * tr_a_r + scale * scale * y_p_y) / (2.0 * sigma2)
            + d as f64 * e.np / 2.0 * sigma2.ln();
        diff = (q - q_prev).abs();
        sigma2 = if config.estimate_scale {
            (x_p_x - scale * tr_a_r) / (e.np * d as f64)
        } else {
            (x_p_x - 2.0 * tr_a_r + y_p_y) / (e.np * d as f64)
        };
        if sigma2 <= 0.0 {
            sigma2 = em.tolerance / 10.0;
        }

        result.rotation = rotation.clone();
        result.translation = translation.clone();
        result.scale = scale;
        result.registration.transformed = result.transform(y);
        result.registration.probabilities = e.p;
        result.registration.sigma2 = sigma2;
        result.registration.iterations += 1;
    }
    Ok(result)
}

fn centred(m: &DMatrix<f64>, mean: &DVector<f64>) -> DMatrix<f64> {
    let mut out = m.clone();
    for mut row in out.row_iter_mut() {
        row -= mean.transpose();
    }
    out
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::super::cpd::matrix_from_points;
    use super::*;
    use nalgebra::Point3;

    fn random_cloud(seed: u64, n: usize) -> DMatrix<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let pts: Vec<Point3<f64>> = (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-0.6..0.6),
                    rng.random_range(-0.3..0.3),
                )
            })
            .collect();
        matrix_from_points(&pts)
    }

    #[test]
    fn recovers_a_known_similarity_transform() {
        let y = random_cloud(7, 150);
        let truth = Isometry3::new(Vector3::new(0.3, -0.2, 0.5), Vector3::new(0.2, -0.4, 0.5));
        let known = CpdRigidResult {
            registration: CpdRegistration {
                transformed: y.clone(),
                probabilities: DMatrix::zeros(0, 0),
                sigma2: 0.0,
                iterations: 0,
            },
            rotation: DMatrix::from_iterator(
                3,
                3,
                truth.rotation.to_rotation_matrix().matrix().iter().copied(),
            ),
            translation: DVector::from_column_slice(truth.translation.vector.as_slice()),
            scale: 1.7,
        };
        let x = known.transform(&y);
        let config = CpdRigidConfig {
            em: CpdConfig {
                tolerance: 1e-10,
                max_iterations: 200,
                ..CpdConfig::default()
            },
            ..CpdRigidConfig::default()
        };
        let result = cpd_rigid(&x, &y, &config).expect("registration");
        let estimate = result.target_from_source().expect("3-D");
        assert!((estimate.translation.vector - truth.translation.vector).norm() < 1e-6);
        assert!(estimate.rotation.angle_to(&truth.rotation) < 1e-6);
        assert!((result.scale - 1.7).abs() < 1e-6);
        assert!((&result.registration.transformed - &x).abs().max() < 1e-6);
        let correspondence = result.registration.source_to_target();
        assert!(
            correspondence
                .iter()
                .enumerate()
                .all(|(m, n)| *n == Some(m))
        );
    }

    #[test]
    fn recovers_a_rigid_transform_without_scale_in_2d() {
        let y3 = random_cloud(3, 80);
        let y = y3.columns(0, 2).into_owned();
        let (c, s) = (0.6f64.cos(), 0.6f64.sin());
        let r = DMatrix::from_row_slice(2, 2, &[c, -s, s, c]);
        let mut x = &y * r.transpose();
        for mut row in x.row_iter_mut() {
            row += nalgebra::RowDVector::from_row_slice(&[0.4, -0.1]);
        }
        let config = CpdRigidConfig {
            em: CpdConfig {
                tolerance: 1e-10,
                max_iterations: 200,
                ..CpdConfig::default()
            },
            estimate_scale: false,
        };
        let result = cpd_rigid(&x, &y, &config).expect("registration");
        assert_eq!(result.scale, 1.0);
        assert!((&result.rotation - &r).abs().max() < 1e-6);
        assert!(
            (result.translation[0] - 0.4).abs() < 1e-6
                && (result.translation[1] + 0.1).abs() < 1e-6
        );
        assert!(result.target_from_source().is_none());
    }

    #[test]
    fn tolerates_outliers_with_w() {
        let y = random_cloud(11, 120);
        let truth = Isometry3::new(Vector3::new(0.05, 0.02, -0.03), Vector3::new(0.0, 0.0, 0.3));
        let mut x_rows: Vec<Point3<f64>> = y
            .row_iter()
            .map(|r| truth * Point3::new(r[0], r[1], r[2]))
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        x_rows.extend((0..30).map(|_| {
            Point3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
            )
        }));
        let x = matrix_from_points(&x_rows);
        let config = CpdRigidConfig {
            em: CpdConfig {
                w: 0.2,
                tolerance: 1e-9,
                max_iterations: 300,
                ..CpdConfig::default()
            },
            estimate_scale: false,
        };
        let estimate = cpd_rigid(&x, &y, &config)
            .expect("registration")
            .target_from_source()
            .expect("3-D");
        assert!((estimate.translation.vector - truth.translation.vector).norm() < 5e-3);
        assert!(estimate.rotation.angle_to(&truth.rotation) < 5e-3);
    }

    #[test]
    fn refuses_coincident_source() {
        let x = random_cloud(1, 10);
        let y = DMatrix::from_element(5, 3, 0.25);
        assert!(matches!(
            cpd_rigid(&x, &y, &CpdRigidConfig::default()),
            Err(GeometryError::Degenerate { .. })
        ));
    }
}
