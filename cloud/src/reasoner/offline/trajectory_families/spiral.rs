//! Planar spiral (spreading, wiping a round surface): in a plane of the master keypoint frame
//! the slave keypoint turns about a centre c with a radius that grows linearly with the angle,
//! `r(θ) = r_0 + (r_1 − r_0)(θ − θ_0)/(θ_1 − θ_0)` (an Archimedean spiral), at least one full
//! turn, with a constant orientation. The outer radius is a parameter model — the paper's
//! example "radius = k · the pie's size" is what the model picks when demos on pies of
//! different sizes show it.
//!
//! The spiral is the demo's contact plateau: the longest run of waypoints within
//! `PLATEAU_BAND_M` of the deepest depth along the approach (the keypoint frame's z, eq. for
//! z_s). What comes before it (the final approach down onto the surface) and after it (the
//! lift) is kept as one move each, the demos' mean offset from the spiral's start and end.

use nalgebra::{Matrix3, Point3, Vector3};

use super::{
    DemoPath, FamilyFit, ParamModel, constant_rotation, free_parameter, num, path_distance,
    rotation_expr, sample_count,
};

const MAX_ROTATION_SPREAD_RAD: f64 = 0.26;
const MAX_OUT_OF_PLANE_M: f64 = 0.006;
const MIN_TURNS: f64 = 1.0;
/// Waypoints this close to the deepest depth along z are on the surface (m).
const PLATEAU_BAND_M: f64 = 0.004;
/// An approach or lift shorter than this is left out (m).
const MIN_MOVE_M: f64 = 0.001;

struct SpiralFit {
    centre: Point3<f64>,
    e1: Vector3<f64>,
    e2: Vector3<f64>,
    theta0: f64,
    theta1: f64,
    r0: f64,
    r1: f64,
    rms: f64,
    /// First waypoint minus the spiral's start, last waypoint minus its end (keypoint frame).
    approach: Vector3<f64>,
    lift: Vector3<f64>,
    /// Durations of the approach, the spiral and the lift (s).
    times_s: [f64; 3],
}

impl SpiralFit {
    fn point(&self, th: f64, r: f64) -> Point3<f64> {
        self.centre + r * (th.cos() * self.e1 + th.sin() * self.e2)
    }
}

/// The smallest and the largest of `values`.
fn bounds(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    values
        .into_iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        })
}

/// The longest run of consecutive points within `PLATEAU_BAND_M` of the deepest z.
fn contact_plateau(points: &[Point3<f64>]) -> Option<(usize, usize)> {
    let deepest = points.iter().map(|p| p.z).max_by(f64::total_cmp)?;
    let mut best: Option<(usize, usize)> = None;
    let mut start: Option<usize> = None;
    for (i, p) in points.iter().enumerate() {
        if p.z >= deepest - PLATEAU_BAND_M {
            let a = *start.get_or_insert(i);
            if best.is_none_or(|(x, y)| i - a > y - x) {
                best = Some((a, i));
            }
        } else {
            start = None;
        }
    }
    best
}

/// Angles about `c` unwrapped, and the linear radius law's fit.
fn fit_about(
    points: &[Point3<f64>],
    c: &Point3<f64>,
    e1: &Vector3<f64>,
    e2: &Vector3<f64>,
) -> Option<SpiralFit> {
    let mut thetas = Vec::with_capacity(points.len());
    let mut radii = Vec::with_capacity(points.len());
    let mut last: Option<f64> = None;
    for p in points {
        let v = p - c;
        let (x, y) = (v.dot(e1), v.dot(e2));
        let mut th = y.atan2(x);
        if let Some(prev) = last {
            while th - prev > std::f64::consts::PI {
                th -= 2.0 * std::f64::consts::PI;
            }
            while th - prev < -std::f64::consts::PI {
                th += 2.0 * std::f64::consts::PI;
            }
        }
        last = Some(th);
        thetas.push(th);
        radii.push((x * x + y * y).sqrt());
    }
    let (t0, t1) = (thetas[0], thetas[thetas.len() - 1]);
    if (t1 - t0).abs() < MIN_TURNS * 2.0 * std::f64::consts::PI {
        return None;
    }
    // r = a + b θ by least squares.
    let n = thetas.len() as f64;
    let (st, sr) = (thetas.iter().sum::<f64>(), radii.iter().sum::<f64>());
    let stt: f64 = thetas.iter().map(|t| t * t).sum();
    let str_: f64 = thetas.iter().zip(&radii).map(|(t, r)| t * r).sum();
    let den = n * stt - st * st;
    if den.abs() < 1e-12 {
        return None;
    }
    let b = (n * str_ - st * sr) / den;
    let a = (sr - b * st) / n;
    let sq: f64 = thetas
        .iter()
        .zip(points)
        .map(|(th, p)| {
            let r = a + b * th;
            let q = c + r * (th.cos() * e1 + th.sin() * e2);
            (p - q).norm_squared()
        })
        .sum();
    Some(SpiralFit {
        centre: *c,
        e1: *e1,
        e2: *e2,
        theta0: t0,
        theta1: t1,
        r0: a + b * t0,
        r1: a + b * t1,
        rms: (sq / n).sqrt(),
        approach: Vector3::zeros(),
        lift: Vector3::zeros(),
        times_s: [0.0; 3],
    })
}

fn fit_demo(d: &DemoPath<'_>) -> Option<SpiralFit> {
    let all = d.positions();
    let (a, b) = contact_plateau(&all)?;
    let points = all[a..=b].to_vec();
    let n = points.len() as f64;
    if points.len() < 12 {
        return None;
    }
    let centroid = Point3::from(points.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n);
    let mut cov = Matrix3::zeros();
    for p in &points {
        let v = p - centroid;
        cov += v * v.transpose();
    }
    let eig = cov.symmetric_eigen();
    let k = eig.eigenvalues.imin();
    let mut normal = eig.eigenvectors.column(k).into_owned().normalize();
    // One side for every demo (toward +z, the approach), so the turning sense compares.
    if normal.z < 0.0 {
        normal = -normal;
    }
    let off_plane = (points
        .iter()
        .map(|p| (p - centroid).dot(&normal).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    if off_plane > MAX_OUT_OF_PLANE_M {
        return None;
    }
    let seed = if Vector3::x().cross(&normal).norm() > 0.3 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = (seed - normal * normal.dot(&seed)).normalize();
    let e2 = normal.cross(&e1);
    // Centre: a coarse then a fine grid about the centroid in the plane.
    let mut best: Option<SpiralFit> = None;
    let mut centre = centroid;
    for (half, step) in [(0.04f64, 0.005f64), (0.005, 0.001)] {
        let steps = (half / step).round() as i32;
        let around = centre;
        for i in -steps..=steps {
            for j in -steps..=steps {
                let c = around + e1 * (f64::from(i) * step) + e2 * (f64::from(j) * step);
                if let Some(f) = fit_about(&points, &c, &e1, &e2)
                    && best.as_ref().is_none_or(|b| f.rms < b.rms)
                {
                    centre = c;
                    best = Some(f);
                }
            }
        }
    }
    let mut f = best?;
    let t = |i: usize| d.waypoints[i].t_s;
    f.approach = all[0] - f.point(f.theta0, f.r0);
    f.lift = all[all.len() - 1] - f.point(f.theta1, f.r1);
    f.times_s = [t(a) - t(0), t(b) - t(a), t(all.len() - 1) - t(b)];
    Some(f)
}

pub(super) fn fit(demos: &[DemoPath<'_>]) -> Option<FamilyFit> {
    // The slave keeps its orientation along each demo's spiral; across demos it may be held
    // turned about the approach (a brush grasped at another yaw), which the path does not
    // depend on: the first demo's orientation is the program's (the uniform ℱ of the first).
    let rotations: Vec<_> = demos
        .iter()
        .map(|d| constant_rotation(std::slice::from_ref(d), MAX_ROTATION_SPREAD_RAD))
        .collect::<Option<_>>()?;
    let r = rotations[0];
    let fits: Vec<SpiralFit> = demos.iter().map(fit_demo).collect::<Option<_>>()?;
    let objects: Vec<_> = demos.iter().map(|d| (d.master, d.slave)).collect();
    let first = &fits[0];
    // Express every demo's spiral in the first one's plane axes so the parameters compare.
    let m = |f: &dyn Fn(&SpiralFit) -> f64| {
        ParamModel::choose(&fits.iter().map(f).collect::<Vec<_>>(), &objects)
    };
    let cx = m(&|f| f.centre.x);
    let cy = m(&|f| f.centre.y);
    let cz = m(&|f| f.centre.z);
    let r0 = m(&|f| f.r0);
    let r1 = m(&|f| f.r1);
    let k = fits.len() as f64;
    let mean_theta0 = fits.iter().map(|f| f.theta0).sum::<f64>() / k;
    let sweeps: Vec<f64> = fits.iter().map(|f| f.theta1 - f.theta0).collect();
    let mean = |g: &dyn Fn(&SpiralFit) -> Vector3<f64>| {
        fits.iter().fold(Vector3::zeros(), |s, f| s + g(f)) / k
    };
    let (approach, lift) = (mean(&|f| f.approach), mean(&|f| f.lift));
    let time = |i: usize| fits.iter().map(|f| f.times_s[i]).sum::<f64>() / k;
    let (approach_s, duration, lift_s) = (time(0), time(1), time(2));
    let (has_approach, has_lift) = (approach.norm() > MIN_MOVE_M, lift.norm() > MIN_MOVE_M);
    // The path of the spiral from `theta0` over `sweep` on demo `d`'s objects.
    let model_centre = |d: &DemoPath<'_>| {
        Point3::new(
            cx.value(d.master, d.slave),
            cy.value(d.master, d.slave),
            cz.value(d.master, d.slave),
        )
    };
    let path_on = |d: &DemoPath<'_>, theta0: f64, sweep: f64, shift: [f64; 2], samples: usize| {
        let c = model_centre(d) + shift[0] * first.e1 + shift[1] * first.e2;
        let (a, b) = (r0.value(d.master, d.slave), r1.value(d.master, d.slave));
        let last = (samples - 1) as f64;
        let mut pts: Vec<Point3<f64>> = (0..samples)
            .map(|i| {
                let s = i as f64 / last;
                let th = theta0 + sweep * s;
                c + (a + (b - a) * s) * (th.cos() * first.e1 + th.sin() * first.e2)
            })
            .collect();
        let length: f64 = pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        if has_approach {
            pts.insert(0, pts[0] + approach);
        }
        if has_lift {
            pts.push(pts[pts.len() - 1] + lift);
        }
        (pts, length)
    };
    // The start angle and the number of turns are no property of the objects: the demos start
    // anywhere and turn 3½ or 5 times. With one demo they are its own; with several, the
    // demos' mean, and both stay free (below).
    let (theta0, sweep) = (mean_theta0, sweeps.iter().sum::<f64>() / k);
    let longest = demos
        .iter()
        .map(|d| path_on(d, theta0, sweep, [0.0; 2], 200).1)
        .fold(0.0f64, f64::max);
    // With several demos the start and the sweep stay free (`free_parameter`), each demo
    // reproduced with its own; the defaults are the pair above.
    let free = fits.len() > 1;
    // Each demo's centre across the plane from the model's (the demonstrator aims by eye).
    let shifts: Vec<[f64; 2]> = demos
        .iter()
        .zip(&fits)
        .map(|(d, f)| {
            let off = f.centre - model_centre(d);
            [off.dot(&first.e1), off.dot(&first.e2)]
        })
        .collect();
    let range = |k: usize| bounds(shifts.iter().map(|s| s[k]));
    // Each demo against the spiral with its own start, sweep and centre: with one demo these
    // are the program's, with several they are its free parameters.
    let rms_m = {
        let sq: f64 = demos
            .iter()
            .zip(&fits)
            .zip(&shifts)
            .map(|((d, f), shift)| {
                let own = path_on(d, f.theta0, f.theta1 - f.theta0, *shift, 200).0;
                path_distance(&own, &d.positions()).powi(2)
            })
            .sum();
        (sq / k).sqrt()
    };
    let (start_and_sweep, sweep_range) = if free {
        let (lo, hi) = bounds(sweeps.iter().copied());
        let pi = std::f64::consts::PI;
        (
            format!(
                "{}{}{}{}",
                free_parameter::declare("theta0", theta0 - pi, theta0 + pi, theta0),
                free_parameter::declare("sweep", lo, hi, sweep),
                free_parameter::declare("centre_u", range(0).0, range(0).1, 0.0),
                free_parameter::declare("centre_v", range(1).0, range(1).1, 0.0),
            ),
            format!(
                " (the demos' {:.1}–{:.1}, from any start)",
                lo.abs().min(hi.abs()) / (2.0 * pi),
                lo.abs().max(hi.abs()) / (2.0 * pi)
            ),
        )
    } else {
        (
            format!(
                "let theta0 = {};\nlet sweep = {};\nlet centre_u = 0.0;\nlet centre_v = 0.0;\n",
                num(theta0),
                num(sweep)
            ),
            String::new(),
        )
    };
    let v = |x: &Vector3<f64>| format!("[{}, {}, {}]", num(x.x), num(x.y), num(x.z));
    let source = format!(
        "// family: spiral — an Archimedean spiral of the slave keypoint in a plane of the master keypoint frame\n\
         // f_p\n\
         let e1 = {e1};\n\
         let e2 = {e2};\n\
         {start_and_sweep}\
         // the centre, moved across the plane by the free centre_u, centre_v\n\
         let c = [{cx} + centre_u * e1[0] + centre_v * e2[0], {cy} + centre_u * e1[1] + centre_v * e2[1], {cz} + centre_u * e1[2] + centre_v * e2[2]];\n\
         let r0 = {r0};\n\
         let r1 = {r1};\n\
         let r = {rot};\n\
         let n = {n};\n\
         let duration = {duration};\n\
         // the final approach onto the surface and the lift off it: the demos' mean moves\n\
         let approach = {approach};\n\
         let approach_s = {approach_s};\n\
         let lift = {lift};\n\
         let lift_s = {lift_s};\n\
         // f_s\n\
         let spiral = [];\n\
         for i in 0..n {{\n\
         \x20   let s = i.to_float() / (n - 1).to_float();\n\
         \x20   let th = theta0 + sweep * s;\n\
         \x20   let rad = r0 + (r1 - r0) * s;\n\
         \x20   let x = c[0] + rad * (cos(th) * e1[0] + sin(th) * e2[0]);\n\
         \x20   let y = c[1] + rad * (cos(th) * e1[1] + sin(th) * e2[1]);\n\
         \x20   let z = c[2] + rad * (cos(th) * e1[2] + sin(th) * e2[2]);\n\
         \x20   spiral.push([s, x, y, z]);\n\
         }}\n\
         let out = [];\n\
         let first = spiral[0];\n\
         let last = spiral[n - 1];\n\
         if approach.len() == 3 {{\n\
         \x20   out.push(waypoint(0.0, pose(first[1] + approach[0], first[2] + approach[1], first[3] + approach[2]) * r));\n\
         }}\n\
         let t0 = if approach.len() == 3 {{ approach_s }} else {{ 0.0 }};\n\
         for p in spiral {{\n\
         \x20   out.push(waypoint(t0 + duration * p[0], pose(p[1], p[2], p[3]) * r));\n\
         }}\n\
         if lift.len() == 3 {{\n\
         \x20   out.push(waypoint(t0 + duration + lift_s, pose(last[1] + lift[0], last[2] + lift[1], last[3] + lift[2]) * r));\n\
         }}\n\
         out\n",
        cx = cx.expr(),
        cy = cy.expr(),
        cz = cz.expr(),
        e1 = v(&first.e1),
        e2 = v(&first.e2),
        r0 = r0.expr(),
        r1 = r1.expr(),
        rot = rotation_expr(&r),
        n = sample_count(longest),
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
    Some(FamilyFit {
        family: "spiral",
        rms_m,
        source,
        semantic: format!(
            "move the {} in a spiral of {:.1} turns{sweep_range} out to a radius of {:.0} mm over the {}",
            demos[0].slave.name,
            sweep.abs() / (2.0 * std::f64::consts::PI),
            first.r1 * 1e3,
            demos[0].master.name
        ),
        high_precision: false,
    })
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{props, waypoints};
    use super::*;
    use nalgebra::Isometry3;

    #[test]
    fn an_archimedean_spiral_is_recovered() {
        let master = props("pie", [0.2, 0.2, 0.02]);
        let slave = props("spoon", [0.15, 0.03, 0.02]);
        let poses: Vec<Isometry3<f64>> = (0..120)
            .map(|i| {
                let s = i as f64 / 119.0;
                let th = 0.3 + 3.0 * std::f64::consts::PI * s;
                let r = 0.01 + 0.07 * s;
                Isometry3::translation(0.02 + r * th.cos(), -0.01 + r * th.sin(), -0.005)
            })
            .collect();
        let w = waypoints(&poses, 0.05);
        let demo = DemoPath {
            waypoints: &w,
            master: &master,
            slave: &slave,
        };
        let fit = fit(std::slice::from_ref(&demo)).unwrap();
        assert!(fit.rms_m < 0.001, "{}", fit.rms_m);
        assert!(fit.semantic.contains("1.5 turns"), "{}", fit.semantic);
    }

    /// A brush demo as the keypoint frame sees it: down 5 cm onto the surface (z = 0; the
    /// keypoint's z points into the master), `turns` of a spiral out to 58 mm from `phase`, up
    /// 6 cm.
    fn brush_demo(turns: f64, phase: f64) -> Vec<Isometry3<f64>> {
        let mut poses = vec![
            Isometry3::translation(0.0, 0.0, -0.05),
            Isometry3::translation(0.0, 0.0, -0.025),
        ];
        let n = 150;
        for i in 0..n {
            let s = f64::from(i) / f64::from(n - 1);
            let th = phase + 2.0 * std::f64::consts::PI * turns * s;
            let r = 0.058 * s;
            // The demonstrator's hand wavers by up to 1 mm in depth.
            let z = 0.001 * (7.0 * s).sin();
            poses.push(Isometry3::translation(r * th.cos(), r * th.sin(), z));
        }
        let end = poses[poses.len() - 1].translation.vector;
        poses.push(Isometry3::translation(end.x, end.y, -0.06));
        poses
    }

    fn run(
        source: &str,
        master: &fmimic_shared::model::ObjectProperties,
        slave: &fmimic_shared::model::ObjectProperties,
    ) -> Vec<Point3<f64>> {
        run_with(source, master, slave, Default::default())
    }

    fn run_with(
        source: &str,
        master: &fmimic_shared::model::ObjectProperties,
        slave: &fmimic_shared::model::ObjectProperties,
        params: std::collections::BTreeMap<String, f64>,
    ) -> Vec<Point3<f64>> {
        use fmimic_shared::model::{ProgramLanguage, SkillProgram};
        use fmimic_shared::program::{ProgramInputs, ProgramLimits, run_program};
        let program = SkillProgram {
            language: ProgramLanguage::Rhai,
            source: source.to_owned(),
            family: "spiral".into(),
        };
        let inputs = ProgramInputs {
            master: master.clone(),
            slave: slave.clone(),
            master_keypoint: Isometry3::identity(),
            slave_keypoint: Isometry3::identity(),
            params,
        };
        run_program(&program, &inputs, &ProgramLimits::default())
            .unwrap()
            .iter()
            .map(|w| Point3::from(w.master_keypoint_from_slave_keypoint.translation.vector))
            .collect()
    }

    #[test]
    fn the_spiral_keeps_its_approach_and_lift_and_covers_the_demos() {
        let master = props("pan", [0.26, 0.19, 0.035]);
        let slave = props("brush", [0.032, 0.024, 0.092]);
        let one = brush_demo(4.0, 0.5);
        let w = waypoints(&one, 0.05);
        let demo = DemoPath {
            waypoints: &w,
            master: &master,
            slave: &slave,
        };
        let one_fit = fit(std::slice::from_ref(&demo)).expect("a spiral");
        assert!(one_fit.rms_m < 0.001, "{}", one_fit.rms_m);
        let got = run(&one_fit.source, &master, &slave);
        let want = demo.positions();
        assert!(path_distance(&got, &want) < 0.001);
        // It starts above the centre and ends above the rim, as the demo does.
        assert!((got[0] - want[0]).norm() < 0.002, "{:?}", got[0]);
        assert!((got[got.len() - 1] - want[want.len() - 1]).norm() < 0.002);

        // Five demos with 3.5–5 turns from random phases: one spiral within the learner's 5 mm.
        let demos_poses: Vec<Vec<Isometry3<f64>>> =
            [(3.5, 0.3), (4.2, 2.0), (5.0, -1.2), (3.8, 3.0), (4.6, -2.5)]
                .iter()
                .map(|&(t, p)| brush_demo(t, p))
                .collect();
        let ws: Vec<Vec<fmimic_shared::model::Waypoint>> =
            demos_poses.iter().map(|p| waypoints(p, 0.05)).collect();
        let demos: Vec<DemoPath<'_>> = ws
            .iter()
            .map(|w| DemoPath {
                waypoints: w,
                master: &master,
                slave: &slave,
            })
            .collect();
        let five_fit = fit(&demos).expect("a spiral of five demos");
        // Each demo reproduced with its own start and sweep, which stay free in the program.
        assert!(five_fit.rms_m < 0.002, "{}", five_fit.rms_m);
        let free = free_parameter::declared(&five_fit.source);
        let names: Vec<&str> = free.iter().map(|(n, _, _)| n.as_str()).collect();
        assert_eq!(
            names,
            ["theta0", "sweep", "centre_u", "centre_v"],
            "{}",
            five_fit.source
        );
        let turns = |s: f64| s / (2.0 * std::f64::consts::PI);
        let (lo, hi) = (turns(free[1].1), turns(free[1].2));
        assert!(
            (lo - 3.5).abs() < 0.5 && (hi - 5.0).abs() < 0.5,
            "{lo} {hi}"
        );
        // As the learner checks it: each demo with its best start and sweep in their ranges.
        for d in &demos {
            let mut best = f64::INFINITY;
            for i in 0..=24 {
                for j in 0..=12 {
                    let at = |(_, lo, hi): &(String, f64, f64), s: f64| lo + (hi - lo) * s;
                    let params = [
                        ("theta0".to_owned(), at(&free[0], f64::from(i) / 24.0)),
                        ("sweep".to_owned(), at(&free[1], f64::from(j) / 12.0)),
                    ];
                    let got = run_with(&five_fit.source, &master, &slave, params.into());
                    best = best.min(path_distance(&got, &d.positions()));
                }
            }
            assert!(best < 0.003, "{best}");
        }
        let got = run(&five_fit.source, &master, &slave);
        // It reaches the demos' outer radius.
        let reach = got
            .iter()
            .filter(|p| p.z > -0.004)
            .map(|p| p.x.hypot(p.y))
            .fold(0.0f64, f64::max);
        assert!((reach - 0.058).abs() < 0.003, "{reach}");
    }
}
