//! Table-plane segmentation for tabletop scenes (Rusu et al. 2009, "Close-range scene
//! segmentation": dominant plane by RANSAC, objects as the points above it) — the classical
//! stand-in for the paper's SAM-Track masks, followed by Euclidean clustering.

use nalgebra::Point3;

use super::error::{GeometryError, GeometryResult};
use super::point_cloud::check_points;
use super::ransac::{Plane, RansacParams, fit_plane_ransac};

/// Parameters of [`segment_table_plane`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TablePlaneParams {
    /// RANSAC over point-to-plane distances (threshold ≈ 1 cm for a depth camera at 1 m).
    pub ransac: RansacParams,
    /// A point this far (metres) above the plane, or farther, belongs to an object.
    pub min_height: f64,
    /// Points higher than this above the plane are ignored (walls, the robot).
    pub max_height: f64,
    /// A point on the objects' side of the table, e.g. the camera centre in the cloud's frame:
    /// the plane normal is turned toward it.
    pub viewpoint: Point3<f64>,
}

/// The table plane (normal toward the viewpoint), its inliers, and the points above it.
#[derive(Debug, Clone, PartialEq)]
pub struct TablePlane {
    pub plane: Plane,
    pub inliers: Vec<usize>,
    pub objects: Vec<usize>,
}

/// Finds the dominant plane of `points` and the points standing on it.
pub fn segment_table_plane(
    points: &[Point3<f64>],
    params: &TablePlaneParams,
) -> GeometryResult<TablePlane> {
    check_points(points, "table plane")?;
    if !(params.min_height.is_finite() && params.min_height >= 0.0) {
        return Err(GeometryError::InvalidParameter {
            name: "min_height",
            value: params.min_height,
            expected: "a finite, non-negative height",
        });
    }
    if params.max_height.is_nan() || params.max_height <= params.min_height {
        return Err(GeometryError::InvalidParameter {
            name: "max_height",
            value: params.max_height,
            expected: "a height above min_height",
        });
    }
    let fit = fit_plane_ransac(points, &params.ransac)?;
    let plane = if fit.plane.signed_distance(&params.viewpoint) < 0.0 {
        fit.plane.flipped()
    } else {
        fit.plane
    };
    let objects = (0..points.len())
        .filter(|&i| {
            let h = plane.signed_distance(&points[i]);
            h >= params.min_height && h <= params.max_height
        })
        .collect();
    Ok(TablePlane {
        plane,
        inliers: fit.inliers,
        objects,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::euclidean_clustering::{ClusteringParams, euclidean_clusters};
    use crate::geometry::mesh_sampling::{TriangleMesh, add_gaussian_noise};
    use approx::assert_relative_eq;
    use nalgebra::{Isometry3, Vector3};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A 1 m × 1 m table at z = 0.7 seen by a camera above it, with two objects on it.
    fn scene() -> (Vec<Point3<f64>>, usize) {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut pts: Vec<_> = (0..4000)
            .map(|_| Point3::new(rng.random::<f64>() - 0.5, rng.random::<f64>() - 0.5, 0.7))
            .collect();
        add_gaussian_noise(&mut pts, 0.002, &mut rng).unwrap();
        let table = pts.len();
        let mug = TriangleMesh::mug().transformed(&Isometry3::translation(0.2, 0.1, 0.751));
        let bracket =
            TriangleMesh::l_bracket().transformed(&Isometry3::translation(-0.2, -0.1, 0.711));
        for mesh in [mug, bracket] {
            pts.extend(
                mesh.sample_surface(800, &mut rng)
                    .unwrap()
                    .points
                    .into_iter()
                    .filter(|p| p.z > 0.715),
            );
        }
        (pts, table)
    }

    #[test]
    fn finds_the_table_and_two_objects() {
        let (pts, table) = scene();
        let params = TablePlaneParams {
            ransac: RansacParams {
                inlier_threshold: 0.008,
                seed: 1,
                ..RansacParams::default()
            },
            min_height: 0.015,
            max_height: 0.5,
            viewpoint: Point3::new(0.0, 0.0, 1.5),
        };
        let seg = segment_table_plane(&pts, &params).unwrap();
        assert_relative_eq!(seg.plane.normal, Vector3::z(), epsilon = 1e-2);
        assert_relative_eq!(seg.plane.offset, -0.7, epsilon = 1e-3);
        assert!(seg.inliers.iter().filter(|&&i| i < table).count() > table * 99 / 100);
        assert!(seg.objects.iter().all(|&i| i >= table));
        let above: Vec<_> = seg.objects.iter().map(|&i| pts[i]).collect();
        let clusters = euclidean_clusters(
            &above,
            &ClusteringParams {
                tolerance: 0.02,
                min_size: 50,
                max_size: 10_000,
            },
        )
        .unwrap();
        assert_eq!(clusters.len(), 2);
    }

    #[test]
    fn refuses_bad_input() {
        let params = TablePlaneParams {
            ransac: RansacParams::default(),
            min_height: 0.01,
            max_height: 0.5,
            viewpoint: Point3::origin(),
        };
        assert!(matches!(
            segment_table_plane(&[], &params),
            Err(GeometryError::EmptyInput { .. })
        ));
        let line: Vec<_> = (0..10).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        assert!(matches!(
            segment_table_plane(&line, &params),
            Err(GeometryError::NoConsensus { .. })
        ));
        assert!(
            segment_table_plane(
                &line,
                &TablePlaneParams {
                    max_height: 0.0,
                    ..params
                }
            )
            .is_err()
        );
        assert!(
            segment_table_plane(
                &line,
                &TablePlaneParams {
                    min_height: f64::NAN,
                    ..params
                }
            )
            .is_err()
        );
    }
}
