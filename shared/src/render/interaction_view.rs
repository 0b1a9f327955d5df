//! I_V, the rendering of an interaction I = {ℱ, χ} from the camera view (paper: "Skill
//! Learner", the interaction image with index notes T_n given to the VLM): the objects as
//! point clouds with their names, each keypoint frame as RGB axes with its label, each
//! waypoint path as a polyline with a start disc and an end ring, and a legend.

use nalgebra::{Isometry3, Point2, Point3};

use super::canvas::Canvas;
use super::color::{BLACK, Rgb, WHITE};
use super::draw_text::{LabelStyle, text_size};
use super::error::RenderError;
use super::projection::project;
use crate::geometry::PinholeIntrinsics;

/// Background when the view has no camera image: light grey.
const PLAIN_BACKGROUND: Rgb = [225, 225, 225];
const POINT_ALPHA: f64 = 0.7;
/// Splat radius of object points: fills the gaps of a cloud seen at a few millimetres' spacing.
const POINT_RADIUS_PX: f64 = 1.5;
const AXIS_THICKNESS_PX: f64 = 2.0;
const PATH_THICKNESS_PX: f64 = 2.0;
const MARKER_RADIUS_PX: f64 = 4.0;

/// An object of the scene: its observed (or model) points in the camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewObject {
    pub name: String,
    pub points_in_camera: Vec<Point3<f64>>,
    pub color: Rgb,
}

/// A keypoint frame ℱ to draw, with its index note ("T1").
#[derive(Debug, Clone, PartialEq)]
pub struct ViewKeypointFrame {
    pub camera_from_keypoint: Isometry3<f64>,
    pub label: String,
    pub axis_length_m: f64,
}

/// A waypoint path (χ, or any trajectory) in the camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewPath {
    pub points_in_camera: Vec<Point3<f64>>,
    pub label: String,
    pub color: Rgb,
}

/// What I_V shows. `intrinsics` fixes the image size; `background`, when given, is an rgb8
/// camera image of that size.
#[derive(Debug, Clone, PartialEq)]
pub struct InteractionView {
    pub intrinsics: PinholeIntrinsics,
    pub background: Option<Vec<u8>>,
    pub objects: Vec<ViewObject>,
    pub keypoint_frames: Vec<ViewKeypointFrame>,
    pub waypoint_paths: Vec<ViewPath>,
}

/// Draws `view`. Refuses intrinsics that are no pinhole camera and a background of the wrong
/// size; geometry off the image or behind the camera is clipped.
pub fn render_interaction(view: &InteractionView) -> Result<Canvas, RenderError> {
    let k = &view.intrinsics;
    k.validate().map_err(|e| RenderError::Camera {
        reason: e.to_string(),
    })?;
    let mut canvas = match &view.background {
        Some(rgb) => Canvas::from_rgb8(k.width, k.height, rgb.clone())?,
        None => Canvas::new(k.width, k.height, PLAIN_BACKGROUND)?,
    };
    let proj = |p: &Point3<f64>| project(p, k.fx, k.fy, k.cx, k.cy);

    for object in &view.objects {
        canvas.draw_point_cloud(
            k,
            &object.points_in_camera,
            POINT_RADIUS_PX,
            object.color,
            POINT_ALPHA,
        );
    }
    for path in &view.waypoint_paths {
        canvas.draw_polyline_3d(
            k,
            &path.points_in_camera,
            PATH_THICKNESS_PX,
            path.color,
            1.0,
        );
        let first = path.points_in_camera.first().and_then(proj);
        let last = path.points_in_camera.last().and_then(proj);
        if let Some(end) = last {
            canvas.stroke_circle(end, MARKER_RADIUS_PX, 2.0, path.color, 1.0);
        }
        if let Some(start) = first {
            canvas.fill_circle(start, MARKER_RADIUS_PX, path.color, 1.0);
            canvas.stroke_circle(start, MARKER_RADIUS_PX, 1.0, BLACK, 1.0);
            let at = start + nalgebra::Vector2::new(MARKER_RADIUS_PX + 3.0, -4.0);
            canvas.draw_label(
                at.x.round() as i64,
                at.y.round() as i64 - 4,
                &path.label,
                &LabelStyle::colored(path.color),
            );
        }
    }
    // Object names above their projected centroids, before the frames so T_n stays on top.
    for object in &view.objects {
        let visible: Vec<Point2<f64>> = object.points_in_camera.iter().filter_map(proj).collect();
        if visible.is_empty() {
            continue;
        }
        let n = visible.len() as f64;
        let cx = visible.iter().map(|p| p.x).sum::<f64>() / n;
        let top = visible.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        let (w, h) = text_size(&object.name, 1);
        canvas.draw_label(
            (cx - w as f64 / 2.0).round() as i64 - 2,
            (top - h as f64).round() as i64 - 8,
            &object.name,
            &LabelStyle::colored(object.color),
        );
    }
    for frame in &view.keypoint_frames {
        canvas.draw_axes(
            k,
            &frame.camera_from_keypoint,
            frame.axis_length_m,
            AXIS_THICKNESS_PX,
            Some(&frame.label),
        );
    }
    draw_legend(&mut canvas, view);
    Ok(canvas)
}

/// Top-left legend: a swatch and name per object and path, and the axis colours.
fn draw_legend(canvas: &mut Canvas, view: &InteractionView) {
    let mut rows: Vec<(Rgb, String)> = Vec::new();
    for o in &view.objects {
        rows.push((o.color, o.name.clone()));
    }
    for p in &view.waypoint_paths {
        rows.push((p.color, format!("path {}", p.label)));
    }
    if !view.keypoint_frames.is_empty() {
        rows.push((WHITE, "frames: x y z".into()));
    }
    if rows.is_empty() {
        return;
    }
    let line_h = 11i64;
    let width = rows
        .iter()
        .map(|(_, t)| text_size(t, 1).0)
        .max()
        .unwrap_or(0) as i64
        + 20;
    canvas.fill_rect(2, 2, width, rows.len() as i64 * line_h + 4, BLACK, 0.6);
    for (i, (color, text)) in rows.iter().enumerate() {
        let y = 4 + i as i64 * line_h;
        canvas.fill_rect(5, y + 1, 8, 8, *color, 1.0);
        canvas.draw_text(16, y + 1, text, WHITE, 1);
    }
    if !view.keypoint_frames.is_empty() {
        // Colour the three axis letters of the last row.
        let y = 4 + (rows.len() as i64 - 1) * line_h + 1;
        let start = 16 + text_size("frames: ", 1).0 as i64;
        for (j, color) in [super::AXIS_X, super::AXIS_Y, super::AXIS_Z]
            .iter()
            .enumerate()
        {
            let x = start + 16 * j as i64;
            canvas.fill_rect(x, y, 8, 8, BLACK, 1.0);
            canvas.draw_text(x, y, ["x", "y", "z"][j], *color, 1);
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    use super::*;
    use crate::render::{AXIS_X, palette};

    fn camera() -> PinholeIntrinsics {
        PinholeIntrinsics::new(400.0, 400.0, 159.5, 119.5, 320, 240).unwrap()
    }

    /// A box of points 0.1 m wide around `centre` (its visible front face).
    fn face(centre: Point3<f64>) -> Vec<Point3<f64>> {
        let mut out = Vec::new();
        for i in 0..=20 {
            for j in 0..=20 {
                out.push(
                    centre + Vector3::new(-0.05 + 0.005 * i as f64, -0.05 + 0.005 * j as f64, 0.0),
                );
            }
        }
        out
    }

    fn scene() -> InteractionView {
        // T1 on a cup at (0.15, 0.05, 1.0), rotated 90° about the view axis: its x axis points
        // down the image. T2 at (-0.15, 0.0, 1.2) with the camera's axes.
        let t1 = Isometry3::from_parts(
            Translation3::new(0.15, 0.05, 1.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        );
        InteractionView {
            intrinsics: camera(),
            background: None,
            objects: vec![
                ViewObject {
                    name: "cup".into(),
                    points_in_camera: face(Point3::new(0.15, 0.05, 1.02)),
                    color: palette(0),
                },
                ViewObject {
                    name: "plate".into(),
                    points_in_camera: face(Point3::new(-0.15, 0.0, 1.22)),
                    color: palette(1),
                },
            ],
            keypoint_frames: vec![
                ViewKeypointFrame {
                    camera_from_keypoint: t1,
                    label: "T1".into(),
                    axis_length_m: 0.08,
                },
                ViewKeypointFrame {
                    camera_from_keypoint: Isometry3::translation(-0.15, 0.0, 1.2),
                    label: "T2".into(),
                    axis_length_m: 0.08,
                },
            ],
            waypoint_paths: vec![ViewPath {
                points_in_camera: (0..=10)
                    .map(|i| Point3::new(0.15 - 0.03 * i as f64, -0.1, 1.1))
                    .collect(),
                label: "chi".into(),
                color: palette(2),
            }],
        }
    }

    #[test]
    fn frames_axes_and_labels_land_where_projected() {
        let view = scene();
        let c = render_interaction(&view).unwrap();
        assert_eq!((c.width(), c.height()), (320, 240));
        // T1's origin projects to (159.5 + 60, 119.5 + 20); its x axis (rotated to the camera's
        // +y) runs 32 px down the image from there.
        let (ox, oy): (f64, f64) = (219.5, 139.5);
        let red_down = (8..=28)
            .filter(|d| c.pixel(ox.round() as i64, (oy + *d as f64).round() as i64) == Some(AXIS_X))
            .count();
        assert!(red_down >= 18, "red pixels below T1: {red_down}");
        let red_right = (8..=28)
            .filter(|d| c.pixel((ox + *d as f64).round() as i64, oy.round() as i64) == Some(AXIS_X))
            .count();
        assert_eq!(red_right, 0, "the x axis must not point right");

        // The label box of T1: opaque-white glyph pixels within 25 px of the origin, and the
        // rendering of the label text present (compare against the same view with another
        // label).
        let mut other = view.clone();
        other.keypoint_frames[0].label = "T9".into();
        let d = render_interaction(&other).unwrap();
        let changed: Vec<(i64, i64)> = (0..240)
            .flat_map(|y| (0..320).map(move |x| (x, y)))
            .filter(|&(x, y)| c.pixel(x, y) != d.pixel(x, y))
            .collect();
        assert!(!changed.is_empty());
        for (x, y) in &changed {
            let dist = ((*x as f64 - ox).powi(2) + (*y as f64 - oy).powi(2)).sqrt();
            assert!(
                dist < 30.0,
                "label pixel ({x}, {y}) is {dist:.1} px from T1"
            );
        }
    }

    #[test]
    fn objects_and_paths_are_drawn_in_their_colours() {
        let c = render_interaction(&scene()).unwrap();
        // The plate's face spans u ≈ 94..127, v ≈ 103..136 (z = 1.22); (98, 128) is inside it,
        // off T2's axes and label: its points blended once at 0.7 over the grey background.
        let p = c.pixel(98, 128).unwrap();
        let expected = palette(1).map(|v| (0.7 * f64::from(v) + 0.3 * 225.0).round() as u8);
        assert_eq!(p, expected);
        // The path's start disc: (0.15, −0.1, 1.1) → (214.05, 83.1).
        assert_eq!(c.pixel(214, 83), Some(palette(2)));
        // The path's end ring at (−0.15, −0.1, 1.1) → (104.95, 83.1), radius 4.
        assert_eq!(c.pixel(109, 83), Some(palette(2)));
    }

    #[test]
    fn a_background_of_the_wrong_size_is_refused() {
        let mut view = scene();
        view.background = Some(vec![0; 10]);
        assert!(matches!(
            render_interaction(&view),
            Err(RenderError::BufferLength { found: 10, .. })
        ));
        let mut view = scene();
        view.background = Some(vec![7; 320 * 240 * 3]);
        let c = render_interaction(&view).unwrap();
        assert_eq!(c.pixel(319, 239), Some([7, 7, 7]));
        let mut view = scene();
        view.intrinsics.fx = -1.0;
        assert!(matches!(
            render_interaction(&view),
            Err(RenderError::Camera { .. })
        ));
    }
}
