//! Euclidean cluster extraction (Rusu 2009 PhD thesis §4.2, PCL `EuclideanClusterExtraction`):
//! region growing over radius neighbours — two points share a cluster when a chain of points
//! less than `tolerance` apart joins them.

use nalgebra::Point3;

use super::error::{GeometryError, GeometryResult};
use super::kdtree::KdTree3;
use super::point_cloud::check_points;

/// Parameters of [`euclidean_clusters`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClusteringParams {
    /// Largest gap (metres) inside a cluster.
    pub tolerance: f64,
    /// Clusters with fewer points are dropped (noise).
    pub min_size: usize,
    /// Clusters with more points are dropped, as PCL does (e.g. an unsegmented background).
    pub max_size: usize,
}

/// Clusters of `points` as index lists: each sorted ascending, the clusters by size
/// (largest first, ties by smallest index), so the output is deterministic.
pub fn euclidean_clusters(
    points: &[Point3<f64>],
    params: &ClusteringParams,
) -> GeometryResult<Vec<Vec<usize>>> {
    check_points(points, "Euclidean clustering")?;
    if !(params.tolerance.is_finite() && params.tolerance > 0.0) {
        return Err(GeometryError::InvalidParameter {
            name: "tolerance",
            value: params.tolerance,
            expected: "a finite, positive distance",
        });
    }
    if params.min_size > params.max_size || params.max_size == 0 {
        return Err(GeometryError::InvalidParameter {
            name: "max_size",
            value: params.max_size as f64,
            expected: "at least 1 and at least min_size",
        });
    }
    let tree = KdTree3::new(points)?;
    let mut visited = vec![false; points.len()];
    let mut clusters = Vec::new();
    for seed in 0..points.len() {
        if visited[seed] {
            continue;
        }
        visited[seed] = true;
        let mut cluster = vec![seed];
        let mut next = 0;
        while next < cluster.len() {
            let p = points[cluster[next]];
            next += 1;
            for nb in tree.within(&p, params.tolerance) {
                if !visited[nb.index] {
                    visited[nb.index] = true;
                    cluster.push(nb.index);
                }
            }
        }
        if (params.min_size..=params.max_size).contains(&cluster.len()) {
            cluster.sort_unstable();
            clusters.push(cluster);
        }
    }
    clusters.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    Ok(clusters)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn blob(center: Point3<f64>, n: usize) -> Vec<Point3<f64>> {
        (0..n)
            .map(|i| {
                center + Vector3::new((i % 5) as f64, (i / 5 % 5) as f64, (i / 25) as f64) * 0.005
            })
            .collect()
    }

    #[test]
    fn three_separated_blobs_and_one_stray_point() {
        let mut pts = blob(Point3::origin(), 125);
        pts.extend(blob(Point3::new(0.5, 0.0, 0.0), 50));
        pts.extend(blob(Point3::new(0.0, 0.5, 0.0), 75));
        pts.push(Point3::new(1.0, 1.0, 1.0));
        let params = ClusteringParams {
            tolerance: 0.008,
            min_size: 10,
            max_size: 10_000,
        };
        let clusters = euclidean_clusters(&pts, &params).unwrap();
        assert_eq!(clusters.len(), 3);
        assert_eq!(
            clusters.iter().map(Vec::len).collect::<Vec<_>>(),
            [125, 75, 50]
        );
        assert_eq!(clusters[0], (0..125).collect::<Vec<_>>());
        let capped = euclidean_clusters(
            &pts,
            &ClusteringParams {
                max_size: 100,
                ..params
            },
        )
        .unwrap();
        assert_eq!(capped.iter().map(Vec::len).collect::<Vec<_>>(), [75, 50]);
        let singletons = euclidean_clusters(
            &pts,
            &ClusteringParams {
                min_size: 1,
                ..params
            },
        )
        .unwrap();
        assert_eq!(singletons.len(), 4);
    }

    #[test]
    fn a_chain_is_one_cluster() {
        let pts: Vec<_> = (0..100)
            .map(|i| Point3::new(i as f64 * 0.01, 0.0, 0.0))
            .collect();
        let params = ClusteringParams {
            tolerance: 0.011,
            min_size: 1,
            max_size: 1000,
        };
        assert_eq!(euclidean_clusters(&pts, &params).unwrap().len(), 1);
        let tighter = ClusteringParams {
            tolerance: 0.009,
            ..params
        };
        assert_eq!(euclidean_clusters(&pts, &tighter).unwrap().len(), 100);
    }

    #[test]
    fn refuses_bad_input() {
        let params = ClusteringParams {
            tolerance: 0.01,
            min_size: 1,
            max_size: 10,
        };
        assert!(matches!(
            euclidean_clusters(&[], &params),
            Err(GeometryError::EmptyInput { .. })
        ));
        assert!(matches!(
            euclidean_clusters(&[Point3::new(0.0, f64::INFINITY, 0.0)], &params),
            Err(GeometryError::NonFinite { .. })
        ));
        let pts = [Point3::origin()];
        assert!(
            euclidean_clusters(
                &pts,
                &ClusteringParams {
                    tolerance: 0.0,
                    ..params
                }
            )
            .is_err()
        );
        assert!(
            euclidean_clusters(
                &pts,
                &ClusteringParams {
                    min_size: 20,
                    ..params
                }
            )
            .is_err()
        );
    }
}
