//! RANSAC (Fischler & Bolles 1981) over a model trait, with the adaptive iteration count of
//! Hartley & Zisserman (2004, eq. 4.18) and a final least-squares refit on the inliers; and two
//! instances: a plane through points and a rigid transform from point correspondences.
//!
//! Hypotheses are drawn from one seeded stream in fixed-size batches and scored in parallel;
//! the best is picked in draw order, so the result does not depend on the number of threads.

use nalgebra::{Isometry3, Matrix3, Point3, SymmetricEigen, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::error::{GeometryError, GeometryResult};
use super::kabsch::fit_rigid;
use super::parallel::map_indices;
use super::point_cloud::check_points;

/// A model that RANSAC can estimate from minimal samples of a data set indexed `0..data_len()`.
pub trait RansacProblem: Sync {
    type Model: Send;
    /// Data items in a minimal sample.
    fn sample_size(&self) -> usize;
    /// Data items in the problem.
    fn data_len(&self) -> usize;
    /// Cheap test of a sample before fitting (e.g. an edge-length checker); default accepts.
    fn is_sample_valid(&self, _sample: &[usize]) -> bool {
        true
    }
    /// The model through a minimal sample, or `None` for a degenerate one.
    fn fit(&self, sample: &[usize]) -> Option<Self::Model>;
    /// Test of a fitted model against its own sample (e.g. a distance checker); default accepts.
    fn is_model_valid(&self, _model: &Self::Model, _sample: &[usize]) -> bool {
        true
    }
    /// Residual of item `index` under `model` (compared with the inlier threshold).
    fn residual(&self, model: &Self::Model, index: usize) -> f64;
    /// Least-squares model over the inliers, or `None` when it cannot be fitted.
    fn refit(&self, inliers: &[usize]) -> Option<Self::Model>;
}

/// RANSAC parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacParams {
    /// Upper bound on hypotheses drawn.
    pub max_iterations: usize,
    /// Items with a residual at most this are inliers (units of the residual).
    pub inlier_threshold: f64,
    /// Probability of drawing one all-inlier sample, for the adaptive count (e.g. 0.999).
    pub confidence: f64,
    /// Seed of the sample stream.
    pub seed: u64,
    /// Fewest inliers an accepted model needs (at least the sample size).
    pub min_inliers: usize,
}

impl Default for RansacParams {
    fn default() -> Self {
        Self {
            max_iterations: 1000,
            inlier_threshold: 0.01,
            confidence: 0.999,
            seed: 0,
            min_inliers: 0,
        }
    }
}

/// The best model, its inliers (after the refit) and how many hypotheses were drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct RansacOutcome<M> {
    pub model: M,
    pub inliers: Vec<usize>,
    pub iterations: usize,
}

/// Hypotheses drawn and scored per parallel batch.
const BATCH: usize = 128;

/// Runs RANSAC on `problem`. Scores are inlier counts, ties broken by the truncated squared
/// residual sum (MSAC, Torr & Zisserman 2000).
pub fn ransac<P: RansacProblem>(
    problem: &P,
    params: &RansacParams,
) -> GeometryResult<RansacOutcome<P::Model>> {
    check_params(params)?;
    let (n, s) = (problem.data_len(), problem.sample_size());
    if s == 0 || n < s {
        return Err(GeometryError::TooFewPoints {
            what: "RANSAC data",
            found: n,
            required: s.max(1),
        });
    }
    let required = params.min_inliers.max(s);
    let threshold_sq = params.inlier_threshold * params.inlier_threshold;
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut best: Option<(usize, f64, P::Model)> = None;
    let (mut drawn, mut needed) = (0, params.max_iterations);
    while drawn < needed {
        let batch = BATCH.min(needed - drawn);
        let samples: Vec<Vec<usize>> = (0..batch)
            .map(|_| rand::seq::index::sample(&mut rng, n, s).into_vec())
            .collect();
        let scored = map_indices(batch, |b| {
            let sample = &samples[b];
            if !problem.is_sample_valid(sample) {
                return None;
            }
            let model = problem.fit(sample)?;
            if !problem.is_model_valid(&model, sample) {
                return None;
            }
            let (count, cost) = score(problem, &model, threshold_sq);
            Some((count, cost, model))
        });
        drawn += batch;
        for (count, cost, model) in scored.into_iter().flatten() {
            if best
                .as_ref()
                .is_none_or(|(c, e, _)| count > *c || (count == *c && cost < *e))
            {
                best = Some((count, cost, model));
            }
        }
        if let Some((count, _, _)) = &best {
            needed = needed.min(adaptive_iterations(
                *count as f64 / n as f64,
                s,
                params.confidence,
            ));
        }
    }
    let best_count = best.as_ref().map_or(0, |(c, _, _)| *c);
    let Some((count, _, model)) = best.filter(|(c, _, _)| *c >= required) else {
        return Err(GeometryError::NoConsensus {
            what: "RANSAC",
            best: best_count,
            required,
        });
    };
    let hypothesis_inliers = inliers(problem, &model, threshold_sq);
    debug_assert_eq!(hypothesis_inliers.len(), count);
    // Least-squares refit on the consensus set; kept when it does not lose support.
    let (model, inliers) = match problem.refit(&hypothesis_inliers) {
        Some(refit) => {
            let refit_inliers = inliers(problem, &refit, threshold_sq);
            if refit_inliers.len() >= hypothesis_inliers.len() {
                (refit, refit_inliers)
            } else {
                (model, hypothesis_inliers)
            }
        }
        None => (model, hypothesis_inliers),
    };
    Ok(RansacOutcome {
        model,
        inliers,
        iterations: drawn,
    })
}

fn check_params(params: &RansacParams) -> GeometryResult<()> {
    if params.max_iterations == 0 {
        return Err(GeometryError::InvalidParameter {
            name: "max_iterations",
            value: 0.0,
            expected: "at least 1",
        });
    }
    if !(params.inlier_threshold.is_finite() && params.inlier_threshold > 0.0) {
        return Err(GeometryError::InvalidParameter {
            name: "inlier_threshold",
            value: params.inlier_threshold,
            expected: "a finite, positive threshold",
        });
    }
    if !(params.confidence > 0.0 && params.confidence < 1.0) {
        return Err(GeometryError::InvalidParameter {
            name: "confidence",
            value: params.confidence,
            expected: "in (0, 1)",
        });
    }
    Ok(())
}

/// Hartley & Zisserman eq. 4.18: `N = log(1 - p) / log(1 - w^s)` for inlier ratio `w`.
fn adaptive_iterations(inlier_ratio: f64, sample_size: usize, confidence: f64) -> usize {
    let all_inliers = inlier_ratio.powi(sample_size as i32);
    if all_inliers <= 0.0 {
        return usize::MAX;
    }
    if all_inliers >= 1.0 {
        return 1;
    }
    let n = (1.0 - confidence).ln() / (1.0 - all_inliers).ln();
    if n.is_finite() {
        n.ceil().max(1.0) as usize
    } else {
        usize::MAX
    }
}

fn score<P: RansacProblem>(problem: &P, model: &P::Model, threshold_sq: f64) -> (usize, f64) {
    (0..problem.data_len()).fold((0, 0.0), |(count, cost), i| {
        let r = problem.residual(model, i);
        let r_sq = r * r;
        if r_sq <= threshold_sq {
            (count + 1, cost + r_sq)
        } else {
            (count, cost + threshold_sq)
        }
    })
}

fn inliers<P: RansacProblem>(problem: &P, model: &P::Model, threshold_sq: f64) -> Vec<usize> {
    (0..problem.data_len())
        .filter(|&i| problem.residual(model, i).powi(2) <= threshold_sq)
        .collect()
}

/// A plane `normal · p + offset = 0` with a unit normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub normal: Vector3<f64>,
    pub offset: f64,
}

impl Plane {
    /// Signed distance of `p` (positive on the side the normal points to).
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) + self.offset
    }

    /// The same plane with the normal reversed.
    pub fn flipped(&self) -> Self {
        Self {
            normal: -self.normal,
            offset: -self.offset,
        }
    }

    /// Least-squares plane (total least squares: smallest eigenvector of the covariance).
    pub fn fit_least_squares(points: &[Point3<f64>]) -> GeometryResult<Self> {
        check_points(points, "plane fit")?;
        if points.len() < 3 {
            return Err(GeometryError::TooFewPoints {
                what: "plane fit",
                found: points.len(),
                required: 3,
            });
        }
        let n = points.len() as f64;
        let mean = points.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
        let cov = points.iter().fold(Matrix3::zeros(), |c, p| {
            let d = p.coords - mean;
            c + d * d.transpose()
        }) / n;
        let eigen = SymmetricEigen::new(cov);
        let mut order = [0, 1, 2];
        order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
        if eigen.eigenvalues[order[1]] <= 1e-18 * eigen.eigenvalues[order[2]].max(f64::MIN_POSITIVE)
        {
            return Err(GeometryError::Degenerate {
                what: "plane fit",
                reason: "collinear or coincident points",
            });
        }
        let normal = eigen.eigenvectors.column(order[0]).normalize();
        Ok(Self {
            normal,
            offset: -normal.dot(&mean),
        })
    }
}

/// RANSAC plane problem over a point set (residual: distance to the plane).
#[derive(Debug, Clone, Copy)]
pub struct PlaneProblem<'a> {
    pub points: &'a [Point3<f64>],
}

impl RansacProblem for PlaneProblem<'_> {
    type Model = Plane;
    fn sample_size(&self) -> usize {
        3
    }
    fn data_len(&self) -> usize {
        self.points.len()
    }
    fn fit(&self, sample: &[usize]) -> Option<Plane> {
        let [a, b, c] = [sample[0], sample[1], sample[2]].map(|i| self.points[i]);
        let (ab, ac) = (b - a, c - a);
        let cross = ab.cross(&ac);
        if cross.norm() <= 1e-12 * ab.norm() * ac.norm() {
            return None;
        }
        let normal = cross.normalize();
        Some(Plane {
            normal,
            offset: -normal.dot(&a.coords),
        })
    }
    fn residual(&self, model: &Plane, index: usize) -> f64 {
        model.signed_distance(&self.points[index]).abs()
    }
    fn refit(&self, inliers: &[usize]) -> Option<Plane> {
        let pts: Vec<_> = inliers.iter().map(|&i| self.points[i]).collect();
        Plane::fit_least_squares(&pts).ok()
    }
}

/// A plane found by RANSAC and its inlier indices.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneFit {
    pub plane: Plane,
    pub inliers: Vec<usize>,
    pub iterations: usize,
}

/// RANSAC plane through `points` (threshold: point-to-plane distance, metres).
pub fn fit_plane_ransac(points: &[Point3<f64>], params: &RansacParams) -> GeometryResult<PlaneFit> {
    check_points(points, "RANSAC plane")?;
    let out = ransac(&PlaneProblem { points }, params)?;
    Ok(PlaneFit {
        plane: out.model,
        inliers: out.inliers,
        iterations: out.iterations,
    })
}

/// RANSAC rigid problem over correspondences `source[i] ↔ target[i]` (residual: distance of
/// the moved source point to its target point), with Open3D's optional sample checkers.
#[derive(Debug, Clone, Copy)]
pub struct RigidProblem<'a> {
    pub source: &'a [Point3<f64>],
    pub target: &'a [Point3<f64>],
    /// Edge-length checker: every pair of sampled points must have source and target distances
    /// within this ratio (Open3D `CorrespondenceCheckerBasedOnEdgeLength`, typically 0.9).
    pub edge_length_similarity: Option<f64>,
    /// Distance checker: every sampled pair must align within this distance after the fit
    /// (Open3D `CorrespondenceCheckerBasedOnDistance`).
    pub max_sample_distance: Option<f64>,
}

impl RansacProblem for RigidProblem<'_> {
    type Model = Isometry3<f64>;
    fn sample_size(&self) -> usize {
        3
    }
    fn data_len(&self) -> usize {
        self.source.len()
    }
    fn is_sample_valid(&self, sample: &[usize]) -> bool {
        let Some(similarity) = self.edge_length_similarity else {
            return true;
        };
        (0..sample.len()).all(|a| {
            (a + 1..sample.len()).all(|b| {
                let ds = (self.source[sample[a]] - self.source[sample[b]]).norm();
                let dt = (self.target[sample[a]] - self.target[sample[b]]).norm();
                ds >= dt * similarity && dt >= ds * similarity
            })
        })
    }
    fn fit(&self, sample: &[usize]) -> Option<Isometry3<f64>> {
        let source = [sample[0], sample[1], sample[2]].map(|i| self.source[i]);
        let target = [sample[0], sample[1], sample[2]].map(|i| self.target[i]);
        fit_rigid(&source, &target, None).ok()
    }
    fn is_model_valid(&self, model: &Isometry3<f64>, sample: &[usize]) -> bool {
        let Some(max) = self.max_sample_distance else {
            return true;
        };
        sample
            .iter()
            .all(|&i| (model * self.source[i] - self.target[i]).norm() <= max)
    }
    fn residual(&self, model: &Isometry3<f64>, index: usize) -> f64 {
        (model * self.source[index] - self.target[index]).norm()
    }
    fn refit(&self, inliers: &[usize]) -> Option<Isometry3<f64>> {
        let source: Vec<_> = inliers.iter().map(|&i| self.source[i]).collect();
        let target: Vec<_> = inliers.iter().map(|&i| self.target[i]).collect();
        fit_rigid(&source, &target, None).ok()
    }
}

/// A rigid `target_from_source` found by RANSAC and the inlier correspondence indices.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidFit {
    pub target_from_source: Isometry3<f64>,
    pub inliers: Vec<usize>,
    pub iterations: usize,
}

/// RANSAC rigid fit from correspondences `source[i] ↔ target[i]` (threshold in metres).
pub fn fit_rigid_ransac(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    params: &RansacParams,
) -> GeometryResult<RigidFit> {
    check_points(source, "RANSAC rigid source")?;
    check_points(target, "RANSAC rigid target")?;
    if source.len() != target.len() {
        return Err(GeometryError::LengthMismatch {
            what: "RANSAC rigid",
            left: source.len(),
            right: target.len(),
        });
    }
    let problem = RigidProblem {
        source,
        target,
        edge_length_similarity: None,
        max_sample_distance: None,
    };
    let out = ransac(&problem, params)?;
    Ok(RigidFit {
        target_from_source: out.model,
        inliers: out.inliers,
        iterations: out.iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rand::Rng;

    fn rng() -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(11)
    }

    #[test]
    fn plane_with_outliers_is_found() {
        let mut r = rng();
        // 300 points on 0.6x + 0.8z = 0.5 (noise 1 mm), 200 outliers in a 1 m cube.
        let (normal, offset) = (Vector3::new(0.6, 0.0, 0.8), -0.5);
        let mut pts = Vec::new();
        for _ in 0..300 {
            let (u, v) = (r.random::<f64>(), r.random::<f64>());
            let on = Point3::new(u, v, (0.5 - 0.6 * u) / 0.8);
            pts.push(on + normal * (r.random::<f64>() - 0.5) * 0.002);
        }
        for _ in 0..200 {
            pts.push(Point3::new(
                r.random(),
                r.random(),
                r.random::<f64>() * 2.0 - 1.0,
            ));
        }
        let params = RansacParams {
            inlier_threshold: 0.005,
            seed: 3,
            ..RansacParams::default()
        };
        let fit = fit_plane_ransac(&pts, &params).unwrap();
        let n = if fit.plane.normal.z < 0.0 {
            fit.plane.flipped()
        } else {
            fit.plane
        };
        assert_relative_eq!(n.normal, normal, epsilon = 2e-3);
        assert_relative_eq!(n.offset, offset, epsilon = 2e-3);
        assert!(
            fit.inliers.len() >= 300 && fit.inliers.len() < 320,
            "{}",
            fit.inliers.len()
        );
        assert!(
            fit.iterations < 200,
            "adaptive count should stop early, drew {}",
            fit.iterations
        );
        // Same seed, same answer.
        assert_eq!(fit_plane_ransac(&pts, &params).unwrap(), fit);
    }

    #[test]
    fn rigid_from_correspondences_with_outliers() {
        let mut r = rng();
        let truth = Isometry3::new(Vector3::new(0.1, 0.2, -0.3), Vector3::new(0.3, 0.5, -0.2));
        let source: Vec<Point3<f64>> = (0..200)
            .map(|_| Point3::new(r.random(), r.random(), r.random()))
            .collect();
        let mut target: Vec<Point3<f64>> = source.iter().map(|p| truth * p).collect();
        for t in target.iter_mut().take(120) {
            *t = Point3::new(r.random(), r.random(), r.random());
        }
        let params = RansacParams {
            inlier_threshold: 1e-6,
            max_iterations: 5000,
            ..RansacParams::default()
        };
        let fit = fit_rigid_ransac(&source, &target, &params).unwrap();
        assert_eq!(fit.inliers, (120..200).collect::<Vec<_>>());
        assert_relative_eq!(
            fit.target_from_source.to_homogeneous(),
            truth.to_homogeneous(),
            epsilon = 1e-9
        );
    }

    #[test]
    fn edge_length_checker_rejects_inconsistent_samples() {
        let source = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ];
        let stretched = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(2.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ];
        let p = RigidProblem {
            source: &source,
            target: &stretched,
            edge_length_similarity: Some(0.9),
            max_sample_distance: None,
        };
        assert!(!p.is_sample_valid(&[0, 1, 2]));
        let q = RigidProblem {
            target: &source,
            ..p
        };
        assert!(q.is_sample_valid(&[0, 1, 2]));
    }

    #[test]
    fn refuses_bad_input() {
        let pts = [Point3::origin(), Point3::new(1.0, 0.0, 0.0)];
        let params = RansacParams::default();
        assert!(matches!(
            fit_plane_ransac(&pts, &params),
            Err(GeometryError::TooFewPoints { .. })
        ));
        assert!(matches!(
            fit_plane_ransac(&[], &params),
            Err(GeometryError::EmptyInput { .. })
        ));
        let nan = [Point3::new(f64::NAN, 0.0, 0.0); 4];
        assert!(matches!(
            fit_plane_ransac(&nan, &params),
            Err(GeometryError::NonFinite { .. })
        ));
        let line: Vec<_> = (0..10).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        assert!(matches!(
            fit_plane_ransac(&line, &params),
            Err(GeometryError::NoConsensus { best: 0, .. })
        ));
        assert!(matches!(
            fit_rigid_ransac(&line, &line[..5], &params),
            Err(GeometryError::LengthMismatch { .. })
        ));
        for bad in [
            RansacParams {
                max_iterations: 0,
                ..params
            },
            RansacParams {
                inlier_threshold: -1.0,
                ..params
            },
            RansacParams {
                confidence: 1.0,
                ..params
            },
        ] {
            assert!(matches!(
                fit_plane_ransac(&line, &bad),
                Err(GeometryError::InvalidParameter { .. })
            ));
        }
    }

    #[test]
    fn adaptive_count_matches_the_formula() {
        // w = 0.5, s = 3, p = 0.99: log(0.01) / log(0.875) = 34.5 -> 35.
        assert_eq!(adaptive_iterations(0.5, 3, 0.99), 35);
        assert_eq!(adaptive_iterations(1.0, 3, 0.99), 1);
        assert_eq!(adaptive_iterations(0.0, 3, 0.99), usize::MAX);
    }
}
