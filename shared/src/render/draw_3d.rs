//! Drawing in the camera frame: the axes of a pose (x red, y green, z blue) with a label,
//! 3-D polylines and point clouds, projected through pinhole intrinsics.

use nalgebra::{Isometry3, Point2, Point3, Vector2, Vector3};

use super::canvas::Canvas;
use super::color::{AXIS_X, AXIS_Y, AXIS_Z, Rgb, WHITE};
use super::draw_text::{LabelStyle, text_size};
use super::projection::{project, project_polyline};
use crate::geometry::PinholeIntrinsics;

/// Distance, pixels, from a frame's projected origin to the nearest corner of its label.
const LABEL_GAP_PX: f64 = 4.0;

fn project_with(k: &PinholeIntrinsics, p: &Point3<f64>) -> Option<Point2<f64>> {
    project(p, k.fx, k.fy, k.cx, k.cy)
}

/// Where a frame's label goes: the top-left corner of a `w × h` box placed on the side of
/// the origin away from the mean direction of the projected axes, so it covers none of them.
pub(super) fn label_corner(
    origin: Point2<f64>,
    axis_tips: &[Point2<f64>],
    w: f64,
    h: f64,
) -> Point2<f64> {
    let mean: Vector2<f64> = axis_tips
        .iter()
        .map(|t| {
            (t - origin)
                .try_normalize(1e-9)
                .unwrap_or_else(Vector2::zeros)
        })
        .sum();
    let away = (-mean)
        .try_normalize(1e-6)
        .unwrap_or_else(|| Vector2::new(-1.0, 1.0).normalize());
    // The box's centre sits along `away`, far enough that the box clears the origin by the gap.
    let reach = LABEL_GAP_PX + 0.5 * (w * away.x.abs() + h * away.y.abs());
    let centre = origin + away * reach;
    Point2::new(centre.x - w / 2.0, centre.y - h / 2.0)
}

impl Canvas {
    /// The axes of `camera_from_frame`, each `axis_length_m` long, `thickness` pixels wide,
    /// drawn far to near; with a label, a boxed `label` beside the origin. Returns the
    /// projected origin (`None` behind the camera).
    pub fn draw_axes(
        &mut self,
        intrinsics: &PinholeIntrinsics,
        camera_from_frame: &Isometry3<f64>,
        axis_length_m: f64,
        thickness: f64,
        label: Option<&str>,
    ) -> Option<Point2<f64>> {
        let origin = Point3::from(camera_from_frame.translation.vector);
        let origin_px = project_with(intrinsics, &origin)?;
        let mut axes: Vec<(Point3<f64>, Rgb)> = [
            (Vector3::x(), AXIS_X),
            (Vector3::y(), AXIS_Y),
            (Vector3::z(), AXIS_Z),
        ]
        .into_iter()
        .map(|(axis, color)| {
            (
                camera_from_frame * Point3::from(axis * axis_length_m),
                color,
            )
        })
        .collect();
        axes.sort_by(|a, b| b.0.z.total_cmp(&a.0.z));
        let mut tips = Vec::new();
        for (tip, color) in &axes {
            for piece in project_polyline(intrinsics, &[origin, *tip]) {
                self.draw_polyline(&piece, thickness, *color, 1.0);
                if let Some(end) = piece.last() {
                    tips.push(*end);
                }
            }
        }
        self.fill_circle(origin_px, thickness.max(1.0) * 0.75, WHITE, 1.0);
        if let Some(text) = label {
            let (w, h) = text_size(text, 1);
            let (bw, bh) = (w as f64 + 4.0, h as f64 + 4.0);
            let corner = label_corner(origin_px, &tips, bw, bh);
            self.draw_label(
                corner.x.round() as i64,
                corner.y.round() as i64,
                text,
                &LabelStyle::default(),
            );
        }
        Some(origin_px)
    }

    /// A polyline through camera-frame points, clipped at the near plane.
    pub fn draw_polyline_3d(
        &mut self,
        intrinsics: &PinholeIntrinsics,
        points_in_camera: &[Point3<f64>],
        thickness: f64,
        color: Rgb,
        alpha: f64,
    ) {
        for piece in project_polyline(intrinsics, points_in_camera) {
            self.draw_polyline(&piece, thickness, color, alpha);
        }
    }

    /// A point cloud as a translucent silhouette: every pixel within `radius_px` of a
    /// projected point (the nearest pixel when below ½) is blended once with `color`.
    pub fn draw_point_cloud(
        &mut self,
        intrinsics: &PinholeIntrinsics,
        points_in_camera: &[Point3<f64>],
        radius_px: f64,
        color: Rgb,
        alpha: f64,
    ) {
        let (w, h) = (self.width() as i64, self.height() as i64);
        let r = if radius_px.is_finite() {
            radius_px.max(0.0)
        } else {
            0.0
        };
        let reach = r.ceil() as i64;
        let mut covered = vec![false; (w * h) as usize];
        for p in points_in_camera {
            let Some(uv) = project_with(intrinsics, p) else {
                continue;
            };
            let (u0, v0) = (uv.x.round() as i64, uv.y.round() as i64);
            for y in (v0 - reach).max(0)..=(v0 + reach).min(h - 1) {
                for x in (u0 - reach).max(0)..=(u0 + reach).min(w - 1) {
                    let d = (Point2::new(x as f64, y as f64) - uv).norm();
                    if d <= r || (x == u0 && y == v0) {
                        covered[(y * w + x) as usize] = true;
                    }
                }
            }
        }
        for (i, _) in covered.iter().enumerate().filter(|(_, c)| **c) {
            self.blend_pixel(i as i64 % w, i as i64 / w, color, alpha);
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use nalgebra::{Translation3, UnitQuaternion};

    use super::*;
    use crate::render::BLACK;

    fn camera() -> PinholeIntrinsics {
        PinholeIntrinsics::new(200.0, 200.0, 99.5, 99.5, 200, 200).unwrap()
    }

    #[test]
    fn identity_axes_point_right_and_down() {
        let mut c = Canvas::new(200, 200, BLACK).unwrap();
        // A frame 1 m ahead with the camera's orientation: x right, y down, z away.
        let pose = Isometry3::translation(0.0, 0.0, 1.0);
        let origin = c.draw_axes(&camera(), &pose, 0.2, 2.0, None).unwrap();
        assert_eq!(origin, Point2::new(99.5, 99.5));
        // x axis: 0.2 m → 40 px to the right.
        assert_eq!(c.pixel(130, 100), Some(AXIS_X));
        assert_eq!(c.pixel(69, 100), Some(BLACK));
        // y axis: down.
        assert_eq!(c.pixel(100, 130), Some(AXIS_Y));
        // z points at the view direction: it projects near the origin only.
        assert_eq!(c.pixel(100, 70), Some(BLACK));
    }

    #[test]
    fn an_axes_label_sits_beside_the_origin_off_the_axes() {
        let mut c = Canvas::new(200, 200, [90, 90, 90]).unwrap();
        let pose = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 1.0),
            UnitQuaternion::from_euler_angles(0.4, -0.3, 0.2),
        );
        let origin = c
            .draw_axes(&camera(), &pose, 0.15, 2.0, Some("T3"))
            .unwrap();
        // Label box pixels: the black box blended at 0.75 over grey gives ~22.
        let label_px: Vec<(i64, i64)> = (0..200)
            .flat_map(|y| (0..200).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                c.pixel(x, y) == Some([23, 23, 23]) || c.pixel(x, y) == Some([22, 22, 22])
            })
            .collect();
        assert!(label_px.len() > 40, "{}", label_px.len());
        let nearest = label_px
            .iter()
            .map(|&(x, y)| ((x as f64 - origin.x).powi(2) + (y as f64 - origin.y).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min);
        assert!(nearest < 12.0, "label {nearest} px from the origin");
    }

    #[test]
    fn a_label_goes_opposite_the_axes() {
        let o = Point2::new(50.0, 50.0);
        let tips = [Point2::new(80.0, 50.0), Point2::new(50.0, 80.0)];
        let corner = label_corner(o, &tips, 20.0, 12.0);
        assert!(
            corner.x + 20.0 <= o.x && corner.y + 12.0 <= o.y,
            "{corner:?}"
        );
    }

    #[test]
    fn a_point_cloud_and_a_path_land_on_their_pixels() {
        let mut c = Canvas::new(200, 200, BLACK).unwrap();
        let k = camera();
        c.draw_point_cloud(
            &k,
            &[Point3::new(0.1, 0.1, 1.0), Point3::new(0.0, 0.0, -1.0)],
            0.5,
            WHITE,
            1.0,
        );
        assert_eq!(c.pixel(120, 120), Some(WHITE)); // 99.5 + 20 rounds to 120 (ties away)
        c.draw_polyline_3d(
            &k,
            &[Point3::new(-0.2, -0.3, 1.0), Point3::new(0.2, -0.3, 1.0)],
            1.0,
            AXIS_Z,
            1.0,
        );
        // y = 99.5 − 60 = 39.5: the pixels of rows 39 and 40 share the line.
        assert_ne!(c.pixel(100, 39), Some(BLACK));
        assert_ne!(c.pixel(100, 40), Some(BLACK));
        assert_eq!(c.pixel(100, 45), Some(BLACK));
    }
}
