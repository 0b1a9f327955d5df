//! Pinhole projection for drawing: `u = fx·x/z + cx`, `v = fy·y/z + cy` of a point in the
//! camera frame (x right, y down, z forward), with clipping at a near plane so a path that
//! passes behind the camera draws only its visible part.

use nalgebra::{Point2, Point3};

use crate::geometry::PinholeIntrinsics;

/// The near plane, metres: points closer than this (or behind the camera) are not projected.
pub const NEAR_M: f64 = 1e-3;

/// Image coordinates of `point_in_camera`; `None` in front of the near plane or non-finite.
pub fn project(
    point_in_camera: &Point3<f64>,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
) -> Option<Point2<f64>> {
    let p = point_in_camera;
    if !(p.coords.iter().all(|c| c.is_finite()) && p.z >= NEAR_M) {
        return None;
    }
    let uv = Point2::new(fx * p.x / p.z + cx, fy * p.y / p.z + cy);
    (uv.x.is_finite() && uv.y.is_finite()).then_some(uv)
}

/// The part of the segment `a`–`b` at or beyond the near plane; `None` when all of it is
/// nearer (or a point is non-finite).
pub fn clip_to_near(a: &Point3<f64>, b: &Point3<f64>) -> Option<(Point3<f64>, Point3<f64>)> {
    if !(a
        .coords
        .iter()
        .chain(b.coords.iter())
        .all(|c| c.is_finite()))
    {
        return None;
    }
    match (a.z >= NEAR_M, b.z >= NEAR_M) {
        (true, true) => Some((*a, *b)),
        (false, false) => None,
        (a_in, _) => {
            let t = (NEAR_M - a.z) / (b.z - a.z);
            let cut = a + (b - a) * t;
            let cut = Point3::new(cut.x, cut.y, NEAR_M);
            Some(if a_in { (*a, cut) } else { (cut, *b) })
        }
    }
}

/// A 3-D polyline (camera frame) as 2-D pieces: each visible run of segments, clipped at the
/// near plane, projected.
pub fn project_polyline(
    intrinsics: &PinholeIntrinsics,
    points_in_camera: &[Point3<f64>],
) -> Vec<Vec<Point2<f64>>> {
    let k = intrinsics;
    let proj = |p: &Point3<f64>| project(p, k.fx, k.fy, k.cx, k.cy);
    let mut pieces: Vec<Vec<Point2<f64>>> = Vec::new();
    let mut current: Vec<Point2<f64>> = Vec::new();
    if let [only] = points_in_camera
        && let Some(uv) = proj(only)
    {
        return vec![vec![uv]];
    }
    for s in points_in_camera.windows(2) {
        let Some((a, b)) = clip_to_near(&s[0], &s[1]) else {
            if !current.is_empty() {
                pieces.push(std::mem::take(&mut current));
            }
            continue;
        };
        let (Some(ua), Some(ub)) = (proj(&a), proj(&b)) else {
            continue;
        };
        // A segment whose start was clipped begins a new piece.
        if a != s[0] && !current.is_empty() {
            pieces.push(std::mem::take(&mut current));
        }
        if current.is_empty() {
            current.push(ua);
        }
        current.push(ub);
        if b != s[1] {
            pieces.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        pieces.push(current);
    }
    pieces
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use approx::assert_relative_eq;

    use super::*;

    #[test]
    fn a_known_point_lands_on_its_pixel() {
        // 320×240, f = 300, principal point at the image centre ((w − 1)/2, (h − 1)/2).
        let uv = project(&Point3::new(0.1, -0.05, 0.5), 300.0, 300.0, 159.5, 119.5).unwrap();
        assert_relative_eq!(uv.x, 300.0 * 0.2 + 159.5);
        assert_relative_eq!(uv.y, -300.0 * 0.1 + 119.5);
        let k = PinholeIntrinsics::new(300.0, 300.0, 159.5, 119.5, 320, 240).unwrap();
        assert_eq!(
            k.project(&Point3::new(0.1, -0.05, 0.5)),
            Some(uv),
            "same as the geometry kernel's projection"
        );
    }

    #[test]
    fn points_behind_the_camera_are_not_projected() {
        assert!(project(&Point3::new(0.0, 0.0, -1.0), 1.0, 1.0, 0.0, 0.0).is_none());
        assert!(project(&Point3::new(0.0, 0.0, 0.0), 1.0, 1.0, 0.0, 0.0).is_none());
        assert!(project(&Point3::new(f64::NAN, 0.0, 1.0), 1.0, 1.0, 0.0, 0.0).is_none());
    }

    #[test]
    fn a_segment_through_the_camera_plane_is_cut_at_the_near_plane() {
        let (a, b) =
            clip_to_near(&Point3::new(0.0, 0.0, -1.0), &Point3::new(0.0, 1.0, 1.0)).unwrap();
        assert_relative_eq!(a.z, NEAR_M);
        assert_relative_eq!(a.y, 0.5 * (1.0 + NEAR_M), epsilon = 1e-12);
        assert_eq!(b, Point3::new(0.0, 1.0, 1.0));
        assert!(clip_to_near(&Point3::new(0.0, 0.0, -1.0), &Point3::new(0.0, 0.0, -2.0)).is_none());
    }

    #[test]
    fn a_polyline_splits_where_it_goes_behind_the_camera() {
        let k = PinholeIntrinsics::new(100.0, 100.0, 50.0, 50.0, 100, 100).unwrap();
        let pts = [
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(0.1, 0.0, 1.0),
            Point3::new(0.1, 0.0, -1.0),
            Point3::new(0.2, 0.0, -1.0),
            Point3::new(0.2, 0.0, 1.0),
            Point3::new(0.3, 0.0, 1.0),
        ];
        let pieces = project_polyline(&k, &pts);
        assert_eq!(pieces.len(), 2, "{pieces:?}");
        assert_relative_eq!(pieces[0][0].x, 50.0);
        assert_relative_eq!(pieces[0][1].x, 60.0);
        assert_eq!(pieces[0].len(), 3);
        assert_eq!(pieces[1].len(), 3);
        assert_relative_eq!(pieces[1][2].x, 80.0);
        assert_eq!(project_polyline(&k, &pts[..1]).len(), 1);
    }
}
