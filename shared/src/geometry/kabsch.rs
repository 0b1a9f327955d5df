//! Weighted least-squares rigid (Kabsch 1976) and similarity (Umeyama 1991) fit between paired
//! point sets: the `target_from_source` minimising `Σ w_i |s R a_i + t - b_i|²`.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::error::{GeometryError, GeometryResult};
use super::point_cloud::check_points;

/// A fitted similarity: `p_target = scale * (rotation * p_source) + translation`, with the
/// rotation and translation in `target_from_source` (scale 1 for a rigid fit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimilarityFit {
    pub target_from_source: Isometry3<f64>,
    pub scale: f64,
}

impl SimilarityFit {
    pub fn apply(&self, p_source: &Point3<f64>) -> Point3<f64> {
        let rotated = self.target_from_source.rotation * p_source.coords * self.scale;
        Point3::from(rotated + self.target_from_source.translation.vector)
    }
}

/// Relative size of the second singular value of the cross-covariance below which the points
/// count as collinear.
const RANK_TOLERANCE: f64 = 1e-9;

/// Rigid `target_from_source` (Kabsch) from `source[i] ↔ target[i]`, optionally weighted.
pub fn fit_rigid(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    weights: Option<&[f64]>,
) -> GeometryResult<Isometry3<f64>> {
    fit(source, target, weights, false).map(|f| f.target_from_source)
}

/// Similarity (Umeyama 1991): rotation, translation and a uniform scale.
pub fn fit_similarity(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    weights: Option<&[f64]>,
) -> GeometryResult<SimilarityFit> {
    fit(source, target, weights, true)
}

fn fit(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    weights: Option<&[f64]>,
    with_scale: bool,
) -> GeometryResult<SimilarityFit> {
    const WHAT: &str = "rigid fit";
    check_points(source, WHAT)?;
    check_points(target, WHAT)?;
    if source.len() != target.len() {
        return Err(GeometryError::LengthMismatch {
            what: WHAT,
            left: source.len(),
            right: target.len(),
        });
    }
    let w = |i: usize| weights.map_or(1.0, |ws| ws[i]);
    if let Some(ws) = weights {
        if ws.len() != source.len() {
            return Err(GeometryError::LengthMismatch {
                what: "rigid fit weights",
                left: source.len(),
                right: ws.len(),
            });
        }
        if let Some(index) = ws.iter().position(|v| !v.is_finite()) {
            return Err(GeometryError::NonFinite {
                what: "rigid fit weights",
                index,
            });
        }
        if let Some(&value) = ws.iter().find(|&&v| v < 0.0) {
            return Err(GeometryError::InvalidParameter {
                name: "weight",
                value,
                expected: "non-negative weights",
            });
        }
    }
    let used = (0..source.len()).filter(|&i| w(i) > 0.0).count();
    if used < 3 {
        return Err(GeometryError::TooFewPoints {
            what: "rigid fit (positive-weight pairs)",
            found: used,
            required: 3,
        });
    }
    let total: f64 = (0..source.len()).map(w).sum();
    if !(total.is_finite() && total > 0.0) {
        return Err(GeometryError::InvalidParameter {
            name: "total weight",
            value: total,
            expected: "a finite, positive sum",
        });
    }

    // Umeyama 1991 eqs. 34–38: weighted means, variances and cross-covariance Σ_ab.
    let mean_a =
        (0..source.len()).fold(Vector3::zeros(), |s, i| s + source[i].coords * w(i)) / total;
    let mean_b =
        (0..target.len()).fold(Vector3::zeros(), |s, i| s + target[i].coords * w(i)) / total;
    let mut sigma_ab = Matrix3::zeros();
    let (mut var_a, mut var_b) = (0.0, 0.0);
    for i in 0..source.len() {
        let (da, db) = (source[i].coords - mean_a, target[i].coords - mean_b);
        sigma_ab += db * da.transpose() * w(i);
        var_a += da.norm_squared() * w(i);
        var_b += db.norm_squared() * w(i);
    }
    sigma_ab /= total;
    var_a /= total;
    var_b /= total;
    let scale_ref = (var_a * var_b).sqrt();
    if var_a <= 0.0 || var_b <= 0.0 {
        return Err(GeometryError::Degenerate {
            what: WHAT,
            reason: "coincident points",
        });
    }

    let svd = sigma_ab.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(GeometryError::Degenerate {
            what: WHAT,
            reason: "SVD did not converge",
        });
    };
    let d = svd.singular_values;
    let mut sorted = [d[0], d[1], d[2]];
    sorted.sort_by(|x, y| y.total_cmp(x));
    if sorted[0] <= 1e-15 * scale_ref {
        return Err(GeometryError::Degenerate {
            what: WHAT,
            reason: "coincident points",
        });
    }
    if sorted[1] <= RANK_TOLERANCE * sorted[0] {
        return Err(GeometryError::Degenerate {
            what: WHAT,
            reason: "collinear points",
        });
    }
    // Reflection fix (Umeyama 1991 eq. 39): flip the axis of the smallest singular value when
    // det(U V^T) < 0.
    let mut s = Vector3::repeat(1.0);
    if (u * v_t).determinant() < 0.0 {
        s[d.imin()] = -1.0;
    }
    let rotation = u * Matrix3::from_diagonal(&s) * v_t;
    let scale = if with_scale { d.dot(&s) / var_a } else { 1.0 };
    let translation = mean_b - rotation * mean_a * scale;
    let rotation =
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rotation));
    Ok(SimilarityFit {
        target_from_source: Isometry3::from_parts(Translation3::from(translation), rotation),
        scale,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn known() -> Isometry3<f64> {
        Isometry3::new(Vector3::new(0.3, -0.2, 1.5), Vector3::new(0.4, -1.1, 0.7))
    }

    fn cloud() -> Vec<Point3<f64>> {
        vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 2.0, 0.0),
            Point3::new(0.0, 0.0, 3.0),
            Point3::new(1.0, 1.0, 1.0),
        ]
    }

    #[test]
    fn recovers_known_rigid_transform() {
        let a = cloud();
        let b: Vec<_> = a.iter().map(|p| known() * p).collect();
        let fit = fit_rigid(&a, &b, None).unwrap();
        assert_relative_eq!(
            fit.to_homogeneous(),
            known().to_homogeneous(),
            epsilon = 1e-12
        );
    }

    #[test]
    fn coplanar_points_need_the_reflection_fix() {
        // Three points: rank-2 cross-covariance, where a naive U V^T can be a reflection.
        let a = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ];
        let b: Vec<_> = a.iter().map(|p| known() * p).collect();
        let fit = fit_rigid(&a, &b, None).unwrap();
        assert_relative_eq!(
            fit.to_homogeneous(),
            known().to_homogeneous(),
            epsilon = 1e-12
        );
    }

    #[test]
    fn weights_select_the_consistent_pairs() {
        let a = cloud();
        let mut b: Vec<_> = a.iter().map(|p| known() * p).collect();
        b.push(Point3::new(100.0, 100.0, 100.0));
        let mut a = a;
        a.push(Point3::origin());
        let weights = [1.0, 2.0, 0.5, 1.0, 3.0, 0.0];
        let fit = fit_rigid(&a, &b, Some(&weights)).unwrap();
        assert_relative_eq!(
            fit.to_homogeneous(),
            known().to_homogeneous(),
            epsilon = 1e-12
        );
    }

    #[test]
    fn umeyama_recovers_scale() {
        let a = cloud();
        let fit_true = SimilarityFit {
            target_from_source: known(),
            scale: 2.5,
        };
        let b: Vec<_> = a.iter().map(|p| fit_true.apply(p)).collect();
        let fit = fit_similarity(&a, &b, None).unwrap();
        assert_relative_eq!(fit.scale, 2.5, epsilon = 1e-12);
        assert_relative_eq!(
            fit.target_from_source.to_homogeneous(),
            known().to_homogeneous(),
            epsilon = 1e-12
        );
    }

    #[test]
    fn refuses_bad_input() {
        let a = cloud();
        let two = &a[..2];
        assert!(matches!(
            fit_rigid(two, two, None),
            Err(GeometryError::TooFewPoints { found: 2, .. })
        ));
        assert!(matches!(
            fit_rigid(&[], &[], None),
            Err(GeometryError::EmptyInput { .. })
        ));
        assert!(matches!(
            fit_rigid(&a, &a[..4], None),
            Err(GeometryError::LengthMismatch { .. })
        ));
        assert!(matches!(
            fit_rigid(&a, &a, Some(&[1.0; 3])),
            Err(GeometryError::LengthMismatch { .. })
        ));
        assert!(matches!(
            fit_rigid(&a, &a, Some(&[0.0; 5])),
            Err(GeometryError::TooFewPoints { found: 0, .. })
        ));
        assert!(matches!(
            fit_rigid(&a, &a, Some(&[1.0, -1.0, 1.0, 1.0, 1.0])),
            Err(GeometryError::InvalidParameter { .. })
        ));
        assert!(matches!(
            fit_rigid(&a, &a, Some(&[1.0, f64::NAN, 1.0, 1.0, 1.0])),
            Err(GeometryError::NonFinite { index: 1, .. })
        ));
        let mut nan = a.clone();
        nan[2].x = f64::NAN;
        assert!(matches!(
            fit_rigid(&nan, &a, None),
            Err(GeometryError::NonFinite { index: 2, .. })
        ));
        let line: Vec<_> = (0..5)
            .map(|i| Point3::new(i as f64, 2.0 * i as f64, 0.0))
            .collect();
        assert!(matches!(
            fit_rigid(&line, &line, None),
            Err(GeometryError::Degenerate {
                reason: "collinear points",
                ..
            })
        ));
        let same = vec![Point3::new(1.0, 2.0, 3.0); 4];
        assert!(matches!(
            fit_rigid(&same, &same, None),
            Err(GeometryError::Degenerate {
                reason: "coincident points",
                ..
            })
        ));
    }

    proptest! {
        #[test]
        fn any_rigid_transform_is_recovered(
            axis_angle in prop::array::uniform3(-3.0f64..3.0),
            t in prop::array::uniform3(-10.0f64..10.0),
        ) {
            let truth = Isometry3::new(Vector3::from(t), Vector3::from(axis_angle));
            let a = cloud();
            let b: Vec<_> = a.iter().map(|p| truth * p).collect();
            let fit = fit_rigid(&a, &b, None).unwrap();
            prop_assert!((fit.to_homogeneous() - truth.to_homogeneous()).amax() < 1e-9);
        }
    }
}
