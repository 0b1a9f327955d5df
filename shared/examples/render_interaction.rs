//! Renders a synthetic interaction view I_V (a mug with a handle frame T1 and a plate with
//! T2, and a spiral waypoint path facing the camera) to a PNG: `cargo run -p fmimic-shared --example
//! render_interaction -- OUT.png`.

use std::f64::consts::TAU;
use std::path::PathBuf;

use fmimic_shared::geometry::PinholeIntrinsics;
use fmimic_shared::render::{
    InteractionView, RenderError, ViewKeypointFrame, ViewObject, ViewPath, palette,
    render_interaction, write_png,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// Points of a cylinder's visible half (axis along the camera's −y, i.e. up in the image).
fn cylinder(base: Point3<f64>, radius: f64, height: f64) -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    for i in 0..60 {
        let a = TAU / 2.0 * i as f64 / 59.0 + TAU / 2.0;
        for j in 0..40 {
            let h = height * j as f64 / 39.0;
            out.push(base + Vector3::new(radius * a.cos(), -h, radius * a.sin()));
        }
    }
    out
}

fn main() -> Result<(), RenderError> {
    let out = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("interaction_view.png"));
    let intrinsics = PinholeIntrinsics::new(500.0, 500.0, 319.5, 239.5, 640, 480).map_err(|e| {
        RenderError::Camera {
            reason: e.to_string(),
        }
    })?;
    let mug = cylinder(Point3::new(0.12, 0.1, 0.9), 0.04, 0.1);
    let plate = cylinder(Point3::new(-0.12, 0.12, 1.0), 0.1, 0.015);
    let handle = Isometry3::from_parts(
        Translation3::new(0.165, 0.05, 0.9),
        UnitQuaternion::from_euler_angles(0.3, -0.6, 0.2),
    );
    let spiral: Vec<Point3<f64>> = (0..=80)
        .map(|i| {
            let t = i as f64 / 80.0;
            let a = 3.0 * TAU * t;
            Point3::new(-0.12 + 0.08 * t * a.cos(), -0.04 + 0.08 * t * a.sin(), 0.95)
        })
        .collect();
    let view = InteractionView {
        intrinsics,
        background: None,
        objects: vec![
            ViewObject {
                name: "mug".into(),
                points_in_camera: mug,
                color: palette(0),
            },
            ViewObject {
                name: "plate".into(),
                points_in_camera: plate,
                color: palette(1),
            },
        ],
        keypoint_frames: vec![
            ViewKeypointFrame {
                camera_from_keypoint: handle,
                label: "T1".into(),
                axis_length_m: 0.06,
            },
            ViewKeypointFrame {
                camera_from_keypoint: Isometry3::translation(-0.12, 0.105, 1.0),
                label: "T2".into(),
                axis_length_m: 0.06,
            },
        ],
        waypoint_paths: vec![ViewPath {
            points_in_camera: spiral,
            label: "chi".into(),
            color: palette(2),
        }],
    };
    let canvas = render_interaction(&view)?;
    write_png(&canvas, &out)?;
    println!("wrote {}", out.display());
    Ok(())
}
