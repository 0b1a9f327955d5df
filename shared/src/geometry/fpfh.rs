//! Fast Point Feature Histograms (Rusu, Blodow & Beetz 2009, "Fast Point Feature Histograms
//! (FPFH) for 3D registration"), in the form Open3D computes them so the two can be compared.
//!
//! For a point pair the Darboux frame `u = n_s, v = u × d/|d|, w = u × v` (Rusu 2009 eq. 1–3,
//! source chosen as the point whose normal makes the smaller angle with the line) gives the
//! angles `α = v · n_t`, `φ = u · d/|d|`, `θ = atan2(w · n_t, u · n_t)`. Each is binned into 11
//! bins; the Simplified PFH (SPFH) of a point is the three 11-bin histograms over its radius
//! neighbours (33 values, each sub-histogram summing to 100). FPFH (eq. 4) adds the neighbours'
//! SPFH weighted by `1 / ω_k` — Open3D uses the squared distance as `ω_k` and renormalises each
//! sub-histogram to 100 before adding the point's own SPFH.

use nalgebra::{Point3, Vector3};

use super::error::{GeometryError, GeometryResult};
use super::kdtree::{KdTree3, Neighbour};
use super::parallel::map_indices;
use super::point_cloud::PointCloud;

/// Length of an FPFH descriptor: 3 angles × 11 bins.
pub const FPFH_DIM: usize = 33;
const BINS: usize = 11;

/// One FPFH descriptor.
pub type FpfhFeature = [f64; FPFH_DIM];

/// Neighbourhood of the histograms (Open3D `KDTreeSearchParamHybrid(radius, max_nn)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FpfhParams {
    pub radius: f64,
    pub max_neighbours: usize,
}

/// Pair features `(θ, α, φ, |d|)` of Rusu 2009 eq. 1–3 (Open3D `ComputePairFeatures`);
/// `None` for coincident points or a normal parallel to the line.
fn pair_features(
    p1: &Point3<f64>,
    n1: &Vector3<f64>,
    p2: &Point3<f64>,
    n2: &Vector3<f64>,
) -> Option<[f64; 3]> {
    let mut d = p2 - p1;
    let dist = d.norm();
    if dist == 0.0 {
        return None;
    }
    let (angle1, angle2) = (n1.dot(&d) / dist, n2.dot(&d) / dist);
    // Source = the point whose normal makes the smaller angle with the line (acos(|a1|) >
    // acos(|a2|) ⇔ |a1| < |a2|). On a tie — equal normals, common on flat patches — rounding
    // would decide the sign of φ, so the query point stays the source (Open3D swaps on any
    // rounding difference).
    let (u, n_t, phi) = if angle1.abs() < angle2.abs() - 1e-12 {
        d = -d;
        (n2, n1, -angle2)
    } else {
        (n1, n2, angle1)
    };
    let v = d.cross(u);
    let v_norm = v.norm();
    if v_norm == 0.0 {
        return None;
    }
    let v = v / v_norm;
    let w = u.cross(&v);
    let alpha = v.dot(n_t);
    let theta = w.dot(n_t).atan2(u.dot(n_t));
    Some([theta, alpha, phi])
}

fn bin(value: f64, lo: f64, hi: f64) -> usize {
    (((value - lo) / (hi - lo) * BINS as f64).floor().max(0.0) as usize).min(BINS - 1)
}

/// FPFH of every point of `cloud` (which needs normals); `tree` must index `cloud.points`.
pub fn compute_fpfh(
    cloud: &PointCloud,
    tree: &KdTree3,
    params: &FpfhParams,
) -> GeometryResult<Vec<FpfhFeature>> {
    cloud.check("FPFH")?;
    let normals = cloud.normals.as_ref().ok_or(GeometryError::EmptyInput {
        what: "FPFH normals",
    })?;
    if tree.len() != cloud.len() {
        return Err(GeometryError::LengthMismatch {
            what: "FPFH tree",
            left: cloud.len(),
            right: tree.len(),
        });
    }
    if !(params.radius.is_finite() && params.radius > 0.0) {
        return Err(GeometryError::InvalidParameter {
            name: "FPFH radius",
            value: params.radius,
            expected: "a finite, positive radius",
        });
    }
    if params.max_neighbours < 2 {
        return Err(GeometryError::InvalidParameter {
            name: "FPFH max_neighbours",
            value: params.max_neighbours as f64,
            expected: "at least 2 (the point and one neighbour)",
        });
    }
    let points = &cloud.points;
    let hoods: Vec<Vec<Neighbour>> = map_indices(points.len(), |i| {
        tree.knn_within(&points[i], params.max_neighbours, params.radius)
    });

    // SPFH: each neighbour pair adds 100 / (neighbours - 1) to one bin per angle.
    let spfh: Vec<FpfhFeature> = map_indices(points.len(), |i| {
        let mut h = [0.0; FPFH_DIM];
        let hood = &hoods[i];
        if hood.len() < 2 {
            return h;
        }
        let increment = 100.0 / (hood.len() - 1) as f64;
        for nb in hood.iter().filter(|nb| nb.index != i) {
            if let Some([theta, alpha, phi]) = pair_features(
                &points[i],
                &normals[i],
                &points[nb.index],
                &normals[nb.index],
            ) {
                h[bin(theta, -std::f64::consts::PI, std::f64::consts::PI)] += increment;
                h[BINS + bin(alpha, -1.0, 1.0)] += increment;
                h[2 * BINS + bin(phi, -1.0, 1.0)] += increment;
            }
        }
        h
    });

    // FPFH (Rusu 2009 eq. 4): own SPFH + distance-weighted neighbour SPFH, renormalised.
    Ok(map_indices(points.len(), |i| {
        let mut f = [0.0; FPFH_DIM];
        let mut sums = [0.0; 3];
        for nb in hoods[i]
            .iter()
            .filter(|nb| nb.index != i && nb.distance_sq > 0.0)
        {
            for (j, value) in spfh[nb.index].iter().enumerate() {
                let weighted = value / nb.distance_sq;
                sums[j / BINS] += weighted;
                f[j] += weighted;
            }
        }
        for (j, value) in f.iter_mut().enumerate() {
            let sum = sums[j / BINS];
            let scale = if sum != 0.0 { 100.0 / sum } else { 0.0 };
            *value = *value * scale + spfh[i][j];
        }
        f
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::mesh_sampling::{TriangleMesh, add_gaussian_noise};
    use crate::geometry::normals::{
        NeighbourSearch, NormalOrientation, NormalParams, estimate_normals,
    };
    use approx::assert_relative_eq;
    use nalgebra::{Isometry3, Vector3};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn pair_features_of_a_hand_worked_pair() {
        // Source at the origin with normal +z, target at +x with normal (0, -1, 1)/√2: d = x,
        // u = z, v = x × z = -y, w = z × -y = x; α = v·n_t = 1/√2, φ = u·d = 0,
        // θ = atan2(w·n_t, u·n_t) = atan2(0, 1/√2) = 0.
        let n_t = Vector3::new(0.0, -1.0, 1.0).normalize();
        let f = pair_features(
            &Point3::origin(),
            &Vector3::z(),
            &Point3::new(1.0, 0.0, 0.0),
            &n_t,
        )
        .unwrap();
        assert_relative_eq!(f[0], 0.0, epsilon = 1e-12);
        assert_relative_eq!(f[1], std::f64::consts::FRAC_1_SQRT_2, epsilon = 1e-12);
        assert_relative_eq!(f[2], 0.0, epsilon = 1e-12);
        // The pair is ordered by the smaller normal-to-line angle: seen from the other end the
        // same α comes out.
        let g = pair_features(
            &Point3::new(1.0, 0.0, 0.0),
            &n_t,
            &Point3::origin(),
            &Vector3::z(),
        )
        .unwrap();
        assert_relative_eq!(g[1], f[1], epsilon = 1e-12);
        // A normal along the line leaves the Darboux frame undefined.
        assert!(
            pair_features(
                &Point3::origin(),
                &Vector3::x(),
                &Point3::new(1.0, 0.0, 0.0),
                &Vector3::x()
            )
            .is_none()
        );
        assert!(
            pair_features(
                &Point3::origin(),
                &Vector3::z(),
                &Point3::origin(),
                &Vector3::z()
            )
            .is_none()
        );
    }

    #[test]
    fn plane_gives_a_single_bin_per_angle() {
        // On a plane with equal normals all pairs give θ = 0, α = 0, φ = 0: bins 5, 16, 27.
        let pts: Vec<_> = (0..100)
            .map(|i| Point3::new((i % 10) as f64 * 0.01, (i / 10) as f64 * 0.01, 0.0))
            .collect();
        let cloud = PointCloud::with_normals(pts.clone(), vec![Vector3::z(); 100]).unwrap();
        let tree = KdTree3::new(&pts).unwrap();
        let f = compute_fpfh(
            &cloud,
            &tree,
            &FpfhParams {
                radius: 0.025,
                max_neighbours: 100,
            },
        )
        .unwrap();
        for h in &f {
            for (j, v) in h.iter().enumerate() {
                if [5, 16, 27].contains(&j) {
                    assert_relative_eq!(*v, 200.0, epsilon = 1e-9);
                } else {
                    assert_eq!(*v, 0.0);
                }
            }
        }
    }

    #[test]
    fn features_are_invariant_to_rigid_motion() {
        // Noisy points and PCA normals: exactly antiparallel normals (two faces of a plate)
        // would sit on the θ = ±π bin edge, where rounding decides the bin.
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut points = TriangleMesh::l_bracket()
            .sample_surface(1500, &mut rng)
            .unwrap()
            .points;
        add_gaussian_noise(&mut points, 0.0005, &mut rng).unwrap();
        let tree = KdTree3::new(&points).unwrap();
        let normal_params = NormalParams {
            search: NeighbourSearch::Knn(15),
            orientation: NormalOrientation::AwayFromCentroid,
        };
        let normals = estimate_normals(&points, &tree, &normal_params)
            .unwrap()
            .normals;
        let cloud = PointCloud::with_normals(points, normals).unwrap();
        let moved = cloud.transformed(&Isometry3::new(
            Vector3::new(0.3, -1.0, 2.0),
            Vector3::new(1.0, 2.0, -0.5),
        ));
        let params = FpfhParams {
            radius: 0.03,
            max_neighbours: 100,
        };
        let a = compute_fpfh(&cloud, &KdTree3::new(&cloud.points).unwrap(), &params).unwrap();
        let b = compute_fpfh(&moved, &KdTree3::new(&moved.points).unwrap(), &params).unwrap();
        // A value on a bin edge may land in either bin after the motion; such flips must stay
        // rare: mean L1 difference under 1 % of a descriptor's mass (600).
        let l1: f64 = a
            .iter()
            .zip(&b)
            .map(|(x, y)| {
                x.iter()
                    .zip(y.iter())
                    .map(|(u, v)| (u - v).abs())
                    .sum::<f64>()
            })
            .sum();
        assert!(
            l1 / (a.len() as f64) < 6.0,
            "mean L1 difference {}",
            l1 / a.len() as f64
        );
        assert!(
            a.iter().all(
                |h| (h.iter().sum::<f64>() - 600.0).abs() < 1e-6 || h.iter().all(|&v| v == 0.0)
            )
        );
    }

    #[test]
    fn refuses_bad_input() {
        let pts = vec![Point3::origin(), Point3::new(0.01, 0.0, 0.0)];
        let tree = KdTree3::new(&pts).unwrap();
        let params = FpfhParams {
            radius: 0.05,
            max_neighbours: 10,
        };
        let no_normals = PointCloud::new(pts.clone());
        assert!(matches!(
            compute_fpfh(&no_normals, &tree, &params),
            Err(GeometryError::EmptyInput { .. })
        ));
        let cloud = PointCloud::with_normals(pts.clone(), vec![Vector3::z(); 2]).unwrap();
        assert!(
            compute_fpfh(
                &cloud,
                &tree,
                &FpfhParams {
                    radius: 0.0,
                    ..params
                }
            )
            .is_err()
        );
        assert!(
            compute_fpfh(
                &cloud,
                &tree,
                &FpfhParams {
                    max_neighbours: 1,
                    ..params
                }
            )
            .is_err()
        );
        let other = KdTree3::new(&pts[..1]).unwrap();
        assert!(matches!(
            compute_fpfh(&cloud, &other, &params),
            Err(GeometryError::LengthMismatch { .. })
        ));
        let nan = PointCloud::with_normals(pts, vec![Vector3::new(f64::NAN, 0.0, 0.0); 2]).unwrap();
        assert!(matches!(
            compute_fpfh(&nan, &tree, &params),
            Err(GeometryError::NonFinite { .. })
        ));
    }
}
