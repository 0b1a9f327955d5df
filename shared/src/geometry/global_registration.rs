//! Global registration by feature matching, as Open3D's
//! `registration_ransac_based_on_feature_matching` (Rusu et al. 2009 §V; Zhou et al. 2018):
//! FPFH correspondences by nearest neighbour in feature space, optionally kept only when
//! mutual, RANSAC over 3-correspondence samples with the edge-length and distance checkers and
//! a least-squares refit on the inliers, then the score over the whole source cloud. [`register`]
//! runs the whole pipeline (downsample, normals, FPFH, global, point-to-plane ICP refinement).

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Isometry3, Point3};

use super::error::{GeometryError, GeometryResult};
use super::fpfh::{FPFH_DIM, FpfhFeature, FpfhParams, compute_fpfh};
use super::icp::{
    IcpConvergence, IcpParams, IcpResult, RegistrationTarget, RobustKernel, evaluate_registration,
};
use super::icp_point_to_plane::icp_point_to_plane;
use super::kdtree::KdTree3;
use super::normals::{NeighbourSearch, NormalOrientation, NormalParams, estimate_normals};
use super::parallel::map_indices;
use super::point_cloud::PointCloud;
use super::ransac::{RansacParams, RigidProblem, ransac};
use super::voxel_downsample::voxel_downsample;

/// How nearest neighbours are found in the 33-D feature space.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FeatureMatcher {
    /// Exhaustive scan (parallel over queries): exact, and fastest at the sizes of downsampled
    /// objects (see docs/BENCHMARKS.md).
    BruteForce,
    /// A k-d tree over the features (kiddo, K = 33).
    KdTree,
}

/// Parameters of [`global_registration`] (Open3D's tutorial values in the comments).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlobalRegistrationParams {
    /// Inlier distance (metres) of RANSAC, the distance checker and the final score (1.5 × voxel).
    pub max_correspondence_distance: f64,
    /// Keep only correspondences that are nearest neighbours both ways.
    pub mutual_filter: bool,
    /// Edge-length checker ratio (0.9).
    pub edge_length_similarity: f64,
    /// Hypotheses at most (100 000) and confidence of the adaptive count (0.999).
    pub max_iterations: usize,
    pub confidence: f64,
    pub seed: u64,
    pub matcher: FeatureMatcher,
}

impl GlobalRegistrationParams {
    pub fn new(max_correspondence_distance: f64) -> Self {
        Self {
            max_correspondence_distance,
            mutual_filter: true,
            edge_length_similarity: 0.9,
            max_iterations: 100_000,
            confidence: 0.999,
            seed: 0,
            matcher: FeatureMatcher::BruteForce,
        }
    }
}

/// The global estimate and how it was supported.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlobalRegistrationResult {
    pub target_from_source: Isometry3<f64>,
    /// Fraction of source points with a target point within the correspondence distance.
    pub fitness: f64,
    pub inlier_rmse: f64,
    /// Feature correspondences RANSAC sampled from (after the mutual filter).
    pub correspondences: usize,
    /// Of those, the inliers of the final model.
    pub correspondence_inliers: usize,
    pub iterations: usize,
}

/// Index of the nearest feature of `set` for each of `queries`.
pub fn match_features(
    queries: &[FpfhFeature],
    set: &[FpfhFeature],
    matcher: FeatureMatcher,
) -> GeometryResult<Vec<usize>> {
    if queries.is_empty() || set.is_empty() {
        return Err(GeometryError::EmptyInput {
            what: "feature matching",
        });
    }
    for (what, features) in [
        ("feature matching queries", queries),
        ("feature matching set", set),
    ] {
        if let Some(index) = features
            .iter()
            .position(|f| !f.iter().all(|v| v.is_finite()))
        {
            return Err(GeometryError::NonFinite { what, index });
        }
    }
    Ok(match matcher {
        FeatureMatcher::BruteForce => map_indices(queries.len(), |i| {
            let q = &queries[i];
            let mut best = (f64::INFINITY, 0);
            for (j, f) in set.iter().enumerate() {
                let d: f64 = q.iter().zip(f).map(|(a, b)| (a - b) * (a - b)).sum();
                if d < best.0 {
                    best = (d, j);
                }
            }
            best.1
        }),
        FeatureMatcher::KdTree => {
            let tree: ImmutableKdTree<f64, FPFH_DIM> = ImmutableKdTree::new_from_slice(set)
                .map_err(|_| GeometryError::Degenerate {
                    what: "feature k-d tree",
                    reason: "construction failed",
                })?;
            map_indices(queries.len(), |i| {
                tree.query(&queries[i])
                    .nearest_one::<SquaredEuclidean<f64>>()
                    .execute()
                    .item as usize
            })
        }
    })
}

/// `target_from_source` from FPFH correspondences between `source` and `target` (downsampled
/// clouds; the features index their points).
pub fn global_registration(
    source: &PointCloud,
    source_features: &[FpfhFeature],
    target: &PointCloud,
    target_features: &[FpfhFeature],
    params: &GlobalRegistrationParams,
) -> GeometryResult<GlobalRegistrationResult> {
    source.check("global registration source")?;
    target.check("global registration target")?;
    for (what, cloud, features) in [
        ("source features", source, source_features),
        ("target features", target, target_features),
    ] {
        if cloud.len() != features.len() {
            return Err(GeometryError::LengthMismatch {
                what,
                left: cloud.len(),
                right: features.len(),
            });
        }
    }
    let source_to_target = match_features(source_features, target_features, params.matcher)?;
    let pairs: Vec<(usize, usize)> = if params.mutual_filter {
        let target_to_source = match_features(target_features, source_features, params.matcher)?;
        let mutual: Vec<_> = source_to_target
            .iter()
            .enumerate()
            .filter(|&(s, &t)| target_to_source[t] == s)
            .map(|(s, &t)| (s, t))
            .collect();
        // Open3D falls back to the one-way matches when too few are mutual.
        if mutual.len() < 10 {
            source_to_target.iter().copied().enumerate().collect()
        } else {
            mutual
        }
    } else {
        source_to_target.iter().copied().enumerate().collect()
    };
    let source_points: Vec<Point3<f64>> = pairs.iter().map(|&(s, _)| source.points[s]).collect();
    let target_points: Vec<Point3<f64>> = pairs.iter().map(|&(_, t)| target.points[t]).collect();
    let problem = RigidProblem {
        source: &source_points,
        target: &target_points,
        edge_length_similarity: Some(params.edge_length_similarity),
        max_sample_distance: Some(params.max_correspondence_distance),
    };
    let ransac_params = RansacParams {
        max_iterations: params.max_iterations,
        inlier_threshold: params.max_correspondence_distance,
        confidence: params.confidence,
        seed: params.seed,
        min_inliers: 3,
    };
    let outcome = ransac(&problem, &ransac_params)?;
    let registration_target = RegistrationTarget::new(target.clone())?;
    let (fitness, inlier_rmse, _) = evaluate_registration(
        &source.points,
        &registration_target,
        &outcome.model,
        params.max_correspondence_distance,
    )?;
    Ok(GlobalRegistrationResult {
        target_from_source: outcome.model,
        fitness,
        inlier_rmse,
        correspondences: pairs.len(),
        correspondence_inliers: outcome.inliers.len(),
        iterations: outcome.iterations,
    })
}

/// Parameters of [`register`], derived from one voxel size as in Open3D's global registration
/// tutorial (normals radius 2 v, FPFH radius 5 v, correspondence distance 1.5 v).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegisterParams {
    pub voxel_size: f64,
    pub normals: NormalParams,
    pub fpfh: FpfhParams,
    pub global: GlobalRegistrationParams,
    /// Point-to-plane refinement on the full clouds.
    pub icp: IcpParams,
}

impl RegisterParams {
    pub fn from_voxel_size(voxel_size: f64) -> Self {
        let v = voxel_size;
        Self {
            voxel_size: v,
            normals: NormalParams {
                search: NeighbourSearch::Hybrid {
                    radius: 2.0 * v,
                    max_nn: 30,
                },
                orientation: NormalOrientation::AwayFromCentroid,
            },
            fpfh: FpfhParams {
                radius: 5.0 * v,
                max_neighbours: 100,
            },
            global: GlobalRegistrationParams::new(1.5 * v),
            icp: IcpParams {
                max_correspondence_distance: v,
                kernel: RobustKernel::L2,
                convergence: IcpConvergence {
                    max_iterations: 60,
                    ..IcpConvergence::default()
                },
            },
        }
    }
}

/// Global registration followed by point-to-plane ICP.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegisterResult {
    pub global: GlobalRegistrationResult,
    pub refined: IcpResult,
}

/// A downsampled cloud with normals and FPFH features, ready for [`global_registration`].
pub fn prepare_features(
    cloud: &PointCloud,
    params: &RegisterParams,
) -> GeometryResult<(PointCloud, Vec<FpfhFeature>)> {
    let down = voxel_downsample(&PointCloud::new(cloud.points.clone()), params.voxel_size)?;
    let tree = KdTree3::new(&down.points)?;
    let normals = estimate_normals(&down.points, &tree, &params.normals)?.normals;
    let down = PointCloud::with_normals(down.points, normals)?;
    let features = compute_fpfh(&down, &tree, &params.fpfh)?;
    Ok((down, features))
}

/// `target_from_source` between two clouds in arbitrary relative pose: FPFH + RANSAC on the
/// downsampled clouds, then point-to-plane ICP of the full source against the full target
/// (its normals estimated when it has none).
pub fn register(
    source: &PointCloud,
    target: &PointCloud,
    params: &RegisterParams,
) -> GeometryResult<RegisterResult> {
    let (source_down, source_features) = prepare_features(source, params)?;
    let (target_down, target_features) = prepare_features(target, params)?;
    let global = global_registration(
        &source_down,
        &source_features,
        &target_down,
        &target_features,
        &params.global,
    )?;
    let target_full = if target.normals.is_some() {
        target.clone()
    } else {
        let tree = KdTree3::new(&target.points)?;
        let normals = NormalParams {
            search: NeighbourSearch::Hybrid {
                radius: params.voxel_size,
                max_nn: 30,
            },
            ..params.normals
        };
        PointCloud::with_normals(
            target.points.clone(),
            estimate_normals(&target.points, &tree, &normals)?.normals,
        )?
    };
    let refined = icp_point_to_plane(
        &source.points,
        &RegistrationTarget::new(target_full)?,
        &global.target_from_source,
        &params.icp,
    )?;
    Ok(RegisterResult { global, refined })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::mesh_sampling::{TriangleMesh, add_gaussian_noise, random_isometry};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Target: 5k points sampled from `mesh`; source: another 5k-point sample moved by
    /// `source_from_target`; both with 1 mm noise.
    fn pair(mesh: &TriangleMesh, seed: u64) -> (PointCloud, PointCloud, Isometry3<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut target = mesh.sample_surface(5000, &mut rng).unwrap().points;
        let mut source = mesh.sample_surface(5000, &mut rng).unwrap().points;
        add_gaussian_noise(&mut target, 0.001, &mut rng).unwrap();
        add_gaussian_noise(&mut source, 0.001, &mut rng).unwrap();
        let target_from_source = random_isometry(0.3, &mut rng);
        let source = source
            .iter()
            .map(|p| target_from_source.inverse() * p)
            .collect();
        (
            PointCloud::new(source),
            PointCloud::new(target),
            target_from_source,
        )
    }

    fn error(estimate: &Isometry3<f64>, truth: &Isometry3<f64>) -> (f64, f64) {
        let e = estimate.inverse() * truth;
        (
            e.translation.vector.norm() * 1e3,
            e.rotation.angle().to_degrees(),
        )
    }

    #[test]
    fn matchers_agree() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let cloud = TriangleMesh::l_bracket()
            .sample_surface(3000, &mut rng)
            .unwrap();
        let (_, features) =
            prepare_features(&cloud, &RegisterParams::from_voxel_size(0.01)).unwrap();
        let queries: Vec<_> = features.iter().map(|f| f.map(|v| v + 0.5)).collect();
        let brute = match_features(&queries, &features, FeatureMatcher::BruteForce).unwrap();
        let tree = match_features(&queries, &features, FeatureMatcher::KdTree).unwrap();
        let same = brute.iter().zip(&tree).filter(|(a, b)| a == b).count();
        // Equal distances may resolve to different indices; nearly all must agree.
        assert!(same >= brute.len() * 98 / 100, "{same} of {}", brute.len());
    }

    /// 100 seeded trials, uniformly random rotations and translations up to 30 cm: global + ICP
    /// must land within 5 mm / 2° in at least 95 (about 6 s in the dev profile on 2 cores).
    #[test]
    fn recovers_random_poses_of_asymmetric_shapes() {
        let meshes = [TriangleMesh::l_bracket(), TriangleMesh::mug()];
        let params = RegisterParams::from_voxel_size(0.01);
        let trials = 100;
        let mut failures = Vec::new();
        for trial in 0..trials {
            let (source, target, truth) = pair(&meshes[trial % 2], 100 + trial as u64);
            let result = register(&source, &target, &params).unwrap();
            let (mm, deg) = error(&result.refined.target_from_source, &truth);
            if !(mm < 5.0 && deg < 2.0) {
                failures.push((trial, mm, deg, result.global));
            }
        }
        assert!(failures.len() <= trials / 20, "{failures:?}");
    }

    #[test]
    fn refuses_bad_input() {
        let cloud =
            PointCloud::with_normals(vec![Point3::origin(); 3], vec![nalgebra::Vector3::z(); 3])
                .unwrap();
        let f = vec![[0.0; FPFH_DIM]; 3];
        let params = GlobalRegistrationParams::new(0.01);
        assert!(matches!(
            global_registration(&cloud, &f[..2], &cloud, &f, &params),
            Err(GeometryError::LengthMismatch { .. })
        ));
        assert!(matches!(
            match_features(&[], &f, FeatureMatcher::BruteForce),
            Err(GeometryError::EmptyInput { .. })
        ));
        let mut nan = f.clone();
        nan[1][4] = f64::NAN;
        assert!(matches!(
            match_features(&nan, &f, FeatureMatcher::KdTree),
            Err(GeometryError::NonFinite { index: 1, .. })
        ));
        assert!(matches!(
            register(
                &PointCloud::default(),
                &cloud,
                &RegisterParams::from_voxel_size(0.01)
            ),
            Err(GeometryError::EmptyInput { .. })
        ));
    }
}
