//! A stroke (sweeping crumbs into a dustpan area, pushing a puck along): the slave keypoint,
//! put down on the master, is pushed along a straight line d at one height over it, then
//! lifted off along n, with a fixed orientation. Where a stroke runs — its lane across d, where
//! it starts and ends along d, how far it drifts across and how high the tool is lifted — is
//! no property of the objects: a person sweeps a lane for the crumbs they see, starts behind
//! the last of them and stops somewhere inside the area. With several demos those stay free
//! (paper eq. for Φ_g = G_l(Φ_s, I, P_o), [`free_parameter`]), bounded by the demos' range:
//! `lane`, `drift`, `end` and `lift` default to the demos' mean, `start` to the furthest back
//! a demo started (a stroke that starts further back pushes all that a shorter one does). The
//! direction, the height and the speed are the demos' mean; the learner checks every demo with
//! its own values in the ranges. With one demo nothing is free and the stroke is that demo's.
//!
//! The frame: d is the demos' mean chord from the put-down to the end of the push, n the mean
//! lift across d, l = d × n across the lane. A demo's push ends where its path turns into the
//! lift ([`Split`]).

use nalgebra::{Point3, Vector3};

use super::{
    DemoPath, FamilyFit, constant_rotation, free_parameter, num, path_distance, rotation_expr,
    sample_count,
};

/// Largest rotation away from the mean orientation a stroke may carry (radians).
const MAX_ROTATION_SPREAD_RAD: f64 = 0.35;
/// A push shorter than this is no stroke (m).
const MIN_STROKE_M: f64 = 0.02;
/// A lift shorter than this is left out (m).
const MIN_LIFT_M: f64 = 0.002;
/// A waypoint this close to a candidate corner's two segments bends with it (m).
const CORNER_INLIER_M: f64 = 0.01;
/// Samples on the model path per demo when the fit is scored.
const SCORE_SAMPLES: usize = 60;

/// One demo's stroke in the stroke frame (d, l, n).
#[derive(Debug, Clone, Copy)]
struct Stroke {
    start: f64,
    end: f64,
    lane: f64,
    drift: f64,
    height: f64,
    lift: f64,
    lift_along: f64,
    push_s: f64,
    lift_s: f64,
}

/// A demo's path split at the end of its push.
struct Split {
    points: Vec<Point3<f64>>,
    times: Vec<f64>,
    /// The waypoint the push ends at: the corner of the path — the waypoint whose two-segment
    /// path from the first to the last passes within `CORNER_INLIER_M` of the most waypoints,
    /// of those the farthest from the chord from the first to the last (the last, when it is
    /// not `MIN_LIFT_M` off it: a push without a lift).
    end: usize,
}

impl Split {
    fn of(d: &DemoPath<'_>) -> Option<Self> {
        let points = d.positions();
        let last = points.len().checked_sub(1)?;
        let (a, b) = (points[0], points[last]);
        let off = |q: &Point3<f64>| super::distance_to_segment(q, &a, &b);
        // The corner most of the path bends at: a few frames the tracker fitted the tool
        // elsewhere lie far off the chord but on no push-and-lift through them.
        let inliers = |i: usize| {
            let corner = [a, points[i], b];
            points
                .iter()
                .filter(|q| super::distance_to_polyline(q, &corner) <= CORNER_INLIER_M)
                .count()
        };
        let end = (0..=last)
            .map(|i| (inliers(i), off(&points[i]), i))
            .max_by(|x, y| x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)))
            .map(|(_, _, i)| i)
            .filter(|&i| off(&points[i]) >= MIN_LIFT_M)
            .unwrap_or(last);
        let times = d.waypoints.iter().map(|w| w.t_s).collect();
        Some(Self { points, times, end })
    }

    /// The put-down, the end of the push and the last point.
    fn ends(&self) -> [&Point3<f64>; 3] {
        let p = &self.points;
        [&p[0], &p[self.end], &p[p.len() - 1]]
    }
}

/// A point of the stroke frame: `along` d, `across` l, `up` n.
fn at(frame: &[Vector3<f64>; 3], along: f64, across: f64, up: f64) -> Point3<f64> {
    Point3::from(frame[0] * along + frame[1] * across + frame[2] * up)
}

/// The model path of one stroke.
fn model_path(frame: &[Vector3<f64>; 3], s: &Stroke, height: f64) -> Vec<Point3<f64>> {
    let n = SCORE_SAMPLES;
    let mut out: Vec<Point3<f64>> = (0..n)
        .map(|i| {
            let u = i as f64 / (n - 1) as f64;
            at(
                frame,
                s.start + (s.end - s.start) * u,
                s.lane + s.drift * u,
                height,
            )
        })
        .collect();
    if s.lift > MIN_LIFT_M {
        out.extend((1..n / 3).map(|i| {
            let u = i as f64 / (n / 3 - 1) as f64;
            at(
                frame,
                s.end + s.lift_along * u,
                s.lane + s.drift,
                height + s.lift * u,
            )
        }));
    }
    out
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    s / n.max(1) as f64
}

fn range(v: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    (
        v.clone().fold(f64::INFINITY, f64::min),
        v.fold(f64::NEG_INFINITY, f64::max),
    )
}

pub(super) fn fit(demos: &[DemoPath<'_>]) -> Option<FamilyFit> {
    // A held object's motion (a carry) is no push of a tool over a master.
    if demos.iter().any(|d| d.slave.category == "gripper") {
        return None;
    }
    let r = constant_rotation(demos, MAX_ROTATION_SPREAD_RAD)?;
    let splits: Vec<Split> = demos.iter().map(Split::of).collect::<Option<_>>()?;
    // d: the mean chord of the pushes, each at least `MIN_STROKE_M`.
    let mut chord = Vector3::zeros();
    for [p0, p1, _] in splits.iter().map(Split::ends) {
        let c = p1 - p0;
        if c.norm() < MIN_STROKE_M {
            return None;
        }
        chord += c.normalize();
    }
    let d = chord.try_normalize(1e-9)?;
    // n: the mean lift across d; without a lift, the master keypoint frame's x across d.
    let lift: Vector3<f64> = splits
        .iter()
        .map(|s| {
            let [_, p1, p2] = s.ends();
            let v = p2 - p1;
            v - d * d.dot(&v)
        })
        .sum();
    let n = lift
        .try_normalize(MIN_LIFT_M)
        .or_else(|| (Vector3::x() - d * d.x).try_normalize(1e-6))?;
    let l = d.cross(&n);
    let frame = [d, l, n];
    let strokes: Vec<Stroke> = splits
        .iter()
        .map(|s| {
            let c = |p: &Point3<f64>, k: usize| p.coords.dot(&frame[k]);
            let [p0, p1, p2] = s.ends();
            let (t0, t1, t2) = (s.times[0], s.times[s.end], s.times[s.times.len() - 1]);
            Stroke {
                start: c(p0, 0),
                end: c(p1, 0),
                lane: c(p0, 1),
                drift: c(p1, 1) - c(p0, 1),
                height: mean(s.points[..=s.end].iter().map(|q| c(q, 2))),
                lift: c(p2, 2) - c(p1, 2),
                lift_along: c(p2, 0) - c(p1, 0),
                push_s: t1 - t0,
                lift_s: t2 - t1,
            }
        })
        .collect();
    let height = mean(strokes.iter().map(|s| s.height));
    let speed = mean(
        strokes
            .iter()
            .filter(|s| s.push_s > 0.0)
            .map(|s| (s.end - s.start).abs() / s.push_s),
    );
    if speed <= 0.0 {
        return None;
    }
    let lift_s = mean(strokes.iter().map(|s| s.lift_s));
    let lift_along = mean(strokes.iter().map(|s| s.lift_along));
    // Each demo against the model with its own values (the learner checks the program so).
    let mut sq = 0.0;
    for (demo, s) in demos.iter().zip(&strokes) {
        let s = Stroke { lift_along, ..*s };
        sq += path_distance(&model_path(&frame, &s, height), &demo.positions()).powi(2);
    }
    let rms_m = (sq / demos.len() as f64).sqrt();
    // The free values: the demos' range, defaults as the module says.
    let values = |f: fn(&Stroke) -> f64| strokes.iter().map(f);
    let mut decl = String::new();
    let mut free = |name: &str, f: fn(&Stroke) -> f64, default: f64| {
        let (lo, hi) = range(values(f));
        if demos.len() > 1 {
            decl.push_str(&free_parameter::declare(name, lo, hi, default));
        } else {
            decl.push_str(&format!("let {name} = {};\n", num(default)));
        }
    };
    free("lane", |s| s.lane, mean(values(|s| s.lane)));
    free("start", |s| s.start, range(values(|s| s.start)).0);
    free("end", |s| s.end, mean(values(|s| s.end)));
    free("drift", |s| s.drift, mean(values(|s| s.drift)));
    free("lift", |s| s.lift, mean(values(|s| s.lift)));
    let longest = strokes
        .iter()
        .map(|s| (s.end - s.start).abs())
        .fold(0.0, f64::max);
    let highest = strokes.iter().map(|s| s.lift).fold(0.0, f64::max);
    let v = |x: &Vector3<f64>| format!("[{}, {}, {}]", num(x.x), num(x.y), num(x.z));
    let source = format!(
        "// family: stroke — a push along d at one height over the master, then a lift along n\n\
         // f_p\n\
         let d = {d};\n\
         let l = {l};\n\
         let n = {n};\n\
         let height = {height};\n\
         let lift_along = {lift_along};\n\
         let speed = {speed};\n\
         let lift_time = {lift_s};\n\
         {decl}\
         let r = {rot};\n\
         let ns = {ns};\n\
         let nl = {nl};\n\
         // f_s\n\
         let push_time = if end > start {{ (end - start) / speed }} else {{ (start - end) / speed }};\n\
         let out = [];\n\
         for i in 0..ns {{\n\
         \x20   let s = i.to_float() / (ns - 1).to_float();\n\
         \x20   let a = start + (end - start) * s;\n\
         \x20   let w = lane + drift * s;\n\
         \x20   out.push(waypoint(push_time * s, pose(a * d[0] + w * l[0] + height * n[0], a * d[1] + w * l[1] + height * n[1], a * d[2] + w * l[2] + height * n[2]) * r));\n\
         }}\n\
         if lift > {min_lift} {{\n\
         \x20   for i in 1..nl {{\n\
         \x20       let s = i.to_float() / (nl - 1).to_float();\n\
         \x20       let a = end + lift_along * s;\n\
         \x20       let w = lane + drift;\n\
         \x20       let u = height + lift * s;\n\
         \x20       out.push(waypoint(push_time + lift_time * s, pose(a * d[0] + w * l[0] + u * n[0], a * d[1] + w * l[1] + u * n[1], a * d[2] + w * l[2] + u * n[2]) * r));\n\
         \x20   }}\n\
         }}\n\
         out\n",
        d = v(&d),
        l = v(&l),
        n = v(&n),
        height = num(height),
        lift_along = num(lift_along),
        speed = num(speed),
        lift_s = num(lift_s.max(0.0)),
        rot = rotation_expr(&r),
        ns = sample_count(longest),
        nl = sample_count(highest).min(40),
        min_lift = num(MIN_LIFT_M),
    );
    let (lo, hi) = range(values(|s| s.lane));
    Some(FamilyFit {
        family: "stroke",
        rms_m,
        source,
        semantic: format!(
            "push the {} in a straight stroke ({:.2}, {:.2}, {:.2} in the {} keypoint frame) at one height, then lift it; its lane free within {:.0} mm",
            demos[0].slave.name,
            d.x,
            d.y,
            d.z,
            demos[0].master.name,
            (hi - lo) * 1e3
        ),
        high_precision: false,
    })
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{positions_of, props, run_source, waypoints};
    use super::*;
    use fmimic_shared::model::Waypoint;
    use nalgebra::Isometry3;
    use std::collections::BTreeMap;

    /// A stroke along z at height x = 0 in lane y, from `start` to `end`, bowed by `bow`
    /// across, then lifted 3 cm along x.
    fn stroke(lane: f64, start: f64, end: f64, bow: f64) -> Vec<Isometry3<f64>> {
        let mut out: Vec<Isometry3<f64>> = (0..30)
            .map(|i| {
                let s = f64::from(i) / 29.0;
                let a = s * s * (3.0 - 2.0 * s);
                Isometry3::translation(
                    0.0,
                    lane + bow * (std::f64::consts::PI * s).sin(),
                    start + (end - start) * a,
                )
            })
            .collect();
        out.extend((1..=6).map(|i| Isometry3::translation(0.005 * f64::from(i), lane, end)));
        out
    }

    fn run(source: &str, params: BTreeMap<String, f64>) -> Vec<Waypoint> {
        run_source(
            source,
            "stroke",
            props("dustpan_area", [0.08, 0.16, 0.001]),
            props("brush", [0.07, 0.024, 0.05]),
            params,
        )
    }

    fn positions(w: &[Waypoint]) -> Vec<Point3<f64>> {
        positions_of(w)
    }

    #[test]
    fn strokes_in_different_lanes_share_one_program_with_free_lane_start_and_end() {
        let master = props("dustpan_area", [0.08, 0.16, 0.001]);
        let slave = props("brush", [0.07, 0.024, 0.05]);
        let spots = [
            (0.02, -0.11, 0.04, 0.003),
            (-0.03, -0.12, 0.03, -0.004),
            (0.0, -0.10, 0.035, 0.0),
            (0.035, -0.115, 0.038, 0.002),
        ];
        let ws: Vec<Vec<Waypoint>> = spots
            .iter()
            .map(|&(l, s, e, b)| waypoints(&stroke(l, s, e, b), 0.05))
            .collect();
        let demos: Vec<DemoPath<'_>> = ws
            .iter()
            .map(|w| DemoPath {
                waypoints: w,
                master: &master,
                slave: &slave,
            })
            .collect();
        let fit = fit(&demos).expect("a stroke");
        assert!(fit.rms_m < 3e-3, "{}", fit.rms_m);
        let free = free_parameter::declared(&fit.source);
        let names: Vec<&str> = free.iter().map(|(n, _, _)| n.as_str()).collect();
        assert_eq!(names, ["lane", "start", "end", "drift", "lift"]);
        let lane = &free[0];
        assert!(
            (lane.1 + 0.03).abs() < 2e-3 && (lane.2 - 0.035).abs() < 2e-3,
            "{lane:?}"
        );
        // By default the stroke starts as far back as any demo did, in the mean lane.
        let got = positions(&run(&fit.source, BTreeMap::new()));
        assert!((got[0].z + 0.12).abs() < 2e-3, "{}", got[0]);
        assert!((got[0].y - 0.00625).abs() < 2e-3, "{}", got[0]);
        // Each demo is reproduced with its own values.
        for (w, &(l, s, e, _)) in ws.iter().zip(&spots) {
            let params: BTreeMap<String, f64> = [
                ("lane", l),
                ("start", s),
                ("end", e),
                ("drift", 0.0),
                ("lift", 0.03),
            ]
            .into_iter()
            .map(|(k, v)| (k.to_owned(), v))
            .collect();
            let got = positions(&run(&fit.source, params));
            let e = path_distance(&got, &positions(w));
            assert!(e < 3e-3, "{e}");
        }
        // A motion that is no push and lift (a circle) is no stroke that fits.
        let circle: Vec<Isometry3<f64>> = (0..40)
            .map(|i| {
                let a = f64::from(i) / 39.0 * std::f64::consts::TAU;
                Isometry3::translation(0.0, 0.04 * a.sin(), 0.04 * a.cos())
            })
            .collect();
        let w = waypoints(&circle, 0.05);
        let demo = DemoPath {
            waypoints: &w,
            master: &master,
            slave: &slave,
        };
        let circle_fit = super::fit(std::slice::from_ref(&demo));
        assert!(circle_fit.is_none_or(|f| f.rms_m > 0.005));
    }
}
