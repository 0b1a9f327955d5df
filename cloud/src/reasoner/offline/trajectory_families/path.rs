//! The demonstrated path scaled to the master's bounding box (zig-zag sweeps, free-form
//! motions no simpler family explains): the waypoints of the most typical demo (the medoid by
//! path distance) in bounding-box coordinates normalised by the box's size, scaled back by the
//! size of the master the program runs on. Always applies; model selection takes it last.

use nalgebra::{Isometry3, Point3, Vector3};

use super::{DemoPath, FamilyFit, num, path_distance, rotation_expr};

/// bbox-normalised coordinates of a master-keypoint-frame point, given object_from_keypoint.
fn normalise(p: &Point3<f64>, master_keypoint: &Isometry3<f64>, d: &DemoPath<'_>) -> Vector3<f64> {
    let q = d.master.object_from_bbox.inverse() * (master_keypoint * p);
    Vector3::from_fn(|k, _| {
        let s = d.master.bbox_size_m[k];
        if s > 1e-6 { q[k] / s } else { q[k] }
    })
}

fn denormalise(
    u: &Vector3<f64>,
    master_keypoint: &Isometry3<f64>,
    d: &DemoPath<'_>,
) -> Point3<f64> {
    let q = Point3::from(Vector3::from_fn(|k, _| {
        let s = d.master.bbox_size_m[k];
        if s > 1e-6 { u[k] * s } else { u[k] }
    }));
    master_keypoint.inverse() * (d.master.object_from_bbox * q)
}

/// `master_keypoint` (object_from_keypoint) maps between the keypoint frame and the box.
pub(super) fn fit(demos: &[DemoPath<'_>], master_keypoint: &Isometry3<f64>) -> Option<FamilyFit> {
    let paths: Vec<Vec<Point3<f64>>> = demos.iter().map(DemoPath::positions).collect();
    let medoid = (0..demos.len()).min_by(|&a, &b| {
        let cost = |i: usize| -> f64 { paths.iter().map(|p| path_distance(&paths[i], p)).sum() };
        cost(a).total_cmp(&cost(b))
    })?;
    let m = &demos[medoid];
    let units: Vec<Vector3<f64>> = paths[medoid]
        .iter()
        .map(|p| normalise(p, master_keypoint, m))
        .collect();
    let mut sq = 0.0;
    for (d, path) in demos.iter().zip(&paths) {
        let generated: Vec<Point3<f64>> = units
            .iter()
            .map(|u| denormalise(u, master_keypoint, d))
            .collect();
        sq += path_distance(&generated, path).powi(2);
    }
    let rms_m = (sq / demos.len() as f64).sqrt();
    let t0 = m.waypoints[0].t_s;
    let rows: Vec<String> = units
        .iter()
        .zip(m.waypoints)
        .map(|(u, w)| {
            format!(
                "    [{}, {}, {}, {}, {}],",
                num(w.t_s - t0),
                num(u.x),
                num(u.y),
                num(u.z),
                rotation_expr(&w.master_keypoint_from_slave_keypoint.rotation)
            )
        })
        .collect();
    let source = format!(
        "// family: scaled_path — the demonstrated path in the master's bounding-box coordinates\n\
         // f_p: bounding-box coordinates scale with the master's size\n\
         let path = [\n{rows}\n];\n\
         let keypoint_from_bbox = master_keypoint.inverse() * master.bbox;\n\
         // f_s\n\
         let out = [];\n\
         for row in path {{\n\
         \x20   let q = [row[1] * master.size[0], row[2] * master.size[1], row[3] * master.size[2]];\n\
         \x20   let p = transform_point(keypoint_from_bbox, q);\n\
         \x20   out.push(waypoint(row[0], pose(p[0], p[1], p[2]) * row[4]));\n\
         }}\n\
         out\n",
        rows = rows.join("\n"),
    );
    Some(FamilyFit {
        family: "scaled_path",
        rms_m,
        source,
        semantic: format!(
            "move the {} along the demonstrated path over the {}, scaled to its size",
            demos[0].slave.name, demos[0].master.name
        ),
        high_precision: false,
    })
}
