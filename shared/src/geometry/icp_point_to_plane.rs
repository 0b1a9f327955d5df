//! Point-to-plane ICP (Chen & Medioni 1992), linearised as in Low 2004: with the small-angle
//! rotation `R ≈ I + [ω]×`, the residual `r_i = (R p_i + t - q_i) · n_i` is linear in
//! `x = (ω, t)` with Jacobian `J_i = (p_i × n_i, n_i)`; each step solves the 6×6 normal
//! equations `(Σ w_i J_i J_iᵀ) x = -Σ w_i J_i r_i` (weights from the robust kernel, IRLS) and
//! applies `x` through the exponential map of SO(3).
//!
//! [`icp_point_to_plane_translation`] keeps the rotation: with `ω = 0` the Jacobian is `n_i`
//! alone and each step solves the 3×3 equations `(Σ w_i n_i n_iᵀ) t = -Σ w_i n_i r_i` (a part
//! that slides on a joint without turning).

use nalgebra::{
    DMatrix, DVector, Isometry3, Point3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3,
    Vector6,
};

use super::error::{GeometryError, GeometryResult};
use super::icp::{Correspondence, IcpParams, IcpResult, RegistrationTarget, run_icp};
use super::parallel::fold_indices;

/// The target's normals, which point-to-plane ICP needs.
fn target_normals(target: &RegistrationTarget) -> GeometryResult<&[Vector3<f64>]> {
    target
        .cloud()
        .normals
        .as_deref()
        .ok_or(GeometryError::EmptyInput {
            what: "point-to-plane ICP target normals",
        })
}

/// Solves the normal equations `a x = b` of one ICP step: by Cholesky, or where `a` is
/// rank-deficient (a plane slides on a plane, a flat face seen alone) the least-norm solution.
fn solve_normal_equations<const N: usize>(
    a: SMatrix<f64, N, N>,
    b: SVector<f64, N>,
    what: &'static str,
) -> GeometryResult<SVector<f64, N>> {
    if let Some(chol) = a.cholesky() {
        return Ok(chol.solve(&b));
    }
    DMatrix::from_column_slice(N, N, a.as_slice())
        .svd(true, true)
        .solve(&DVector::from_column_slice(b.as_slice()), 1e-12)
        .map(|x| SVector::<f64, N>::from_column_slice(x.as_slice()))
        .map_err(|_| GeometryError::Degenerate {
            what,
            reason: "normal equations could not be solved",
        })
}

/// The normal equations `(Σ w_i J_i J_iᵀ, Σ w_i J_i r_i)` of one point-to-plane step over the
/// correspondences `found` (source points already `moved` into the target frame), with the
/// point-to-plane residual `r_i = (p_i - q_i) · n_i`, its robust weight `w_i`, and the Jacobian
/// `jacobian(p_i, n_i)`; accumulated per thread, then summed.
fn normal_equations<const N: usize>(
    moved: &[Point3<f64>],
    found: &[Correspondence],
    target: &RegistrationTarget,
    normals: &[Vector3<f64>],
    params: &IcpParams,
    jacobian: impl Fn(&Point3<f64>, &Vector3<f64>) -> SVector<f64, N> + Sync + Send,
) -> (SMatrix<f64, N, N>, SVector<f64, N>) {
    let target_points = &target.cloud().points;
    fold_indices(
        found.len(),
        || (SMatrix::<f64, N, N>::zeros(), SVector::<f64, N>::zeros()),
        |(mut jtj, mut jtr), k| {
            let c = &found[k];
            let (p, n) = (&moved[c.source], &normals[c.target]);
            let r = (p - target_points[c.target]).dot(n);
            let w = params.kernel.weight(r);
            let j = jacobian(p, n);
            jtj.ger(w, &j, &j, 1.0);
            jtr.axpy(w * r, &j, 1.0);
            (jtj, jtr)
        },
        |(a, b), (c, d)| (a + c, b + d),
    )
}

/// Point-to-plane ICP of `source` onto `target` (which must carry normals), starting at
/// `initial_target_from_source`.
pub fn icp_point_to_plane(
    source: &[Point3<f64>],
    target: &RegistrationTarget,
    initial_target_from_source: &Isometry3<f64>,
    params: &IcpParams,
) -> GeometryResult<IcpResult> {
    let normals = target_normals(target)?;
    run_icp(
        source,
        target,
        initial_target_from_source,
        params,
        6,
        |moved, found| {
            let (jtj, jtr) = normal_equations(moved, found, target, normals, params, |p, n| {
                let pxn = p.coords.cross(n);
                Vector6::new(pxn.x, pxn.y, pxn.z, n.x, n.y, n.z)
            });
            let x = solve_normal_equations(jtj, -jtr, "point-to-plane ICP")?;
            let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(x[0], x[1], x[2]));
            Ok(Isometry3::from_parts(
                Translation3::new(x[3], x[4], x[5]),
                rotation,
            ))
        },
    )
}

/// Point-to-plane ICP over the translation alone: the rotation of
/// `initial_target_from_source` is kept, and the result differs from it by a translation in
/// the target frame.
pub fn icp_point_to_plane_translation(
    source: &[Point3<f64>],
    target: &RegistrationTarget,
    initial_target_from_source: &Isometry3<f64>,
    params: &IcpParams,
) -> GeometryResult<IcpResult> {
    let normals = target_normals(target)?;
    run_icp(
        source,
        target,
        initial_target_from_source,
        params,
        3,
        |moved, found| {
            let (ntn, ntr) = normal_equations(moved, found, target, normals, params, |_, n| *n);
            let t = solve_normal_equations(ntn, -ntr, "point-to-plane translation ICP")?;
            Ok(Isometry3::from_parts(
                Translation3::from(t),
                UnitQuaternion::identity(),
            ))
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::icp::{IcpConvergence, RobustKernel};
    use crate::geometry::kdtree::KdTree3;
    use crate::geometry::mesh_sampling::{TriangleMesh, add_gaussian_noise};
    use crate::geometry::normals::{
        NeighbourSearch, NormalOrientation, NormalParams, estimate_normals,
    };
    use crate::geometry::point_cloud::PointCloud;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The tracking set-up: a 5k-point object model sampled from the mesh, with PCA normals, as
    /// target; an independently sampled observation with 1 mm Gaussian noise as source.
    fn scene(
        mesh: &TriangleMesh,
        seed: u64,
        target_from_source: &Isometry3<f64>,
    ) -> (Vec<Point3<f64>>, RegistrationTarget) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let target = mesh.sample_surface(5000, &mut rng).unwrap().points;
        let tree = KdTree3::new(&target).unwrap();
        let normals = estimate_normals(
            &target,
            &tree,
            &NormalParams {
                search: NeighbourSearch::Hybrid {
                    radius: 0.01,
                    max_nn: 30,
                },
                orientation: NormalOrientation::AwayFromCentroid,
            },
        )
        .unwrap()
        .normals;
        let mut source: Vec<_> = mesh.sample_surface(5000, &mut rng).unwrap().points;
        add_gaussian_noise(&mut source, 0.001, &mut rng).unwrap();
        let source = source
            .iter()
            .map(|p| target_from_source.inverse() * p)
            .collect();
        (
            source,
            RegistrationTarget::new(PointCloud::with_normals(target, normals).unwrap()).unwrap(),
        )
    }

    /// 20° about a random axis, 5 cm in a random direction.
    fn offset(rng: &mut impl Rng) -> Isometry3<f64> {
        let translation = unit(rng) * 0.05;
        Isometry3::new(translation, unit(rng) * 20f64.to_radians())
    }

    fn unit(rng: &mut impl Rng) -> Vector3<f64> {
        Vector3::new(
            rng.random::<f64>() - 0.5,
            rng.random::<f64>() - 0.5,
            rng.random::<f64>() - 0.5,
        )
        .normalize()
    }

    #[test]
    fn recovers_20_degrees_5_cm_within_1_mm_and_0_2_degrees() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for (k, mesh) in [
            TriangleMesh::l_bracket(),
            TriangleMesh::mug(),
            TriangleMesh::l_bracket(),
        ]
        .iter()
        .enumerate()
        {
            let truth = offset(&mut rng);
            let (source, target) = scene(mesh, k as u64, &truth);
            let mut params = IcpParams::new(0.08);
            params.convergence = IcpConvergence::by_step(1e-7, 1e-7, 100);
            let coarse =
                icp_point_to_plane(&source, &target, &Isometry3::identity(), &params).unwrap();
            params.max_correspondence_distance = 0.01;
            let result =
                icp_point_to_plane(&source, &target, &coarse.target_from_source, &params).unwrap();
            let error = result.target_from_source.inverse() * truth;
            let (mm, deg) = (
                error.translation.vector.norm() * 1e3,
                error.rotation.angle().to_degrees(),
            );
            eprintln!(
                "case {k}: {mm:.3} mm, {deg:.3}°, {} + {} iterations",
                coarse.iterations, result.iterations
            );
            assert!(
                mm < 1.0 && deg < 0.2,
                "case {k}: {mm:.3} mm, {deg:.3}°, {result:?}"
            );
            assert!(
                result.fitness > 0.95 && result.inlier_rmse < 0.003,
                "{result:?}"
            );
        }
    }

    #[test]
    fn the_translation_alone_is_recovered_and_the_rotation_kept() {
        let truth = Isometry3::new(
            Vector3::new(0.012, -0.008, 0.005),
            Vector3::new(0.0, 0.15, 0.1),
        );
        let (source, target) = scene(&TriangleMesh::mug(), 3, &truth);
        let mut params = IcpParams::new(0.03);
        params.convergence = IcpConvergence::by_step(1e-7, 1e-7, 100);
        // Started at the true rotation and 2 cm off: the true translation, to noise.
        let start = Isometry3::from_parts(Translation3::new(0.0, 0.01, 0.02), truth.rotation);
        let result = icp_point_to_plane_translation(&source, &target, &start, &params).unwrap();
        assert_eq!(result.target_from_source.rotation, truth.rotation);
        let off = (result.target_from_source.translation.vector - truth.translation.vector).norm();
        assert!(off < 5e-4, "{off} m, {result:?}");
        // Started at the wrong rotation, the rotation stays wrong.
        let turned = Isometry3::from_parts(start.translation, UnitQuaternion::identity());
        let result = icp_point_to_plane_translation(&source, &target, &turned, &params).unwrap();
        assert_eq!(
            result.target_from_source.rotation,
            UnitQuaternion::identity()
        );
    }

    #[test]
    fn huber_kernel_keeps_accuracy() {
        let truth = Isometry3::new(Vector3::new(0.01, 0.0, 0.005), Vector3::new(0.0, 0.1, 0.05));
        let (source, target) = scene(&TriangleMesh::l_bracket(), 9, &truth);
        let mut params = IcpParams::new(0.03);
        params.kernel = RobustKernel::Huber { k: 0.002 };
        params.convergence.max_iterations = 60;
        let result = icp_point_to_plane(&source, &target, &Isometry3::identity(), &params).unwrap();
        let error = result.target_from_source.inverse() * truth;
        assert!(
            error.translation.vector.norm() < 1e-3 && error.rotation.angle().to_degrees() < 0.2,
            "{error:?}"
        );
    }

    #[test]
    fn refuses_a_target_without_normals() {
        let cloud = PointCloud::new(
            (0..10)
                .map(|i| Point3::new(i as f64, (i * i) as f64, 0.0))
                .collect(),
        );
        let target = RegistrationTarget::new(cloud.clone()).unwrap();
        let err = icp_point_to_plane(
            &cloud.points,
            &target,
            &Isometry3::identity(),
            &IcpParams::new(1.0),
        );
        assert!(matches!(err, Err(GeometryError::EmptyInput { .. })));
    }

    #[test]
    fn a_plane_sliding_on_a_plane_does_not_fail() {
        let pts: Vec<_> = (0..400)
            .map(|i| Point3::new((i % 20) as f64 * 0.01, (i / 20) as f64 * 0.01, 0.0))
            .collect();
        let normals = vec![Vector3::z(); pts.len()];
        let target =
            RegistrationTarget::new(PointCloud::with_normals(pts.clone(), normals).unwrap())
                .unwrap();
        let source: Vec<_> = pts
            .iter()
            .map(|p| p + Vector3::new(0.0, 0.0, 0.003))
            .collect();
        let result = icp_point_to_plane(
            &source,
            &target,
            &Isometry3::identity(),
            &IcpParams::new(0.05),
        )
        .unwrap();
        assert!(
            (result.target_from_source.translation.z + 0.003).abs() < 1e-9,
            "{result:?}"
        );
    }
}
