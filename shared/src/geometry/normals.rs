//! Normal estimation by local PCA (Hoppe et al. 1992, §3.2): the normal at a point is the
//! eigenvector of the smallest eigenvalue of its neighbourhood's covariance, and the surface
//! variation ("curvature", Pauly et al. 2002 eq. 4) is `λ_min / (λ_0 + λ_1 + λ_2)`.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};

use super::error::{GeometryError, GeometryResult};
use super::kdtree::{KdTree3, Neighbour};
use super::parallel::map_indices;
use super::point_cloud::{centroid, check_points};

/// Which neighbours form the local neighbourhood of a point (the point itself included).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NeighbourSearch {
    /// The `k` nearest points.
    Knn(usize),
    /// All points within `radius` metres.
    Radius(f64),
    /// At most `max_nn` nearest points within `radius` metres (Open3D's `KDTreeSearchParamHybrid`).
    Hybrid { radius: f64, max_nn: usize },
}

impl NeighbourSearch {
    /// Refuses a zero count or a non-positive radius.
    pub fn check(&self) -> GeometryResult<()> {
        let bad_radius = |r: f64| !(r.is_finite() && r > 0.0);
        match *self {
            Self::Knn(0) | Self::Hybrid { max_nn: 0, .. } => Err(GeometryError::InvalidParameter {
                name: "neighbour count",
                value: 0.0,
                expected: "at least 1",
            }),
            Self::Radius(radius) | Self::Hybrid { radius, .. } if bad_radius(radius) => {
                Err(GeometryError::InvalidParameter {
                    name: "radius",
                    value: radius,
                    expected: "a finite, positive radius",
                })
            }
            _ => Ok(()),
        }
    }

    /// The neighbours of `query` in `tree`, closest first.
    pub fn search(&self, tree: &KdTree3, query: &Point3<f64>) -> Vec<Neighbour> {
        match *self {
            Self::Knn(k) => tree.knn(query, k),
            Self::Radius(radius) => tree.within(query, radius),
            Self::Hybrid { radius, max_nn } => tree.knn_within(query, max_nn, radius),
        }
    }
}

/// How the sign of each normal is chosen (PCA gives it only up to sign).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NormalOrientation {
    /// The sign the eigen solver gives.
    Unoriented,
    /// Each normal points toward this viewpoint (a camera centre).
    TowardViewpoint(Point3<f64>),
    /// Each normal points away from the centroid of the cloud: outward on closed, roughly convex
    /// objects, and unchanged by moving the cloud, which descriptors such as FPFH need.
    AwayFromCentroid,
    /// Hoppe et al. 1992 §3.3: signs propagated along a minimum spanning tree of the k-NN graph
    /// with edge cost `1 - |n_i · n_j|`; each tree is seeded at its highest point, normal +z.
    ConsistentTangentPlane { k: usize },
}

/// Parameters of [`estimate_normals`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalParams {
    pub search: NeighbourSearch,
    pub orientation: NormalOrientation,
}

/// Unit normals and surface variation, one per input point.
#[derive(Debug, Clone, PartialEq)]
pub struct NormalEstimate {
    pub normals: Vec<Vector3<f64>>,
    /// `λ_min / Σλ` in `[0, 1/3]`: 0 on a plane, 1/3 for isotropic scatter.
    pub curvature: Vec<f64>,
}

/// Fewer neighbours than this do not define a plane; such a point takes its 3 nearest.
const MIN_NEIGHBOURS: usize = 3;

/// Normals and curvature of `points` by PCA over each point's neighbourhood. `tree` must index
/// `points` (build it once with [`KdTree3::new`] and share it between kernels).
///
/// A neighbourhood with no spread (coincident points) gets the normal +z and curvature 0,
/// as Open3D does.
pub fn estimate_normals(
    points: &[Point3<f64>],
    tree: &KdTree3,
    params: &NormalParams,
) -> GeometryResult<NormalEstimate> {
    check_points(points, "normal estimation")?;
    params.search.check()?;
    if tree.len() != points.len() {
        return Err(GeometryError::LengthMismatch {
            what: "normal estimation tree",
            left: points.len(),
            right: tree.len(),
        });
    }
    if points.len() < MIN_NEIGHBOURS {
        return Err(GeometryError::TooFewPoints {
            what: "normal estimation",
            found: points.len(),
            required: MIN_NEIGHBOURS,
        });
    }
    let per_point = map_indices(points.len(), |i| {
        let mut hood = params.search.search(tree, &points[i]);
        if hood.len() < MIN_NEIGHBOURS {
            hood = tree.knn(&points[i], MIN_NEIGHBOURS);
        }
        pca_normal(points, &hood)
    });
    let (mut normals, curvature): (Vec<_>, Vec<_>) = per_point.into_iter().unzip();
    match params.orientation {
        NormalOrientation::Unoriented => {}
        NormalOrientation::TowardViewpoint(viewpoint) => {
            orient_toward(points, &mut normals, |p| viewpoint - p)
        }
        NormalOrientation::AwayFromCentroid => {
            let center = centroid(points).ok_or(GeometryError::EmptyInput {
                what: "normal estimation",
            })?;
            orient_toward(points, &mut normals, |p| p - center);
        }
        NormalOrientation::ConsistentTangentPlane { k } => {
            NeighbourSearch::Knn(k).check()?;
            orient_consistent(points, tree, &mut normals, k);
        }
    }
    Ok(NormalEstimate { normals, curvature })
}

/// Smallest-eigenvalue eigenvector and surface variation of the neighbourhood's covariance.
fn pca_normal(points: &[Point3<f64>], hood: &[Neighbour]) -> (Vector3<f64>, f64) {
    let n = hood.len() as f64;
    let mean = hood
        .iter()
        .fold(Vector3::zeros(), |s, h| s + points[h.index].coords)
        / n;
    let covariance = hood.iter().fold(Matrix3::zeros(), |c, h| {
        let d = points[h.index].coords - mean;
        c + d * d.transpose()
    }) / n;
    let eigen = SymmetricEigen::new(covariance);
    let (min_index, _) = eigen.eigenvalues.argmin();
    let lambda = eigen.eigenvalues.map(|l| l.max(0.0));
    let total = lambda.sum();
    if total <= f64::MIN_POSITIVE {
        return (Vector3::z(), 0.0);
    }
    let normal = eigen.eigenvectors.column(min_index).normalize();
    (normal, lambda[min_index] / total)
}

fn orient_toward(
    points: &[Point3<f64>],
    normals: &mut [Vector3<f64>],
    direction: impl Fn(&Point3<f64>) -> Vector3<f64>,
) {
    for (p, n) in points.iter().zip(normals.iter_mut()) {
        if n.dot(&direction(p)) < 0.0 {
            *n = -*n;
        }
    }
}

/// Prim's algorithm over the symmetric k-NN graph, flipping each child to agree with its parent.
fn orient_consistent(
    points: &[Point3<f64>],
    tree: &KdTree3,
    normals: &mut [Vector3<f64>],
    k: usize,
) {
    let mut adjacency: Vec<Vec<usize>> = map_indices(points.len(), |i| {
        tree.knn(&points[i], k + 1)
            .into_iter()
            .map(|n| n.index)
            .filter(|&j| j != i)
            .collect()
    });
    for i in 0..points.len() {
        for a in 0..adjacency[i].len() {
            let j = adjacency[i][a];
            if !adjacency[j].contains(&i) {
                adjacency[j].push(i);
            }
        }
    }
    let mut visited = vec![false; points.len()];
    let mut by_height: Vec<usize> = (0..points.len()).collect();
    by_height.sort_by(|&a, &b| points[b].z.total_cmp(&points[a].z).then(a.cmp(&b)));
    // Costs in [0, 1] are compared as integers to get a total order in the heap.
    let cost = |a: &Vector3<f64>, b: &Vector3<f64>| ((1.0 - a.dot(b).abs()).max(0.0) * 1e12) as u64;
    for &seed in &by_height {
        if visited[seed] {
            continue;
        }
        if normals[seed].z < 0.0 {
            normals[seed] = -normals[seed];
        }
        let mut heap = BinaryHeap::new();
        heap.push(Reverse((0u64, seed, seed)));
        while let Some(Reverse((_, node, parent))) = heap.pop() {
            if visited[node] {
                continue;
            }
            visited[node] = true;
            if normals[node].dot(&normals[parent]) < 0.0 {
                normals[node] = -normals[node];
            }
            for &next in &adjacency[node] {
                if !visited[next] {
                    heap.push(Reverse((cost(&normals[node], &normals[next]), next, node)));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn plane_grid(normal_tilt: f64) -> Vec<Point3<f64>> {
        // Points on z = tilt * x over a 20 x 20 grid.
        (0..400)
            .map(|i| {
                let (x, y) = ((i % 20) as f64 * 0.01, (i / 20) as f64 * 0.01);
                Point3::new(x, y, normal_tilt * x)
            })
            .collect()
    }

    fn params(search: NeighbourSearch, orientation: NormalOrientation) -> NormalParams {
        NormalParams {
            search,
            orientation,
        }
    }

    #[test]
    fn plane_normal_is_hand_checkable() {
        // z = x  =>  normal ∝ (-1, 0, 1).
        let pts = plane_grid(1.0);
        let tree = KdTree3::new(&pts).unwrap();
        let est = estimate_normals(
            &pts,
            &tree,
            &params(
                NeighbourSearch::Knn(10),
                NormalOrientation::TowardViewpoint(Point3::new(0.0, 0.0, 10.0)),
            ),
        )
        .unwrap();
        let expected = Vector3::new(-1.0, 0.0, 1.0).normalize();
        for (n, c) in est.normals.iter().zip(&est.curvature) {
            assert_relative_eq!(*n, expected, epsilon = 1e-9);
            assert!(*c < 1e-12);
        }
    }

    #[test]
    fn sphere_normals_are_radial_and_oriented() {
        let pts: Vec<Point3<f64>> = (0..2000)
            .map(|i| {
                // Fibonacci sphere of radius 0.1.
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / 2000.0;
                let phi = i as f64 * std::f64::consts::PI * (3.0 - 5f64.sqrt());
                let r = (1.0 - z * z).sqrt();
                Point3::new(0.1 * r * phi.cos(), 0.1 * r * phi.sin(), 0.1 * z)
            })
            .collect();
        let tree = KdTree3::new(&pts).unwrap();
        for orientation in [
            NormalOrientation::AwayFromCentroid,
            NormalOrientation::ConsistentTangentPlane { k: 8 },
        ] {
            let est = estimate_normals(
                &pts,
                &tree,
                &params(
                    NeighbourSearch::Hybrid {
                        radius: 0.02,
                        max_nn: 30,
                    },
                    orientation,
                ),
            )
            .unwrap();
            for (p, n) in pts.iter().zip(&est.normals) {
                assert!(
                    n.dot(&p.coords.normalize()) > 0.99,
                    "{orientation:?}: {n:?} at {p:?}"
                );
            }
            assert!(est.curvature.iter().all(|&c| c > 0.0 && c < 0.05));
        }
    }

    #[test]
    fn coincident_neighbourhood_gets_the_documented_default() {
        let pts = vec![Point3::new(1.0, 1.0, 1.0); 5];
        let tree = KdTree3::new(&pts).unwrap();
        let est = estimate_normals(
            &pts,
            &tree,
            &params(NeighbourSearch::Radius(0.1), NormalOrientation::Unoriented),
        )
        .unwrap();
        assert!(est.normals.iter().all(|n| *n == Vector3::z()));
        assert!(est.curvature.iter().all(|&c| c == 0.0));
    }

    #[test]
    fn refuses_bad_input() {
        let pts = plane_grid(0.0);
        let tree = KdTree3::new(&pts).unwrap();
        let p = |s| params(s, NormalOrientation::Unoriented);
        assert!(matches!(
            estimate_normals(&[], &tree, &p(NeighbourSearch::Knn(5))),
            Err(GeometryError::EmptyInput { .. })
        ));
        let mut nan = pts.clone();
        nan[3].y = f64::NAN;
        assert!(matches!(
            estimate_normals(&nan, &tree, &p(NeighbourSearch::Knn(5))),
            Err(GeometryError::NonFinite { index: 3, .. })
        ));
        assert!(matches!(
            estimate_normals(&pts[..10], &tree, &p(NeighbourSearch::Knn(5))),
            Err(GeometryError::LengthMismatch { .. })
        ));
        assert!(estimate_normals(&pts, &tree, &p(NeighbourSearch::Knn(0))).is_err());
        assert!(estimate_normals(&pts, &tree, &p(NeighbourSearch::Radius(-1.0))).is_err());
        assert!(
            estimate_normals(
                &pts,
                &tree,
                &p(NeighbourSearch::Hybrid {
                    radius: f64::NAN,
                    max_nn: 3
                })
            )
            .is_err()
        );
        let two = &pts[..2];
        let small = KdTree3::new(two).unwrap();
        assert!(matches!(
            estimate_normals(two, &small, &p(NeighbourSearch::Knn(5))),
            Err(GeometryError::TooFewPoints { .. })
        ));
    }
}
