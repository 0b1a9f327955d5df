//! Deformable (non-rigid) Coherent Point Drift (Myronenko & Song 2010, Fig. 4):
//! `T(Y) = Y + G W` with the Gaussian kernel `G[i, j] = exp(−‖yᵢ − yⱼ‖² / 2β²)`.
//!
//! FMimic uses it for keypoint mapping (paper §III-C, keypoint transfer II): the displacement
//! field `ν` deforms the reference region onto the aligned target region, and
//! [`CpdDeformableResult::displacement_at`] carries keypoint positions along.

use nalgebra::DMatrix;

use super::cpd::{CpdConfig, CpdRegistration, check_and_init, expectation, weighted_row_norms};
use super::error::{GeometryError, GeometryResult};

/// Parameters of [`cpd_deformable`] (pycpd names: `alpha` = λ, `beta` = β).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CpdDeformableConfig {
    pub em: CpdConfig,
    /// Width β of the Gaussian kernel `G`, in the units of the clouds.
    pub beta: f64,
    /// Regularisation weight λ of the motion coherence term.
    pub lambda: f64,
}

impl Default for CpdDeformableConfig {
    fn default() -> Self {
        Self {
            em: CpdConfig::default(),
            beta: 2.0,
            lambda: 2.0,
        }
    }
}

/// A deformable CPD result. The displacement field is `ν(z) = Σₘ exp(−‖z − yₘ‖² / 2β²) Wₘ`.
#[derive(Debug, Clone, PartialEq)]
pub struct CpdDeformableResult {
    pub registration: CpdRegistration,
    /// The kernel coefficients `W` (M×D).
    pub coefficients: DMatrix<f64>,
    /// The source `Y` the kernel is centred on (M×D).
    pub source: DMatrix<f64>,
    pub beta: f64,
}

impl CpdDeformableResult {
    /// `ν(z)` for every row `z` of `points` (same dimension as the source); add it to move points
    /// of the source's space (e.g. keypoint positions) with the registration.
    pub fn displacement_at(&self, points: &DMatrix<f64>) -> GeometryResult<DMatrix<f64>> {
        if points.ncols() != self.source.ncols() {
            return Err(GeometryError::LengthMismatch {
                what: "cpd displacement dimension",
                left: points.ncols(),
                right: self.source.ncols(),
            });
        }
        Ok(gaussian_kernel(points, &self.source, self.beta) * &self.coefficients)
    }
}

/// `K[i, j] = exp(−‖aᵢ − bⱼ‖² / 2β²)`.
fn gaussian_kernel(a: &DMatrix<f64>, b: &DMatrix<f64>, beta: f64) -> DMatrix<f64> {
    let scale = 1.0 / (2.0 * beta * beta);
    let d = a.ncols();
    // Row-major copies so one kernel entry reads two contiguous points.
    let (a_rows, b_rows) = (a.transpose(), b.transpose());
    DMatrix::from_fn(a.nrows(), b.nrows(), |i, j| {
        let (p, q) = (
            &a_rows.as_slice()[i * d..(i + 1) * d],
            &b_rows.as_slice()[j * d..(j + 1) * d],
        );
        let dist_sq: f64 = p.iter().zip(q).map(|(u, v)| (u - v) * (u - v)).sum();
        (-dist_sq * scale).exp()
    })
}

/// Registers source `y` (M×D) onto target `x` (N×D) with deformable CPD.
///
/// Each iteration (Myronenko & Song 2010, Fig. 4): E-step for `P`; M-step solving
/// `(G + λσ² d(P1)⁻¹) W = d(P1)⁻¹ P X − Y` for `W` — here in pycpd's equivalent form
/// `(d(P1) G + λσ² I) W = P X − d(P1) Y`, multiplied through by `d(P1)` so that a source point
/// with no posterior mass (`P1ₘ = 0`) needs no inverse — then `T(Y) = Y + G W` and
/// `σ² = (tr(Xᵀ d(Pᵀ1) X) − 2 tr((P X)ᵀ T) + tr(Tᵀ d(P1) T)) / (N_P D)`. Iterates while
/// `|Δσ²| > tolerance` (as pycpd). The system is solved in a symmetric positive definite form by
/// dense Cholesky, O(M³/3) per iteration.
pub fn cpd_deformable(
    x: &DMatrix<f64>,
    y: &DMatrix<f64>,
    config: &CpdDeformableConfig,
) -> GeometryResult<CpdDeformableResult> {
    let em = &config.em;
    let mut sigma2 = check_and_init(x, y, em)?;
    for (name, value) in [("beta", config.beta), ("lambda", config.lambda)] {
        if !value.is_finite() || value <= 0.0 {
            return Err(GeometryError::InvalidParameter {
                name,
                value,
                expected: "finite, > 0",
            });
        }
    }
    let (m, d) = (y.nrows(), y.ncols());
    let g = gaussian_kernel(y, y, config.beta);
    let x_p_x_rows: Vec<f64> = x.row_iter().map(|r| r.norm_squared()).collect();
    let mut result = CpdDeformableResult {
        registration: CpdRegistration {
            transformed: y.clone(),
            probabilities: DMatrix::zeros(m, x.nrows()),
            sigma2,
            iterations: 0,
        },
        coefficients: DMatrix::zeros(m, d),
        source: y.clone(),
        beta: config.beta,
    };
    let mut diff = f64::INFINITY;
    while result.registration.iterations < em.max_iterations && diff > em.tolerance {
        let e = expectation(x, &result.registration.transformed, sigma2, em.w)?;

        // With S = d(√P1) and W = S Z the system becomes the SPD one
        // (S G S + λσ² I) Z = S⁻¹ (P X − d(P1) Y), solved by Cholesky at half the cost of LU.
        // Row m of S⁻¹ P X is (P X)ₘ / √P1ₘ ≤ √P1ₘ max‖x‖, so it tends to 0 with P1ₘ; a row with
        // P1ₘ = 0 has Wₘ = 0 exactly, as in the unreduced system.
        let s = e.p1.map(f64::sqrt);
        let mut a = DMatrix::from_fn(m, m, |i, j| s[i] * g[(i, j)] * s[j]);
        for i in 0..m {
            a[(i, i)] += config.lambda * sigma2;
        }
        let mut rhs = e.px.clone();
        for (i, mut row) in rhs.row_iter_mut().enumerate() {
            if s[i] > 0.0 {
                row /= s[i];
                row -= y.row(i) * s[i];
            } else {
                row.fill(0.0);
            }
        }
        let mut w = a
            .cholesky()
            .ok_or(GeometryError::Degenerate {
                what: "cpd deformable",
                reason: "M-step system not positive definite",
            })?
            .solve(&rhs);
        for (i, mut row) in w.row_iter_mut().enumerate() {
            row *= s[i];
        }
        let ty = y + &g * &w;

        let x_p_x: f64 = e.pt1.iter().zip(&x_p_x_rows).map(|(p, s)| p * s).sum();
        let y_p_y = weighted_row_norms(&e.p1, &ty);
        let tr_pxy = ty.component_mul(&e.px).sum();
        let sigma2_prev = sigma2;
        sigma2 = (x_p_x - 2.0 * tr_pxy + y_p_y) / (e.np * d as f64);
        if sigma2 <= 0.0 {
            sigma2 = em.tolerance / 10.0;
        }
        diff = (sigma2 - sigma2_prev).abs();

        result.coefficients = w;
        result.registration.transformed = ty;
        result.registration.probabilities = e.p;
        result.registration.sigma2 = sigma2;
        result.registration.iterations += 1;
    }
    Ok(result)
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// A smooth known displacement field: bend and stretch.
    fn deform(p: &[f64]) -> [f64; 3] {
        let (x, y, z) = (p[0], p[1], p[2]);
        [
            x + 0.1 * (1.5 * y).sin(),
            y + 0.08 * x * x,
            z + 0.05 * (x + y),
        ]
    }

    fn source_and_deformed(seed: u64, n: usize) -> (DMatrix<f64>, DMatrix<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let y = DMatrix::from_fn(n, 3, |_, k| {
            rng.random_range(-1.0..1.0) * [1.0, 0.7, 0.3][k]
        });
        let moved: Vec<f64> = y
            .row_iter()
            .flat_map(|r| deform(r.clone_owned().as_slice()))
            .collect();
        (DMatrix::from_row_slice(n, 3, &moved), y)
    }

    #[test]
    fn registers_a_smoothly_deformed_copy() {
        let (x, y) = source_and_deformed(3, 150);
        let config = CpdDeformableConfig {
            em: CpdConfig {
                tolerance: 1e-8,
                max_iterations: 150,
                ..CpdConfig::default()
            },
            beta: 0.8,
            lambda: 0.5,
        };
        let result = cpd_deformable(&x, &y, &config).expect("registration");
        let residual = (&result.registration.transformed - &x)
            .row_iter()
            .map(|r| r.norm())
            .fold(0.0, f64::max);
        let initial = (&y - &x).row_iter().map(|r| r.norm()).fold(0.0, f64::max);
        assert!(
            residual < 0.02 && residual < initial / 5.0,
            "max residual {residual} (initial {initial})"
        );
        // The field carries an off-cloud point (inside the hull) about as far as the truth does.
        let z = DMatrix::from_row_slice(1, 3, &[0.2, -0.1, 0.05]);
        let moved = &z + result.displacement_at(&z).expect("field");
        let truth = deform(&[0.2, -0.1, 0.05]);
        let err = (0..3)
            .map(|k| (moved[(0, k)] - truth[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(err < 0.02, "off-cloud error {err}");
        assert!(result.displacement_at(&DMatrix::zeros(1, 2)).is_err());
    }

    /// Parses the pycpd fixture: `key value` lines, then `NAME rows cols` blocks of rows.
    fn parse_fixture(
        text: &str,
    ) -> (
        std::collections::HashMap<String, f64>,
        std::collections::HashMap<String, DMatrix<f64>>,
    ) {
        let mut scalars = std::collections::HashMap::new();
        let mut matrices = std::collections::HashMap::new();
        let mut lines = text.lines().filter(|l| !l.starts_with('#'));
        while let Some(line) = lines.next() {
            let fields: Vec<&str> = line.split_whitespace().collect();
            match fields.as_slice() {
                [name, value] => {
                    scalars.insert(name.to_string(), value.parse().expect("scalar"));
                }
                [name, rows, cols] => {
                    let (rows, cols): (usize, usize) =
                        (rows.parse().expect("rows"), cols.parse().expect("cols"));
                    let values: Vec<f64> = (0..rows)
                        .flat_map(|_| {
                            lines
                                .next()
                                .expect("row")
                                .split_whitespace()
                                .map(|v| v.parse::<f64>().expect("value"))
                        })
                        .collect();
                    matrices.insert(
                        name.to_string(),
                        DMatrix::from_row_slice(rows, cols, &values),
                    );
                }
                _ => panic!("bad fixture line {line:?}"),
            }
        }
        (scalars, matrices)
    }

    #[test]
    fn agrees_with_pycpd() {
        // Produced by pycpd 2.0.0 DeformableRegistration (infra/bench/reference_cpd.py --fixture)
        // on the small case of examples/cpd_reference.rs, 40 points.
        let (scalars, matrices) = parse_fixture(include_str!("testdata/cpd_deformable_pycpd.txt"));
        let config = CpdDeformableConfig {
            em: CpdConfig {
                w: scalars["w"],
                tolerance: scalars["tolerance"],
                max_iterations: scalars["max_iterations"] as usize,
                initial_sigma2: None,
            },
            beta: scalars["beta"],
            lambda: scalars["lambda"],
        };
        let result = cpd_deformable(&matrices["X"], &matrices["Y"], &config).expect("registration");
        assert_eq!(
            result.registration.iterations,
            scalars["iterations"] as usize
        );
        let max_delta = (&result.registration.transformed - &matrices["TY"])
            .abs()
            .max();
        // The cloud spans ≈ 3 units; the two implementations differ by rounding only.
        assert!(max_delta < 1e-9, "max |ΔTY| = {max_delta:e}");
        assert!((result.registration.sigma2 / scalars["sigma2"] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn identity_registration_stays_put() {
        let (_, y) = source_and_deformed(9, 60);
        let result = cpd_deformable(&y, &y, &CpdDeformableConfig::default()).expect("registration");
        assert!((&result.registration.transformed - &y).abs().max() < 1e-3);
    }

    #[test]
    fn refuses_bad_parameters_and_coincident_points() {
        let (x, y) = source_and_deformed(1, 20);
        for (beta, lambda) in [(0.0, 2.0), (2.0, -1.0), (f64::NAN, 2.0)] {
            let config = CpdDeformableConfig {
                beta,
                lambda,
                ..CpdDeformableConfig::default()
            };
            assert!(matches!(
                cpd_deformable(&x, &y, &config),
                Err(GeometryError::InvalidParameter { .. })
            ));
        }
        let coincident = DMatrix::from_element(4, 3, 1.0);
        assert!(matches!(
            cpd_deformable(&coincident, &y, &CpdDeformableConfig::default()),
            Err(GeometryError::Degenerate { .. })
        ));
    }
}
