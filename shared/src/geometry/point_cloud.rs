//! A 3-D point set with optional per-point normals, and the input checks every kernel shares.

use nalgebra::{Isometry3, Point3, Vector3};

use super::error::{GeometryError, GeometryResult};

/// Points (metres) in some frame, with optional unit normals in the same frame.
///
/// The frame is the caller's: name the variable after it (`points_in_camera`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    pub points: Vec<Point3<f64>>,
    pub normals: Option<Vec<Vector3<f64>>>,
}

impl PointCloud {
    pub fn new(points: Vec<Point3<f64>>) -> Self {
        Self {
            points,
            normals: None,
        }
    }

    pub fn with_normals(
        points: Vec<Point3<f64>>,
        normals: Vec<Vector3<f64>>,
    ) -> GeometryResult<Self> {
        if points.len() != normals.len() {
            return Err(GeometryError::LengthMismatch {
                what: "point cloud normals",
                left: points.len(),
                right: normals.len(),
            });
        }
        Ok(Self {
            points,
            normals: Some(normals),
        })
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Refuses an empty cloud or a non-finite point or normal.
    pub fn check(&self, what: &'static str) -> GeometryResult<()> {
        check_points(&self.points, what)?;
        if let Some(normals) = &self.normals {
            if normals.len() != self.points.len() {
                return Err(GeometryError::LengthMismatch {
                    what,
                    left: self.points.len(),
                    right: normals.len(),
                });
            }
            if let Some(index) = normals
                .iter()
                .position(|n| !n.iter().all(|v| v.is_finite()))
            {
                return Err(GeometryError::NonFinite { what, index });
            }
        }
        Ok(())
    }

    /// The cloud moved by `b_from_a` (points and normals), e.g. `cloud_in_b = cloud_in_a.transformed(&b_from_a)`.
    pub fn transformed(&self, b_from_a: &Isometry3<f64>) -> Self {
        Self {
            points: self.points.iter().map(|p| b_from_a * p).collect(),
            normals: self
                .normals
                .as_ref()
                .map(|ns| ns.iter().map(|n| b_from_a.rotation * n).collect()),
        }
    }

    /// Mean of the points; `None` for an empty cloud.
    pub fn centroid(&self) -> Option<Point3<f64>> {
        centroid(&self.points)
    }

    /// Axis-aligned bounds `(min, max)`; `None` for an empty cloud.
    pub fn bounds(&self) -> Option<(Point3<f64>, Point3<f64>)> {
        let first = self.points.first()?;
        let (mut lo, mut hi) = (*first, *first);
        for p in &self.points {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        Some((lo, hi))
    }

    /// The sub-cloud at `indices` (normals kept when present).
    pub fn select(&self, indices: &[usize]) -> Self {
        Self {
            points: indices.iter().map(|&i| self.points[i]).collect(),
            normals: self
                .normals
                .as_ref()
                .map(|ns| indices.iter().map(|&i| ns[i]).collect()),
        }
    }
}

/// Refuses an empty slice or a non-finite point.
pub fn check_points(points: &[Point3<f64>], what: &'static str) -> GeometryResult<()> {
    if points.is_empty() {
        return Err(GeometryError::EmptyInput { what });
    }
    match points
        .iter()
        .position(|p| !p.coords.iter().all(|v| v.is_finite()))
    {
        Some(index) => Err(GeometryError::NonFinite { what, index }),
        None => Ok(()),
    }
}

/// Mean of the points; `None` for an empty slice.
pub fn centroid(points: &[Point3<f64>]) -> Option<Point3<f64>> {
    if points.is_empty() {
        return None;
    }
    let sum = points
        .iter()
        .fold(Vector3::zeros(), |acc, p| acc + p.coords);
    Some(Point3::from(sum / points.len() as f64))
}
