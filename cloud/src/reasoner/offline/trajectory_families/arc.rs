//! Rotation about an axis (doors, lids on hinges, pouring, turning): every waypoint is the first
//! one turned about a fixed axis a through a point c by an angle θ(t):
//! `x(t) = T(c) · R(a, θ(t)) · T(−c) · x(0)`. Fit per demo: a from the total relative rotation,
//! θ_i from each relative rotation projected on a, c by least squares of
//! `(I − R_i) c = p_i − R_i p_0` (with c in the plane through p_0 normal to a); the program uses
//! the mean axis, centre and start pose over the demos and the angle as a parameter model.

use nalgebra::{DMatrix, DVector, Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use super::{DemoPath, FamilyFit, ParamModel, num, path_distance, pose_expr, sample_count};

/// A turn smaller than this is no rotation family (radians).
const MIN_TURN_RAD: f64 = 0.25;

struct ArcFit {
    axis: Vector3<f64>,
    centre: Point3<f64>,
    start: Isometry3<f64>,
    angle: f64,
}

pub(super) fn poses_of(d: &DemoPath<'_>) -> Vec<Isometry3<f64>> {
    d.waypoints
        .iter()
        .map(|w| w.master_keypoint_from_slave_keypoint)
        .collect()
}

/// The centre c of the turn of `poses` about `axis` from `start`: least squares of
/// `(I − R_i) c = p_i − R_i p_0` for every pose, plus `a · c = a · p_0` (c in the plane
/// through p_0 normal to a).
pub(super) fn centre_of(
    poses: &[Isometry3<f64>],
    start: &Isometry3<f64>,
    axis: &Vector3<f64>,
) -> Option<Point3<f64>> {
    let n = poses.len();
    let mut a = DMatrix::zeros(3 * n + 1, 3);
    let mut b = DVector::zeros(3 * n + 1);
    let p0 = start.translation.vector;
    for (i, p) in poses.iter().enumerate() {
        let r = (p.rotation * start.rotation.inverse()).to_rotation_matrix();
        let m = nalgebra::Matrix3::identity() - r.matrix();
        let rhs = p.translation.vector - r * p0;
        for row in 0..3 {
            for col in 0..3 {
                a[(3 * i + row, col)] = m[(row, col)];
            }
            b[3 * i + row] = rhs[row];
        }
    }
    for col in 0..3 {
        a[(3 * n, col)] = axis[col];
    }
    b[3 * n] = axis.dot(&p0);
    let c = a.svd(true, true).solve(&b, 1e-12).ok()?;
    Some(Point3::new(c[0], c[1], c[2]))
}

fn fit_demo(d: &DemoPath<'_>) -> Option<ArcFit> {
    let poses = poses_of(d);
    let start = poses[0];
    let total = poses[poses.len() - 1].rotation * start.rotation.inverse();
    let (axis, angle) = total.axis_angle()?;
    if angle < MIN_TURN_RAD {
        return None;
    }
    let axis = axis.into_inner();
    Some(ArcFit {
        axis,
        centre: centre_of(&poses, &start, &axis)?,
        start,
        angle,
    })
}

fn arc_points(fit: &ArcFit, angle: f64, n: usize) -> Vec<Isometry3<f64>> {
    let axis = Unit::new_normalize(fit.axis);
    (0..n)
        .map(|i| {
            let th = angle * i as f64 / (n - 1) as f64;
            Translation3::from(fit.centre.coords)
                * UnitQuaternion::from_axis_angle(&axis, th)
                * Translation3::from(-fit.centre.coords)
                * fit.start
        })
        .collect()
}

pub(super) fn fit(demos: &[DemoPath<'_>]) -> Option<FamilyFit> {
    let fits: Vec<ArcFit> = demos.iter().map(fit_demo).collect::<Option<_>>()?;
    let k = fits.len() as f64;
    let mut axis = fits.iter().fold(Vector3::zeros(), |s, f| {
        s + if f.axis.dot(&fits[0].axis) < 0.0 {
            -f.axis
        } else {
            f.axis
        }
    });
    axis = axis.normalize();
    let centre = Point3::from(
        fits.iter()
            .fold(Vector3::zeros(), |s, f| s + f.centre.coords)
            / k,
    );
    let starts: Vec<Isometry3<f64>> = fits.iter().map(|f| f.start).collect();
    let start = fmimic_shared::geometry::average_poses(&starts, None).ok()?;
    let objects: Vec<_> = demos.iter().map(|d| (d.master, d.slave)).collect();
    // Angles signed about the common axis.
    let angles: Vec<f64> = fits
        .iter()
        .map(|f| {
            if f.axis.dot(&axis) < 0.0 {
                -f.angle
            } else {
                f.angle
            }
        })
        .collect();
    let angle_model = ParamModel::choose(&angles, &objects);
    let common = ArcFit {
        axis,
        centre,
        start,
        angle: 0.0,
    };
    let mut sq = 0.0;
    let mut longest = 0.0f64;
    for d in demos {
        let th = angle_model.value(d.master, d.slave);
        let arc: Vec<Point3<f64>> = arc_points(&common, th, 60)
            .iter()
            .map(|p| Point3::from(p.translation.vector))
            .collect();
        longest = longest.max(arc.windows(2).map(|w| (w[1] - w[0]).norm()).sum());
        sq += path_distance(&arc, &d.positions()).powi(2);
    }
    let rms_m = (sq / demos.len() as f64).sqrt();
    let duration = demos.iter().map(DemoPath::duration_s).sum::<f64>() / k;
    let radius = {
        let v = start.translation.vector - centre.coords;
        (v - axis * axis.dot(&v)).norm()
    };
    let source = format!(
        "// family: rotation_about_axis — the slave keypoint turns about a fixed axis of the master keypoint frame\n\
         // f_p\n\
         let c = [{cx}, {cy}, {cz}];\n\
         let a = [{ax}, {ay}, {az}];\n\
         let angle = {angle};\n\
         let start = {start};\n\
         let n = {n};\n\
         let duration = {duration};\n\
         // f_s\n\
         let out = [];\n\
         for i in 0..n {{\n\
         \x20   let s = i.to_float() / (n - 1).to_float();\n\
         \x20   let turn = pose_axis_angle(0.0, 0.0, 0.0, a[0], a[1], a[2], angle * s);\n\
         \x20   out.push(waypoint(duration * s, pose(c[0], c[1], c[2]) * turn * pose(-c[0], -c[1], -c[2]) * start));\n\
         }}\n\
         out\n",
        cx = num(centre.x),
        cy = num(centre.y),
        cz = num(centre.z),
        ax = num(axis.x),
        ay = num(axis.y),
        az = num(axis.z),
        angle = angle_model.expr(),
        start = pose_expr(&start),
        n = sample_count(longest),
        duration = num(duration),
    );
    Some(FamilyFit {
        family: "rotation_about_axis",
        rms_m,
        source,
        semantic: format!(
            "turn the {} by {:.0}° about an axis {:.0} mm from its keypoint on the {}",
            demos[0].slave.name,
            angles[0].to_degrees(),
            radius * 1e3,
            demos[0].master.name
        ),
        high_precision: false,
    })
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{props, waypoints};
    use super::*;

    #[test]
    fn a_door_like_arc_is_recovered() {
        let master = props("door", [0.02, 0.4, 0.5]);
        let slave = props("gripper", [0.02, 0.08, 0.02]);
        let centre = Vector3::new(0.0, -0.3, 0.0);
        let axis = Unit::new_normalize(Vector3::new(0.0, 0.0, 1.0));
        let start = Isometry3::translation(0.0, 0.0, 0.0);
        let poses: Vec<Isometry3<f64>> = (0..30)
            .map(|i| {
                let th = -1.2 * i as f64 / 29.0;
                Translation3::from(centre)
                    * UnitQuaternion::from_axis_angle(&axis, th)
                    * Translation3::from(-centre)
                    * start
            })
            .collect();
        let w = waypoints(&poses, 0.1);
        let demo = DemoPath {
            waypoints: &w,
            master: &master,
            slave: &slave,
        };
        let fit = fit(std::slice::from_ref(&demo)).unwrap();
        // Chord sag of the 60-point polyline against the true arc is about 15 µm.
        assert!(fit.rms_m < 1e-4, "{}", fit.rms_m);
        assert!(
            fit.semantic.contains("69°") || fit.semantic.contains("-69°"),
            "{}",
            fit.semantic
        );
        assert!(fit.semantic.contains("300 mm"), "{}", fit.semantic);
    }
}
