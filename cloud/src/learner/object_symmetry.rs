//! Which object models are rotationally symmetric (their tracked rotation about the axis is
//! arbitrary, so keypoint frames on them go in the canonical frame, `canonical_pose`), and the
//! tracks of a demo with such objects' poses made canonical.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use fmimic_shared::geometry::{KdTree3, PointCloud};
use fmimic_shared::model::{GroundedDemo, Symmetry, canonical_pose};

/// Test rotations (rad): none a multiple of 90° (a cube is no cylinder) nor of 60°.
const TEST_ANGLES_RAD: [f64; 3] = [0.35, 0.87, 1.92];
/// A rotated model must lie this close to the model (the `SYMMETRY_QUANTILE` of its samples'
/// distances), beyond twice the sampling's own nearest-neighbour spacing (m).
const SYMMETRY_TOLERANCE_M: f64 = 0.0005;
const SYMMETRY_QUANTILE: f64 = 0.95;

/// Whether `points` turned by `rotation` about `centre` lie on the model: the
/// `SYMMETRY_QUANTILE` of their distances to the nearest model point is within `bound`. A part
/// that does not map onto the model (a drawer's handle) shows in the high quantiles though the
/// bulk of the model maps onto itself. The test stops as soon as more than the quantile's share
/// of points is farther than `bound` (most turns of an asymmetric model fail within a few
/// dozen points), which decides exactly as sorting all distances would.
fn maps_onto_model(
    tree: &KdTree3,
    points: &[Point3<f64>],
    centre: &Point3<f64>,
    rotation: &UnitQuaternion<f64>,
    bound: f64,
) -> bool {
    if points.is_empty() {
        return false;
    }
    let about = Translation3::from(centre.coords)
        * Isometry3::from_parts(Translation3::identity(), *rotation)
        * Translation3::from(-centre.coords);
    // The quantile is the sorted distance at index k = ⌊(n − 1)·q⌋: it is within `bound` iff at
    // most n − 1 − k distances exceed it.
    let n = points.len();
    let k = ((n - 1) as f64 * SYMMETRY_QUANTILE) as usize;
    let allowed_far = n - 1 - k;
    let bound_sq = bound * bound;
    let mut far = 0;
    for p in points {
        if tree.nearest(&(about * p)).distance_sq > bound_sq {
            far += 1;
            if far > allowed_far {
                return false;
            }
        }
    }
    true
}

fn quantile(d: &mut [f64]) -> f64 {
    if d.is_empty() {
        return f64::INFINITY;
    }
    d.sort_by(f64::total_cmp);
    d[((d.len() - 1) as f64 * SYMMETRY_QUANTILE) as usize]
}

/// The rotational symmetry of a model's surface samples about the object's origin (its z axis
/// for [`Symmetry::AboutZ`]) — the point `canonical_pose` keeps.
pub fn model_symmetry(model: &PointCloud) -> Option<Symmetry> {
    let points = &model.points;
    let tree = KdTree3::new(points).ok()?;
    let centre = Point3::origin();
    // The sampling's own spacing: the same quantile of the distance to the nearest other point.
    let mut own: Vec<f64> = points
        .iter()
        .map(|p| tree.knn(p, 2).get(1).map_or(0.0, |n| n.distance_sq.sqrt()))
        .collect();
    let bound = 2.0 * quantile(&mut own) + SYMMETRY_TOLERANCE_M;
    let symmetric_about = |axis: Vector3<f64>| {
        TEST_ANGLES_RAD.iter().all(|a| {
            let r = UnitQuaternion::from_scaled_axis(axis * *a);
            maps_onto_model(&tree, points, &centre, &r, bound)
        })
    };
    if !symmetric_about(Vector3::z()) {
        // A finite symmetry: which of the 23 turns mapping the axes onto the axes keep the model.
        let rotations_xyzw: Vec<[f64; 4]> = axis_turns()
            .filter(|r| maps_onto_model(&tree, points, &centre, r, bound))
            .map(|r| {
                let c = r.quaternion().coords;
                [c.x, c.y, c.z, c.w]
            })
            .collect();
        return (!rotations_xyzw.is_empty()).then_some(Symmetry::Finite { rotations_xyzw });
    }
    if symmetric_about(Vector3::x()) && symmetric_about(Vector3::y()) {
        Some(Symmetry::Spherical)
    } else {
        Some(Symmetry::AboutZ)
    }
}

/// The 23 rotations other than the identity that map the coordinate axes onto themselves.
fn axis_turns() -> impl Iterator<Item = UnitQuaternion<f64>> {
    let axes: [Vector3<f64>; 6] = [
        Vector3::x(),
        Vector3::y(),
        Vector3::z(),
        -Vector3::x(),
        -Vector3::y(),
        -Vector3::z(),
    ];
    let mut out = Vec::new();
    for x in axes {
        for y in axes {
            if x.dot(&y).abs() > 0.5 {
                continue;
            }
            let m = nalgebra::Matrix3::from_columns(&[x, y, x.cross(&y)]);
            let r = UnitQuaternion::from_rotation_matrix(
                &nalgebra::Rotation3::from_matrix_unchecked(m),
            );
            if r.angle() > 1e-3 {
                out.push(r);
            }
        }
    }
    out.into_iter()
}

/// `demo` with the tracked poses of the `symmetric` objects replaced by their canonical frames
/// (in the world frame when the demo has one, else in the camera frame).
pub fn canonical_tracks(demo: &GroundedDemo, symmetric: &[(String, Symmetry)]) -> GroundedDemo {
    let mut out = demo.clone();
    let world_from_camera = demo.world_from_camera.unwrap_or_else(Isometry3::identity);
    for track in &mut out.tracks {
        let Some((_, symmetry)) = symmetric.iter().find(|(n, _)| *n == track.name) else {
            continue;
        };
        for p in &mut track.poses_in_camera {
            p.pose = world_from_camera.inverse()
                * canonical_pose(&(world_from_camera * p.pose), symmetry);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn model(points: Vec<Point3<f64>>) -> PointCloud {
        PointCloud::new(points)
    }

    fn golden(n: usize) -> impl Iterator<Item = (f64, f64)> {
        // Points spread evenly over [0, 1)²: a golden-ratio lattice.
        (0..n).map(move |i| {
            (
                (i as f64 * 0.618_033_988_75) % 1.0,
                (i as f64 + 0.5) / n as f64,
            )
        })
    }

    #[test]
    fn balls_cylinders_and_boxes_are_told_apart() {
        let ball: Vec<Point3<f64>> = golden(4000)
            .map(|(u, v)| {
                let (th, z) = (u * std::f64::consts::TAU, 2.0 * v - 1.0);
                let r = (1.0 - z * z).sqrt();
                Point3::new(0.03 * r * th.cos(), 0.03 * r * th.sin(), 0.03 * z)
            })
            .collect();
        assert_eq!(model_symmetry(&model(ball)), Some(Symmetry::Spherical));
        let cylinder: Vec<Point3<f64>> = golden(4000)
            .map(|(u, v)| {
                let th = u * std::f64::consts::TAU;
                Point3::new(0.04 * th.cos(), 0.04 * th.sin(), 0.1 * v)
            })
            .collect();
        assert_eq!(model_symmetry(&model(cylinder)), Some(Symmetry::AboutZ));
        let cube: Vec<Point3<f64>> = golden(6000)
            .enumerate()
            .map(|(i, (u, v))| {
                let (a, b) = (0.04 * u - 0.02, 0.04 * v - 0.02);
                let s = if i % 2 == 0 { 0.02 } else { -0.02 };
                match i % 6 {
                    0 | 1 => Point3::new(s, a, b),
                    2 | 3 => Point3::new(a, s, b),
                    _ => Point3::new(a, b, s),
                }
            })
            .collect();
        match model_symmetry(&model(cube)) {
            Some(Symmetry::Finite { rotations_xyzw }) => assert_eq!(rotations_xyzw.len(), 23),
            other => panic!("a cube has 23 quarter-turn symmetries, found {other:?}"),
        }
        // A brick (three different sides) keeps only its half turns.
        let brick: Vec<Point3<f64>> = golden(6000)
            .enumerate()
            .map(|(i, (u, v))| {
                let h = [0.02, 0.03, 0.045];
                let s = if i % 2 == 0 { 1.0 } else { -1.0 };
                let (a, b) = (2.0 * u - 1.0, 2.0 * v - 1.0);
                match i % 6 {
                    0 | 1 => Point3::new(s * h[0], a * h[1], b * h[2]),
                    2 | 3 => Point3::new(a * h[0], s * h[1], b * h[2]),
                    _ => Point3::new(a * h[0], b * h[1], s * h[2]),
                }
            })
            .collect();
        match model_symmetry(&model(brick)) {
            Some(Symmetry::Finite { rotations_xyzw }) => assert_eq!(rotations_xyzw.len(), 3),
            other => panic!("a brick has 3 half-turn symmetries, found {other:?}"),
        }
    }
}
