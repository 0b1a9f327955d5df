//! Coherent Point Drift (Myronenko & Song 2010, "Point Set Registration: Coherent Point Drift",
//! TPAMI): what the rigid and the deformable variants share — parameters, input checks, σ²
//! initialisation, and the E-step.
//!
//! Conventions follow pycpd 2.0.0 so results compare one to one: `X` (N×D, rows are points) is
//! the fixed target, `Y` (M×D) the moving source, `P` is M×N with `P[m, n]` the posterior that
//! source point `m` generated target point `n`; `w = 0`, tolerance 1e-3 and 100 iterations by
//! default. The tolerance is absolute (on σ² for the deformable variant, on the objective for
//! the rigid one), so it depends on the units of the clouds: scale it for clouds in metres.

use nalgebra::{DMatrix, DVector, Point3};
#[cfg(feature = "parallel")]
use rayon::prelude::*;

use super::error::{GeometryError, GeometryResult};

/// The EM parameters both CPD variants share.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CpdConfig {
    /// Weight `w` of the uniform outlier component, in [0, 1).
    pub w: f64,
    /// Stop when the change of the convergence measure falls to or below this (absolute).
    pub tolerance: f64,
    /// At most this many EM iterations (≥ 1).
    pub max_iterations: usize,
    /// Initial σ²; `None` uses `Σₘₙ ‖xₙ − yₘ‖² / (D M N)` (Myronenko & Song 2010, Fig. 2).
    pub initial_sigma2: Option<f64>,
}

impl Default for CpdConfig {
    fn default() -> Self {
        Self {
            w: 0.0,
            tolerance: 1e-3,
            max_iterations: 100,
            initial_sigma2: None,
        }
    }
}

/// What every CPD registration returns.
#[derive(Debug, Clone, PartialEq)]
pub struct CpdRegistration {
    /// `T(Y)`, the moved source (M×D).
    pub transformed: DMatrix<f64>,
    /// `P` of the last E-step (M×N).
    pub probabilities: DMatrix<f64>,
    /// σ² after the last M-step.
    pub sigma2: f64,
    /// EM iterations run.
    pub iterations: usize,
}

impl CpdRegistration {
    /// For each source point, the target point of largest posterior `argmaxₙ P[m, n]`; `None` when
    /// the row is all zero (the point explains no target point).
    pub fn source_to_target(&self) -> Vec<Option<usize>> {
        self.probabilities
            .row_iter()
            .map(|row| {
                let (n, p) =
                    row.iter().enumerate().fold(
                        (0, 0.0),
                        |best, (n, &p)| if p > best.1 { (n, p) } else { best },
                    );
                (p > 0.0).then_some(n)
            })
            .collect()
    }
}

/// Rows of a matrix (N×3) from points.
pub fn matrix_from_points(points: &[Point3<f64>]) -> DMatrix<f64> {
    DMatrix::from_fn(points.len(), 3, |i, k| points[i][k])
}

/// Points from the rows of an N×3 matrix; refuses another column count.
pub fn points_from_matrix(m: &DMatrix<f64>) -> GeometryResult<Vec<Point3<f64>>> {
    if m.ncols() != 3 {
        return Err(GeometryError::LengthMismatch {
            what: "points from matrix columns",
            left: m.ncols(),
            right: 3,
        });
    }
    Ok(m.row_iter()
        .map(|r| Point3::new(r[0], r[1], r[2]))
        .collect())
}

fn check_cloud(m: &DMatrix<f64>, what: &'static str) -> GeometryResult<()> {
    if m.nrows() == 0 || m.ncols() == 0 {
        return Err(GeometryError::EmptyInput { what });
    }
    if let Some(index) = m.row_iter().position(|r| !r.iter().all(|v| v.is_finite())) {
        return Err(GeometryError::NonFinite { what, index });
    }
    let first = m.row(0);
    if m.row_iter().all(|r| r == first) {
        return Err(GeometryError::Degenerate {
            what,
            reason: "all points coincide",
        });
    }
    Ok(())
}

/// Checks the clouds and the EM parameters; returns the initial σ².
pub(super) fn check_and_init(
    x: &DMatrix<f64>,
    y: &DMatrix<f64>,
    config: &CpdConfig,
) -> GeometryResult<f64> {
    check_cloud(x, "cpd target X")?;
    check_cloud(y, "cpd source Y")?;
    if x.ncols() != y.ncols() {
        return Err(GeometryError::LengthMismatch {
            what: "cpd dimension",
            left: x.ncols(),
            right: y.ncols(),
        });
    }
    if !(0.0..1.0).contains(&config.w) {
        return Err(GeometryError::InvalidParameter {
            name: "w",
            value: config.w,
            expected: "in [0, 1)",
        });
    }
    if !config.tolerance.is_finite() || config.tolerance < 0.0 {
        return Err(GeometryError::InvalidParameter {
            name: "tolerance",
            value: config.tolerance,
            expected: "finite, ≥ 0",
        });
    }
    if config.max_iterations == 0 {
        return Err(GeometryError::InvalidParameter {
            name: "max_iterations",
            value: 0.0,
            expected: "≥ 1",
        });
    }
    let sigma2 = match config.initial_sigma2 {
        Some(s) => s,
        None => initial_sigma2(x, y),
    };
    if !sigma2.is_finite() || sigma2 <= 0.0 {
        return Err(GeometryError::InvalidParameter {
            name: "initial_sigma2",
            value: sigma2,
            expected: "finite, > 0",
        });
    }
    Ok(sigma2)
}

/// `Σₘₙ ‖xₙ − yₘ‖² / (D M N)`, via `M Σ‖x‖² + N Σ‖y‖² − 2 (Σx)·(Σy)` in O((M + N) D).
fn initial_sigma2(x: &DMatrix<f64>, y: &DMatrix<f64>) -> f64 {
    let (n, m, d) = (x.nrows() as f64, y.nrows() as f64, x.ncols() as f64);
    let sum_x = x.row_sum();
    let sum_y = y.row_sum();
    let total = m * x.norm_squared() + n * y.norm_squared() - 2.0 * sum_x.dot(&sum_y);
    total / (d * m * n)
}

/// Posteriors of one E-step and the sums the M-steps need.
pub(super) struct Expectation {
    /// `P` (M×N).
    pub p: DMatrix<f64>,
    /// `P 1` (M).
    pub p1: DVector<f64>,
    /// `Pᵀ 1` (N).
    pub pt1: DVector<f64>,
    /// `P X` (M×D).
    pub px: DMatrix<f64>,
    /// `N_P = 1ᵀ P 1`.
    pub np: f64,
}

/// E-step (Myronenko & Song 2010, Fig. 2/Fig. 4, eq. 7):
/// `P[m, n] = exp(−‖xₙ − T(yₘ)‖² / 2σ²) / (Σₖ exp(−‖xₙ − T(yₖ)‖² / 2σ²) + c)` with
/// `c = (2πσ²)^{D/2} w/(1 − w) M/N`. As pycpd, a column whose kernel sum underflows to 0 is
/// divided by machine epsilon (plus `c`) instead.
pub(super) fn expectation(
    x: &DMatrix<f64>,
    ty: &DMatrix<f64>,
    sigma2: f64,
    w: f64,
) -> GeometryResult<Expectation> {
    let (n, m, d) = (x.nrows(), ty.nrows(), x.ncols());
    let c = (2.0 * std::f64::consts::PI * sigma2).powf(d as f64 / 2.0) * w / (1.0 - w) * m as f64
        / n as f64;
    // Row-major copies: the inner loop walks one point's D coordinates.
    let ty_rows: Vec<f64> = ty.transpose().as_slice().to_vec();
    let x_rows: Vec<f64> = x.transpose().as_slice().to_vec();
    let inv_two_sigma2 = 1.0 / (2.0 * sigma2);
    let column = |(col, out): (usize, &mut [f64])| {
        let xn = &x_rows[col * d..(col + 1) * d];
        let mut den = 0.0;
        for (row, p) in out.iter_mut().enumerate() {
            let ym = &ty_rows[row * d..(row + 1) * d];
            let dist_sq: f64 = xn.iter().zip(ym).map(|(a, b)| (a - b) * (a - b)).sum();
            *p = (-dist_sq * inv_two_sigma2).exp();
            den += *p;
        }
        if den == 0.0 {
            den = f64::EPSILON;
        }
        den += c;
        out.iter_mut().for_each(|p| *p /= den);
    };
    let mut values = vec![0.0; m * n];
    #[cfg(feature = "parallel")]
    values.par_chunks_mut(m).enumerate().for_each(column);
    #[cfg(not(feature = "parallel"))]
    values.chunks_mut(m).enumerate().for_each(column);

    let p = DMatrix::from_vec(m, n, values);
    let p1 = p.column_sum();
    let pt1 = p.row_sum().transpose();
    let np = p1.sum();
    if np.is_nan() || np <= 0.0 {
        return Err(GeometryError::Degenerate {
            what: "cpd E-step",
            reason: "no posterior mass (σ² underflow)",
        });
    }
    let px = &p * x;
    Ok(Expectation { p, p1, pt1, px, np })
}

/// `Σᵢ wᵢ ‖rowᵢ(m)‖²`.
pub(super) fn weighted_row_norms(weights: &DVector<f64>, m: &DMatrix<f64>) -> f64 {
    m.row_iter()
        .zip(weights.iter())
        .map(|(r, w)| w * r.norm_squared())
        .sum()
}

#[cfg(test)]
mod tests {
    use approx::assert_relative_eq;

    use super::*;

    #[test]
    fn initial_sigma2_matches_the_pairwise_sum() {
        let x = DMatrix::from_row_slice(3, 2, &[0.0, 0.0, 1.0, 0.0, 0.0, 2.0]);
        let y = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, -1.0, 0.5]);
        let mut brute = 0.0;
        for xn in x.row_iter() {
            for ym in y.row_iter() {
                brute += (xn - ym).norm_squared();
            }
        }
        assert_relative_eq!(
            initial_sigma2(&x, &y),
            brute / (2.0 * 3.0 * 2.0),
            epsilon = 1e-12
        );
    }

    #[test]
    fn posteriors_are_normalised_per_target_point() {
        let x = DMatrix::from_row_slice(3, 2, &[0.0, 0.0, 1.0, 0.0, 0.0, 2.0]);
        let y = DMatrix::from_row_slice(2, 2, &[0.1, 0.0, 0.0, 1.9]);
        let e = expectation(&x, &y, 0.5, 0.0).expect("E-step");
        for s in e.pt1.iter() {
            assert_relative_eq!(*s, 1.0, epsilon = 1e-12);
        }
        assert_relative_eq!(e.np, 3.0, epsilon = 1e-12);
        // With outliers, columns sum to less than 1.
        let e = expectation(&x, &y, 0.5, 0.3).expect("E-step");
        assert!(e.pt1.iter().all(|s| *s < 1.0));
    }

    #[test]
    fn refuses_bad_clouds_and_parameters() {
        let ok = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 1.0, 0.0]);
        let config = CpdConfig::default();
        let coincident = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        assert!(matches!(
            check_and_init(&coincident, &ok, &config),
            Err(GeometryError::Degenerate { .. })
        ));
        assert!(matches!(
            check_and_init(&ok, &coincident, &config),
            Err(GeometryError::Degenerate { .. })
        ));
        let empty = DMatrix::<f64>::zeros(0, 2);
        assert!(matches!(
            check_and_init(&empty, &ok, &config),
            Err(GeometryError::EmptyInput { .. })
        ));
        let nan = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, f64::NAN, 0.0]);
        assert!(matches!(
            check_and_init(&ok, &nan, &config),
            Err(GeometryError::NonFinite { index: 1, .. })
        ));
        let three = DMatrix::from_row_slice(2, 3, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
        assert!(matches!(
            check_and_init(&ok, &three, &config),
            Err(GeometryError::LengthMismatch { .. })
        ));
        for bad in [
            CpdConfig { w: 1.0, ..config },
            CpdConfig {
                tolerance: f64::NAN,
                ..config
            },
            CpdConfig {
                max_iterations: 0,
                ..config
            },
            CpdConfig {
                initial_sigma2: Some(0.0),
                ..config
            },
        ] {
            assert!(matches!(
                check_and_init(&ok, &ok, &bad),
                Err(GeometryError::InvalidParameter { .. })
            ));
        }
    }

    #[test]
    fn points_round_trip_through_matrices() {
        let pts = vec![Point3::new(1.0, 2.0, 3.0), Point3::new(-1.0, 0.5, 0.0)];
        let m = matrix_from_points(&pts);
        assert_eq!(m[(1, 1)], 0.5);
        assert_eq!(points_from_matrix(&m).expect("points"), pts);
        assert!(points_from_matrix(&DMatrix::zeros(2, 2)).is_err());
    }
}
