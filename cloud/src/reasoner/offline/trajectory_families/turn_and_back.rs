//! A turn about an axis and back (pouring: tip a cup over another and set it upright again;
//! turning a handle and letting it return): after an approach with a fixed orientation the
//! slave keypoint turns about a fixed axis a through a centre c by an angle θ(t) that rises to
//! its largest, θ_max, and falls back to about zero, `x(t) = T(c) · R(a, θ(t)) · T(−c) · x_s`
//! (the rotation family of [`super::arc`], whose fit of the centre it shares), then moves off.
//! The angle's course over time is the demos' mean profile θ(t) / θ_max (a pour tips fast to
//! where the contents start to move, slowly on, holds, tips back), so the program keeps the
//! demonstrated speeds. θ_max and where the turn starts are no property of the objects — the
//! demonstrator tips by 105° or by 125° and stops the carry a few millimetres short or long —
//! so with several demos they stay free (paper eq. for Φ_g = G_l(Φ_s, I, P_o), [`free_parameter`]):
//! `angle` within the demos' range (default their mean) and `shift_x`, `shift_y`, `shift_z`,
//! the start's offset from the demos' mean start in the master keypoint frame (default 0).

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use super::arc::{centre_of, poses_of};
use super::{
    DemoPath, FamilyFit, free_parameter, mean_rotation, num, path_distance, rotation_expr,
};

/// A turn smaller than this is no turn (radians).
const MIN_TURN_RAD: f64 = 0.25;
/// The turn begins at the last waypoint before the largest turn, and ends at the first after
/// it, turned at most this fraction of the largest turn from the first waypoint.
const REST_FRACTION: f64 = 0.1;
/// Samples of the angle's profile over the turn.
const PROFILE_SAMPLES: usize = 60;
/// An approach or a move off shorter than this is left out (m).
const MIN_MOVE_M: f64 = 0.001;

struct TurnFit {
    start: Isometry3<f64>,
    axis: Vector3<f64>,
    /// The centre minus the start's position.
    pivot: Vector3<f64>,
    angle: f64,
    /// θ / θ_max at `PROFILE_SAMPLES` even steps of the turn's time.
    profile: Vec<f64>,
    /// The first waypoint and the last minus the start's position.
    approach: Vector3<f64>,
    lift: Vector3<f64>,
    /// Durations of the approach, the turn and the move off (s).
    times_s: [f64; 3],
}

/// The angle of `q` about the unit `axis` (signed, −π..π).
fn angle_about(q: &UnitQuaternion<f64>, axis: &Vector3<f64>) -> f64 {
    let (w, v) = (q.w, q.imag());
    let s = if w < 0.0 { -1.0 } else { 1.0 };
    2.0 * (s * v.dot(axis)).atan2(s * w)
}

/// `values` at even steps `0..=1` over the times `u` (increasing), linearly interpolated.
fn resample(u: &[f64], values: &[f64], n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| {
            let x = k as f64 / (n - 1) as f64;
            let j = u.partition_point(|&t| t < x).clamp(1, u.len() - 1);
            let (u0, u1) = (u[j - 1], u[j]);
            let f = if u1 - u0 > 1e-12 {
                ((x - u0) / (u1 - u0)).clamp(0.0, 1.0)
            } else {
                1.0
            };
            values[j - 1] + (values[j] - values[j - 1]) * f
        })
        .collect()
}

fn fit_demo(d: &DemoPath<'_>) -> Option<TurnFit> {
    let poses = poses_of(d);
    let turned = |p: &Isometry3<f64>| p.rotation.angle_to(&poses[0].rotation);
    let angles: Vec<f64> = poses.iter().map(turned).collect();
    let m = (0..poses.len()).max_by(|&a, &b| angles[a].total_cmp(&angles[b]))?;
    let rest = REST_FRACTION * angles[m];
    if angles[m] < MIN_TURN_RAD {
        return None;
    }
    let s = (0..=m).rev().find(|&i| angles[i] <= rest)?;
    let e = (m..poses.len()).find(|&i| angles[i] <= rest)?;
    let (axis, _) = (poses[m].rotation * poses[s].rotation.inverse()).axis_angle()?;
    let axis = axis.into_inner();
    let centre = centre_of(&poses[s..=e], &poses[s], &axis)?;
    // The turn's rest: the pose at `s` turned back about the axis by its turn from the first
    // waypoint (the turn had begun by up to `REST_FRACTION` of it there).
    let back = -angle_about(&(poses[s].rotation * poses[0].rotation.inverse()), &axis);
    let undo = Translation3::from(centre.coords)
        * UnitQuaternion::from_axis_angle(&Unit::new_unchecked(axis), back)
        * Translation3::from(-centre.coords);
    let start = undo * poses[s];
    let turn_of = |p: &Isometry3<f64>| angle_about(&(p.rotation * start.rotation.inverse()), &axis);
    let angle = turn_of(&poses[m]);
    if angle < MIN_TURN_RAD {
        return None;
    }
    let t = |i: usize| d.waypoints[i].t_s;
    let span = t(e) - t(s);
    if span <= 0.0 {
        return None;
    }
    let u: Vec<f64> = (s..=e).map(|i| (t(i) - t(s)) / span).collect();
    let v: Vec<f64> = poses[s..=e].iter().map(|p| turn_of(p) / angle).collect();
    let p = |i: usize| poses[i].translation.vector;
    let p_start = start.translation.vector;
    let last = poses.len() - 1;
    Some(TurnFit {
        start,
        axis,
        pivot: centre.coords - p_start,
        angle,
        profile: resample(&u, &v, PROFILE_SAMPLES),
        approach: p(0) - p_start,
        lift: p(last) - p_start,
        times_s: [t(s) - t(0), span, t(last) - t(e)],
    })
}

pub(super) fn fit(demos: &[DemoPath<'_>]) -> Option<FamilyFit> {
    let fits: Vec<TurnFit> = demos.iter().map(fit_demo).collect::<Option<_>>()?;
    let k = fits.len() as f64;
    let first_axis = fits[0].axis;
    // Angles signed about the common axis (each demo's own axis turned to the first's side).
    let sign = |f: &TurnFit| {
        if f.axis.dot(&first_axis) < 0.0 {
            -1.0
        } else {
            1.0
        }
    };
    let axis = fits
        .iter()
        .fold(Vector3::zeros(), |s, f| s + sign(f) * f.axis)
        .normalize();
    let angles: Vec<f64> = fits.iter().map(|f| sign(f) * f.angle).collect();
    let mean = |g: &dyn Fn(&TurnFit) -> Vector3<f64>| {
        fits.iter().fold(Vector3::zeros(), |s, f| s + g(f)) / k
    };
    let pivot = mean(&|f| f.pivot);
    let start_p = mean(&|f| f.start.translation.vector);
    let (approach, lift) = (mean(&|f| f.approach), mean(&|f| f.lift));
    // Each demo's approach from its mean: where the slave came from is the end of the transit.
    let approaches: Vec<Vector3<f64>> = fits.iter().map(|f| f.approach - approach).collect();
    let (has_approach, has_lift) = (approach.norm() > MIN_MOVE_M, lift.norm() > MIN_MOVE_M);
    let time = |i: usize| fits.iter().map(|f| f.times_s[i]).sum::<f64>() / k;
    let (approach_s, duration, lift_s) = (time(0), time(1), time(2));
    let rotation = mean_rotation(&fits.iter().map(|f| f.start.rotation).collect::<Vec<_>>());
    let profile: Vec<f64> = (0..PROFILE_SAMPLES)
        .map(|i| fits.iter().map(|f| f.profile[i]).sum::<f64>() / k)
        .collect();
    let mean_angle = angles.iter().sum::<f64>() / k;
    let shifts: Vec<Vector3<f64>> = fits
        .iter()
        .map(|f| f.start.translation.vector - start_p)
        .collect();
    let unit = Unit::new_normalize(axis);
    // The path from the start `p` turned by `angle`: approach, turn out and back, move off.
    let path = |p: Vector3<f64>, angle: f64, from: Vector3<f64>| -> Vec<Point3<f64>> {
        let c = p + pivot;
        let mut out = Vec::with_capacity(PROFILE_SAMPLES + 2);
        if has_approach {
            out.push(Point3::from(p + approach + from));
        }
        for v in &profile {
            let q = UnitQuaternion::from_axis_angle(&unit, angle * v);
            out.push(Point3::from(c + q * (p - c)));
        }
        if has_lift {
            out.push(Point3::from(p + lift));
        }
        out
    };
    // Each demo with its own angle and start: with one demo these are the program's, with
    // several its free parameters.
    let sq: f64 = demos
        .iter()
        .zip(&angles)
        .zip(shifts.iter().zip(&approaches))
        .map(|((d, a), (sh, from))| {
            path_distance(&path(start_p + sh, *a, *from), &d.positions()).powi(2)
        })
        .sum();
    let rms_m = (sq / k).sqrt();
    let bounds = |g: &dyn Fn(usize) -> f64| {
        (0..fits.len())
            .map(g)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(v), h.max(v))
            })
    };
    let free = if fits.len() > 1 {
        let (lo, hi) = bounds(&|i| angles[i]);
        let mut decl = free_parameter::declare("angle", lo, hi, mean_angle);
        for (j, name) in ["shift_x", "shift_y", "shift_z"].iter().enumerate() {
            let (lo, hi) = bounds(&|i| shifts[i][j]);
            decl.push_str(&free_parameter::declare(name, lo, hi, 0.0));
        }
        if has_approach {
            for (j, name) in ["from_x", "from_y", "from_z"].iter().enumerate() {
                let (lo, hi) = bounds(&|i| approaches[i][j]);
                decl.push_str(&free_parameter::declare(name, lo, hi, 0.0));
            }
        } else {
            decl.push_str("let from_x = 0.0;\nlet from_y = 0.0;\nlet from_z = 0.0;\n");
        }
        decl
    } else {
        format!(
            "let angle = {};\nlet shift_x = 0.0;\nlet shift_y = 0.0;\nlet shift_z = 0.0;\n\
             let from_x = 0.0;\nlet from_y = 0.0;\nlet from_z = 0.0;\n",
            num(mean_angle)
        )
    };
    let v = |x: &Vector3<f64>| format!("[{}, {}, {}]", num(x.x), num(x.y), num(x.z));
    let profile_expr = profile
        .iter()
        .map(|x| num(*x))
        .collect::<Vec<_>>()
        .join(", ");
    let source = format!(
        "// family: turn_and_back — the slave keypoint turns about a fixed axis of the master keypoint frame and back\n\
         // f_p\n\
         let a = {axis};\n\
         {free}\
         // the start (the demos' mean, moved by the free shift), the centre relative to it\n\
         let p = [{sx} + shift_x, {sy} + shift_y, {sz} + shift_z];\n\
         let pivot = {pivot};\n\
         let c = [p[0] + pivot[0], p[1] + pivot[1], p[2] + pivot[2]];\n\
         let r = {rot};\n\
         // the angle's course over the turn, as a fraction of `angle` (the demos' mean)\n\
         let profile = [{profile_expr}];\n\
         let duration = {duration};\n\
         let approach = {approach};\n\
         let approach_s = {approach_s};\n\
         let lift = {lift};\n\
         let lift_s = {lift_s};\n\
         // f_s\n\
         let start = pose(p[0], p[1], p[2]) * r;\n\
         let out = [];\n\
         if approach.len() == 3 {{\n\
         \x20   out.push(waypoint(0.0, pose(p[0] + approach[0] + from_x, p[1] + approach[1] + from_y, p[2] + approach[2] + from_z) * r));\n\
         }}\n\
         let t0 = if approach.len() == 3 {{ approach_s }} else {{ 0.0 }};\n\
         let n = profile.len();\n\
         for i in 0..n {{\n\
         \x20   let s = i.to_float() / (n - 1).to_float();\n\
         \x20   let turn = pose_axis_angle(0.0, 0.0, 0.0, a[0], a[1], a[2], angle * profile[i]);\n\
         \x20   out.push(waypoint(t0 + duration * s, pose(c[0], c[1], c[2]) * turn * pose(-c[0], -c[1], -c[2]) * start));\n\
         }}\n\
         if lift.len() == 3 {{\n\
         \x20   out.push(waypoint(t0 + duration + lift_s, pose(p[0] + lift[0], p[1] + lift[1], p[2] + lift[2]) * r));\n\
         }}\n\
         out\n",
        axis = v(&axis),
        sx = num(start_p.x),
        sy = num(start_p.y),
        sz = num(start_p.z),
        pivot = v(&pivot),
        rot = rotation_expr(&rotation),
        duration = num(duration),
        approach = if has_approach {
            v(&approach)
        } else {
            "[]".into()
        },
        approach_s = num(approach_s),
        lift = if has_lift { v(&lift) } else { "[]".into() },
        lift_s = num(lift_s),
    );
    let (lo, hi) = bounds(&|i| angles[i].abs());
    let range = if fits.len() > 1 {
        format!(
            " (the demos' {:.0}–{:.0}°)",
            lo.to_degrees(),
            hi.to_degrees()
        )
    } else {
        String::new()
    };
    Some(FamilyFit {
        family: "turn_and_back",
        rms_m,
        source,
        semantic: format!(
            "turn the {} by {:.0}°{range} about an axis {:.0} mm from its keypoint over the {} and back",
            demos[0].slave.name,
            mean_angle.abs().to_degrees(),
            (pivot - axis * axis.dot(&pivot)).norm() * 1e3,
            demos[0].master.name
        ),
        high_precision: false,
    })
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{positions_of, props, run_source, waypoints};
    use super::*;
    use fmimic_shared::model::Waypoint;
    use std::collections::BTreeMap;

    /// A pour as the master keypoint frame sees it: up 10 cm onto the start `start`, a turn
    /// about an axis along y through a lip 6 cm across x from it, fast to 0.6 of `angle`, slowly
    /// on, held, back; then 3 cm up.
    fn pour(start: Vector3<f64>, angle: f64) -> Vec<Isometry3<f64>> {
        let mut out: Vec<Isometry3<f64>> = (0..10)
            .map(|i| Isometry3::translation(start.x, start.y, start.z - 0.1 + 0.01 * f64::from(i)))
            .collect();
        let lip = start + Vector3::new(0.06, 0.0, -0.02);
        let axis = Vector3::y_axis();
        let at = |th: f64| {
            Translation3::from(lip)
                * UnitQuaternion::from_axis_angle(&axis, th)
                * Translation3::from(-lip)
                * Isometry3::translation(start.x, start.y, start.z)
        };
        let smooth = |u: f64| u * u * (3.0 - 2.0 * u);
        for i in 1..=12 {
            out.push(at(0.6 * angle * smooth(f64::from(i) / 12.0)));
        }
        for i in 1..=25 {
            out.push(at(angle * (0.6 + 0.4 * smooth(f64::from(i) / 25.0))));
        }
        for _ in 0..8 {
            out.push(at(angle));
        }
        for i in 1..=12 {
            out.push(at(angle * (1.0 - smooth(f64::from(i) / 12.0))));
        }
        for i in 1..=5 {
            out.push(Isometry3::translation(
                start.x,
                start.y,
                start.z + 0.006 * f64::from(i),
            ));
        }
        out
    }

    fn run(source: &str, params: BTreeMap<String, f64>) -> Vec<Waypoint> {
        run_source(
            source,
            "turn_and_back",
            props("cup", [0.1, 0.1, 0.065]),
            props("cup", [0.06, 0.06, 0.08]),
            params,
        )
    }

    fn positions(w: &[Waypoint]) -> Vec<Point3<f64>> {
        positions_of(w)
    }

    #[test]
    fn pours_by_different_angles_from_different_spots_share_one_program() {
        let master = props("target cup", [0.1, 0.1, 0.065]);
        let slave = props("source cup", [0.06, 0.06, 0.08]);
        let one = waypoints(&pour(Vector3::new(0.0, 0.0, 0.0), 2.0), 0.1);
        let demo = DemoPath {
            waypoints: &one,
            master: &master,
            slave: &slave,
        };
        let fit1 = fit(std::slice::from_ref(&demo)).expect("a turn and back");
        assert!(fit1.rms_m < 5e-4, "{}", fit1.rms_m);
        assert!(free_parameter::declared(&fit1.source).is_empty());
        assert!(fit1.semantic.contains("115°"), "{}", fit1.semantic);
        // The program tips as far as the demo and comes back upright.
        let got = run(&fit1.source, BTreeMap::new());
        let turn = |w: &Waypoint| w.master_keypoint_from_slave_keypoint.rotation.angle();
        let most = got.iter().map(turn).fold(0.0f64, f64::max);
        assert!((most - 2.0).abs() < 0.01, "{most}");
        assert!(turn(&got[got.len() - 1]) < 0.01);
        assert!(path_distance(&positions(&got), &demo.positions()) < 5e-4);

        // Five pours by 1.8–2.2 rad from starts up to 6 mm apart.
        let spots = [
            (Vector3::new(0.0, 0.0, 0.0), 1.8),
            (Vector3::new(0.004, -0.003, 0.002), 2.2),
            (Vector3::new(-0.003, 0.005, -0.004), 2.0),
            (Vector3::new(0.006, 0.001, 0.003), 1.9),
            (Vector3::new(-0.002, -0.004, 0.001), 2.1),
        ];
        let ws: Vec<Vec<Waypoint>> = spots
            .iter()
            .map(|(p, a)| waypoints(&pour(*p, *a), 0.1))
            .collect();
        let demos: Vec<DemoPath<'_>> = ws
            .iter()
            .map(|w| DemoPath {
                waypoints: w,
                master: &master,
                slave: &slave,
            })
            .collect();
        let fit5 = fit(&demos).expect("one turn and back for five pours");
        assert!(fit5.rms_m < 1e-3, "{}", fit5.rms_m);
        let free = free_parameter::declared(&fit5.source);
        let names: Vec<&str> = free.iter().map(|(n, _, _)| n.as_str()).collect();
        assert_eq!(
            names,
            [
                "angle", "shift_x", "shift_y", "shift_z", "from_x", "from_y", "from_z"
            ]
        );
        assert!(
            (free[0].1 - 1.8).abs() < 0.01 && (free[0].2 - 2.2).abs() < 0.01,
            "{free:?}"
        );
        // The default tips by the demos' mean; the widest pour with its own angle and start.
        let most = run(&fit5.source, BTreeMap::new())
            .iter()
            .map(turn)
            .fold(0.0f64, f64::max);
        assert!((most - 2.0).abs() < 0.01, "{most}");
        let own: BTreeMap<String, f64> = [
            ("angle", 2.2),
            ("shift_x", 0.004 - 0.001),
            ("shift_y", -0.003 + 0.0002),
            ("shift_z", 0.002 - 0.0004),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v))
        .collect();
        let got = run(&fit5.source, own);
        assert!(path_distance(&positions(&got), &demos[1].positions()) < 1e-3);
        // Without its own angle, the widest pour is missed by more than the learner's 5 mm.
        let default = run(&fit5.source, BTreeMap::new());
        assert!(path_distance(&positions(&default), &demos[1].positions()) > 3e-3);
    }
}
