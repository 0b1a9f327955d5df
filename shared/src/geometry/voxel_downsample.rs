//! Voxel-grid downsampling: one point per occupied voxel, at the centroid of the points in it
//! (as Open3D's `voxel_down_sample` and PCL's `VoxelGrid`). Normals, when present, are averaged
//! and renormalised. The output is in lexicographic voxel order (x, then y, then z), so it does
//! not depend on the input order or on the number of threads.

use nalgebra::{Point3, Vector3};

use super::error::{GeometryError, GeometryResult};
use super::point_cloud::PointCloud;

/// Voxel integer coordinates must stay well inside the exactly representable range of f64.
const MAX_VOXELS_PER_AXIS: f64 = (1u64 << 40) as f64;

/// The cloud reduced to the centroid of each occupied voxel of edge `voxel_size` (metres).
///
/// A voxel whose normals cancel out (sum of zero length) keeps the normal of its first point
/// in input order.
pub fn voxel_downsample(cloud: &PointCloud, voxel_size: f64) -> GeometryResult<PointCloud> {
    cloud.check("voxel downsample")?;
    if !(voxel_size.is_finite() && voxel_size > 0.0) {
        return Err(GeometryError::InvalidParameter {
            name: "voxel_size",
            value: voxel_size,
            expected: "a finite, positive edge length",
        });
    }
    let (lo, hi) = cloud.bounds().ok_or(GeometryError::EmptyInput {
        what: "voxel downsample",
    })?;
    if ((hi - lo) / voxel_size).amax() >= MAX_VOXELS_PER_AXIS {
        return Err(GeometryError::InvalidParameter {
            name: "voxel_size",
            value: voxel_size,
            expected: "an edge length giving fewer than 2^40 voxels per axis",
        });
    }
    let key = |p: &Point3<f64>| -> [u64; 3] {
        let v = (p - lo) / voxel_size;
        [v.x.floor() as u64, v.y.floor() as u64, v.z.floor() as u64]
    };
    let mut order: Vec<([u64; 3], usize)> = cloud
        .points
        .iter()
        .enumerate()
        .map(|(i, p)| (key(p), i))
        .collect();
    // (key, index) pairs are unique: the unstable sort is deterministic.
    #[cfg(feature = "parallel")]
    rayon::slice::ParallelSliceMut::par_sort_unstable(order.as_mut_slice());
    #[cfg(not(feature = "parallel"))]
    order.sort_unstable();

    let mut points = Vec::new();
    let mut normals = cloud.normals.as_ref().map(|_| Vec::new());
    let mut start = 0;
    while start < order.len() {
        let voxel = order[start].0;
        let end = start + order[start..].partition_point(|(k, _)| *k == voxel);
        let members = &order[start..end];
        let sum = members
            .iter()
            .fold(Vector3::zeros(), |s, &(_, i)| s + cloud.points[i].coords);
        points.push(Point3::from(sum / members.len() as f64));
        if let (Some(out), Some(input)) = (normals.as_mut(), cloud.normals.as_ref()) {
            let n_sum = members
                .iter()
                .fold(Vector3::zeros(), |s, &(_, i)| s + input[i]);
            let first = members
                .iter()
                .map(|&(_, i)| i)
                .min()
                .map_or(n_sum, |i| input[i]);
            out.push(n_sum.try_normalize(1e-12).unwrap_or(first));
        }
        start = end;
    }
    Ok(PointCloud { points, normals })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn centroid_per_voxel_in_lexicographic_order() {
        let cloud = PointCloud::new(vec![
            Point3::new(1.1, 0.1, 0.1),
            Point3::new(0.1, 0.1, 0.1),
            Point3::new(0.3, 0.3, 0.3),
            Point3::new(1.3, 0.3, 0.1),
            Point3::new(0.2, 0.9, 0.2),
        ]);
        let down = voxel_downsample(&cloud, 0.5).unwrap();
        assert_eq!(down.len(), 3);
        assert_relative_eq!(down.points[0], Point3::new(0.2, 0.2, 0.2), epsilon = 1e-12);
        assert_relative_eq!(down.points[1], Point3::new(0.2, 0.9, 0.2), epsilon = 1e-12);
        assert_relative_eq!(down.points[2], Point3::new(1.2, 0.2, 0.1), epsilon = 1e-12);
        assert!(down.normals.is_none());
    }

    #[test]
    fn output_does_not_depend_on_input_order() {
        let pts: Vec<Point3<f64>> = (0..1000)
            .map(|i| {
                Point3::new(
                    (i % 10) as f64 * 0.013,
                    (i / 10 % 10) as f64 * 0.017,
                    (i / 100) as f64 * 0.011,
                )
            })
            .collect();
        let mut reversed = pts.clone();
        reversed.reverse();
        let a = voxel_downsample(&PointCloud::new(pts), 0.03).unwrap();
        let b = voxel_downsample(&PointCloud::new(reversed), 0.03).unwrap();
        assert_eq!(a.len(), b.len());
        for (p, q) in a.points.iter().zip(&b.points) {
            assert_relative_eq!(p, q, epsilon = 1e-12);
        }
    }

    #[test]
    fn normals_are_averaged_and_renormalised() {
        let points = vec![
            Point3::new(0.1, 0.1, 0.1),
            Point3::new(0.2, 0.2, 0.2),
            Point3::new(5.0, 5.0, 5.0),
            Point3::new(5.05, 5.0, 5.0),
        ];
        let normals = vec![Vector3::x(), Vector3::y(), Vector3::z(), -Vector3::z()];
        let down =
            voxel_downsample(&PointCloud::with_normals(points, normals).unwrap(), 1.0).unwrap();
        let ns = down.normals.unwrap();
        assert_relative_eq!(
            ns[0],
            Vector3::new(1.0, 1.0, 0.0).normalize(),
            epsilon = 1e-12
        );
        assert_relative_eq!(ns[1], Vector3::z(), epsilon = 1e-12);
    }

    #[test]
    fn refuses_bad_input() {
        let ok = PointCloud::new(vec![Point3::origin()]);
        assert!(matches!(
            voxel_downsample(&PointCloud::default(), 0.1),
            Err(GeometryError::EmptyInput { .. })
        ));
        assert!(matches!(
            voxel_downsample(&PointCloud::new(vec![Point3::new(f64::NAN, 0.0, 0.0)]), 0.1),
            Err(GeometryError::NonFinite { index: 0, .. })
        ));
        for size in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                voxel_downsample(&ok, size),
                Err(GeometryError::InvalidParameter { .. })
            ));
        }
        let wide = PointCloud::new(vec![Point3::origin(), Point3::new(1e6, 0.0, 0.0)]);
        assert!(matches!(
            voxel_downsample(&wide, 1e-9),
            Err(GeometryError::InvalidParameter { .. })
        ));
    }
}
