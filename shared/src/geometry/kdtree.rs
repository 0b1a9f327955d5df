//! k-d tree neighbour queries over a fixed 3-D point set (`kiddo`'s immutable tree).

use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;

use super::error::{GeometryError, GeometryResult};
use super::point_cloud::check_points;

/// One neighbour: index into the indexed point set, and its squared distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    pub index: usize,
    pub distance_sq: f64,
}

/// A k-d tree built once over a point set, then queried many times.
pub struct KdTree3 {
    tree: ImmutableKdTree<f64, 3>,
    len: usize,
}

impl std::fmt::Debug for KdTree3 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KdTree3").field("len", &self.len).finish()
    }
}

impl KdTree3 {
    /// Builds the tree; refuses an empty or non-finite point set.
    pub fn new(points: &[Point3<f64>]) -> GeometryResult<Self> {
        check_points(points, "k-d tree")?;
        let entries: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree =
            ImmutableKdTree::new_from_slice(&entries).map_err(|_| GeometryError::Degenerate {
                what: "k-d tree",
                reason: "construction failed",
            })?;
        Ok(Self {
            tree,
            len: points.len(),
        })
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The nearest indexed point to `query`.
    pub fn nearest(&self, query: &Point3<f64>) -> Neighbour {
        let q = [query.x, query.y, query.z];
        let hit = self
            .tree
            .query(&q)
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        Neighbour {
            index: hit.item as usize,
            distance_sq: hit.distance,
        }
    }

    /// The `k` nearest indexed points, closest first (fewer when the set is smaller).
    pub fn knn(&self, query: &Point3<f64>, k: usize) -> Vec<Neighbour> {
        let Some(k) = NonZeroUsize::new(k.min(self.len)) else {
            return Vec::new();
        };
        let q = [query.x, query.y, query.z];
        self.tree
            .query(&q)
            .nearest_n::<SquaredEuclidean<f64>>(k)
            .execute()
            .into_iter()
            .map(|r| Neighbour {
                index: r.item as usize,
                distance_sq: r.distance,
            })
            .collect()
    }

    /// All indexed points within `radius` (metres) of `query`, closest first.
    pub fn within(&self, query: &Point3<f64>, radius: f64) -> Vec<Neighbour> {
        let q = [query.x, query.y, query.z];
        self.tree
            .query(&q)
            .within::<SquaredEuclidean<f64>>(radius * radius)
            .execute()
            .into_iter()
            .map(|r| Neighbour {
                index: r.item as usize,
                distance_sq: r.distance,
            })
            .collect()
    }

    /// At most `k` nearest indexed points within `radius` of `query` (hybrid search), closest first.
    pub fn knn_within(&self, query: &Point3<f64>, k: usize, radius: f64) -> Vec<Neighbour> {
        let mut hits = self.knn(query, k);
        hits.retain(|n| n.distance_sq <= radius * radius);
        hits
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Vec<Point3<f64>> {
        let mut pts = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                for k in 0..10 {
                    pts.push(Point3::new(i as f64, j as f64, k as f64));
                }
            }
        }
        pts
    }

    #[test]
    fn nearest_matches_brute_force() {
        let pts = grid();
        let tree = KdTree3::new(&pts).expect("tree");
        let q = Point3::new(3.2, 7.9, 0.4);
        let hit = tree.nearest(&q);
        assert_eq!(pts[hit.index], Point3::new(3.0, 8.0, 0.0));
        approx::assert_relative_eq!(hit.distance_sq, 0.04 + 0.01 + 0.16, epsilon = 1e-12);
    }

    #[test]
    fn knn_and_radius_agree_with_brute_force() {
        let pts = grid();
        let tree = KdTree3::new(&pts).expect("tree");
        let q = Point3::new(4.5, 4.5, 4.5);
        let knn = tree.knn(&q, 8);
        assert_eq!(knn.len(), 8);
        assert!(knn.iter().all(|n| (n.distance_sq - 0.75).abs() < 1e-12));
        let mut brute: Vec<usize> = (0..pts.len())
            .filter(|&i| (pts[i] - q).norm() <= 1.5)
            .collect();
        let mut within: Vec<usize> = tree.within(&q, 1.5).iter().map(|n| n.index).collect();
        brute.sort_unstable();
        within.sort_unstable();
        assert_eq!(brute, within);
        assert!(tree.knn_within(&q, 100, 0.9).len() == 8);
    }

    #[test]
    fn refuses_empty_and_nan() {
        assert!(matches!(
            KdTree3::new(&[]),
            Err(GeometryError::EmptyInput { .. })
        ));
        let bad = [Point3::new(0.0, f64::NAN, 0.0)];
        assert!(matches!(
            KdTree3::new(&bad),
            Err(GeometryError::NonFinite { index: 0, .. })
        ));
    }
}
