//! Geometry kernels: one file per kernel, each with tests against known answers beside it.
//!
//! Points are `nalgebra::Point3<f64>` in metres; transforms are `Isometry3<f64>` named
//! `b_from_a` (`p_b = b_from_a * p_a`). Every kernel checks its input and returns
//! [`GeometryError`] values; none panics on bad input.

mod error;
mod kdtree;
mod point_cloud;

pub use error::{GeometryError, GeometryResult};
pub use kdtree::{KdTree3, Neighbour};
pub use point_cloud::{PointCloud, centroid, check_points};
