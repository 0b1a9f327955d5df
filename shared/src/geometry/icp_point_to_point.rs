//! Point-to-point ICP (Besl & McKay 1992): each step is the weighted Kabsch fit of the current
//! correspondences, weights from the robust kernel of the point distances (IRLS).

use nalgebra::{Isometry3, Point3};

use super::error::GeometryResult;
use super::icp::{IcpParams, IcpResult, RegistrationTarget, run_icp};
use super::kabsch::fit_rigid;

/// Point-to-point ICP of `source` onto `target`, starting at `initial_target_from_source`.
pub fn icp_point_to_point(
    source: &[Point3<f64>],
    target: &RegistrationTarget,
    initial_target_from_source: &Isometry3<f64>,
    params: &IcpParams,
) -> GeometryResult<IcpResult> {
    let target_points = &target.cloud().points;
    run_icp(
        source,
        target,
        initial_target_from_source,
        params,
        3,
        |moved, found| {
            let a: Vec<_> = found.iter().map(|c| moved[c.source]).collect();
            let b: Vec<_> = found.iter().map(|c| target_points[c.target]).collect();
            let w: Vec<_> = found
                .iter()
                .map(|c| params.kernel.weight(c.distance_sq.sqrt()))
                .collect();
            fit_rigid(&a, &b, Some(&w))
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::error::GeometryError;
    use crate::geometry::icp::RobustKernel;
    use crate::geometry::mesh_sampling::TriangleMesh;
    use crate::geometry::point_cloud::PointCloud;
    use nalgebra::Vector3;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn rotation_deg(t: &Isometry3<f64>) -> f64 {
        t.rotation.angle().to_degrees()
    }

    #[test]
    fn recovers_a_small_known_transform_exactly() {
        // Same points on both sides: the answer is exact.
        let cloud = TriangleMesh::l_bracket()
            .sample_surface(2000, &mut ChaCha8Rng::seed_from_u64(1))
            .unwrap();
        let target = RegistrationTarget::new(cloud.clone()).unwrap();
        let target_from_source = Isometry3::new(
            Vector3::new(0.004, -0.003, 0.002),
            Vector3::new(0.02, -0.03, 0.04),
        );
        let source: Vec<_> = cloud
            .points
            .iter()
            .map(|p| target_from_source.inverse() * p)
            .collect();
        let mut params = IcpParams::new(0.02);
        params.convergence.max_iterations = 100;
        let result = icp_point_to_point(&source, &target, &Isometry3::identity(), &params).unwrap();
        let error = result.target_from_source.inverse() * target_from_source;
        assert!(error.translation.vector.norm() < 1e-6, "{error:?}");
        assert!(rotation_deg(&error) < 1e-4);
        assert!(result.converged && result.fitness > 0.999 && result.inlier_rmse < 1e-6);
    }

    #[test]
    fn robust_kernels_resist_outliers() {
        let cloud = TriangleMesh::mug()
            .sample_surface(2000, &mut ChaCha8Rng::seed_from_u64(2))
            .unwrap();
        let target = RegistrationTarget::new(cloud.clone()).unwrap();
        let target_from_source = Isometry3::new(
            Vector3::new(0.003, 0.0, -0.002),
            Vector3::new(0.0, 0.03, 0.0),
        );
        let mut source: Vec<_> = cloud
            .points
            .iter()
            .map(|p| target_from_source.inverse() * p)
            .collect();
        // 10% of the source pushed 8 mm off along +x: outliers within the correspondence distance.
        for p in source.iter_mut().step_by(10) {
            p.x += 0.008;
        }
        let mut params = IcpParams::new(0.02);
        params.convergence.max_iterations = 100;
        let plain = icp_point_to_point(&source, &target, &Isometry3::identity(), &params).unwrap();
        params.kernel = RobustKernel::Tukey { k: 0.004 };
        let robust = icp_point_to_point(&source, &target, &Isometry3::identity(), &params).unwrap();
        let err = |r: &IcpResult| {
            (r.target_from_source.inverse() * target_from_source)
                .translation
                .vector
                .norm()
        };
        assert!(
            err(&robust) < 0.5 * err(&plain),
            "robust {} plain {}",
            err(&robust),
            err(&plain)
        );
    }

    #[test]
    fn refuses_bad_input() {
        let cloud = PointCloud::new(vec![
            Point3::origin(),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ]);
        let target = RegistrationTarget::new(cloud.clone()).unwrap();
        let params = IcpParams::new(0.1);
        let id = Isometry3::identity();
        assert!(matches!(
            icp_point_to_point(&[], &target, &id, &params),
            Err(GeometryError::EmptyInput { .. })
        ));
        let nan = [Point3::new(f64::NAN, 0.0, 0.0)];
        assert!(matches!(
            icp_point_to_point(&nan, &target, &id, &params),
            Err(GeometryError::NonFinite { .. })
        ));
        let far: Vec<_> = cloud
            .points
            .iter()
            .map(|p| p + Vector3::new(10.0, 0.0, 0.0))
            .collect();
        assert!(matches!(
            icp_point_to_point(&far, &target, &id, &params),
            Err(GeometryError::TooFewPoints { found: 0, .. })
        ));
        let bad = IcpParams::new(-1.0);
        assert!(matches!(
            icp_point_to_point(&cloud.points, &target, &id, &bad),
            Err(GeometryError::InvalidParameter { .. })
        ));
    }
}
