//! A carry (a held object picked up and put down somewhere else: a lid off its pan onto the
//! table): lift straight off, a free-space transit, put down straight onto a spot that is
//! free (paper eq. for Φ_g = G_l(Φ_s, I, P_o): the parameters the object properties do not
//! explain stay free, bounded by the demos' range). Demos of a carry put the object down in
//! different spots — wherever the table was free — so no family that keeps the end point fixed
//! explains them; what they share is the lift and the put-down, expressed in the object frame
//! at the grasp (the motion M(t) of a held object, `constrained_motion`).
//!
//! The motion splits into three phases across the object frame's x, y (perpendicular to its z,
//! up for an object standing on the table):
//! - **lift**: the leading waypoints within [`FREE_RADIUS_M`] of the start across x, y;
//! - **transit**: free space, which the demos take each their own way (not reproduced);
//! - **put-down**: the trailing waypoints within [`FREE_RADIUS_M`] of the end across x, y.
//!
//! The program makes the lift and the put-down as lines and joins them by a straight transit;
//! the put-down's spot across x, y is the free placement offset (`params.offset_x`,
//! `params.offset_y`, metres in the object frame, added to the default spot: the medoid of the
//! demos' spots, one the demonstrator chose). The learner checks each demo on its lift and
//! put-down with that demo's own offset ([`carried_part`]).

use nalgebra::Point3;

use super::{
    DemoPath, FamilyFit, ParamModel, constant_rotation, num, path_distance, rotation_expr,
};
use fmimic_shared::model::Waypoint;

/// Across x, y this close to the start (the end) the object is still lifted (put down) (m).
pub const FREE_RADIUS_M: f64 = 0.01;
/// A carry lifts and lowers at least this far along z, and moves across further than
/// three free radii (m).
const MIN_VERTICAL_M: f64 = 0.02;
/// Largest rotation away from the mean orientation a carry may carry (radians).
const MAX_ROTATION_SPREAD_RAD: f64 = 0.26;
/// Samples of the lift and of the put-down line, and of the transit.
const LINE_SAMPLES: usize = 12;
const TRANSIT_SAMPLES: usize = 20;

/// The phases of a carry: the last index of the lift and the first of the put-down, when the
/// path is one (it rises off the start, comes down onto the end, and the end lies away from
/// the start across x, y).
pub fn carry_phases(positions: &[Point3<f64>]) -> Option<(usize, usize)> {
    let (first, last) = (positions.first()?, positions.last()?);
    let lateral = |a: &Point3<f64>, b: &Point3<f64>| (a.xy() - b.xy()).norm();
    if lateral(first, last) <= 3.0 * FREE_RADIUS_M {
        return None;
    }
    let lift_end = positions
        .iter()
        .position(|p| lateral(p, first) > FREE_RADIUS_M)?
        .checked_sub(1)?;
    let place_start = positions.len()
        - positions
            .iter()
            .rev()
            .position(|p| lateral(p, last) > FREE_RADIUS_M)?;
    let (top, above) = (&positions[lift_end], &positions[place_start]);
    (lift_end < place_start
        && top.z - first.z >= MIN_VERTICAL_M
        && above.z - last.z >= MIN_VERTICAL_M)
        .then_some((lift_end, place_start))
}

/// The waypoints of a carry that a program must reproduce: the lift and the put-down, the
/// transit left out (a path distance to them joins the two by a straight line). `positions`
/// are the waypoints' positions in the object frame (`M(t)`), index for index. Not a carry:
/// all of them.
pub fn carried_part(waypoints: &[Waypoint], positions: &[Point3<f64>]) -> Vec<Waypoint> {
    match carry_phases(positions) {
        Some((lift_end, place_start)) if positions.len() == waypoints.len() => waypoints
            [..=lift_end]
            .iter()
            .chain(&waypoints[place_start..])
            .cloned()
            .collect(),
        _ => waypoints.to_vec(),
    }
}

/// One demo's carry: start, top of the lift, above the spot, the spot; and the phases' times.
struct Carry {
    start: Point3<f64>,
    top: Point3<f64>,
    above: Point3<f64>,
    end: Point3<f64>,
    lift_s: f64,
    transit_s: f64,
    place_s: f64,
}

fn carry_of(d: &DemoPath<'_>) -> Option<Carry> {
    let p = d.positions();
    let (lift_end, place_start) = carry_phases(&p)?;
    let t = |i: usize| d.waypoints[i].t_s;
    let n = p.len() - 1;
    Some(Carry {
        start: p[0],
        top: p[lift_end],
        above: p[place_start],
        end: p[n],
        lift_s: t(lift_end) - t(0),
        transit_s: t(place_start) - t(lift_end),
        place_s: t(n) - t(place_start),
    })
}

/// Points of the line from `a` to `b`, `n` of them, `b` included, `a` only with `with_start`.
fn line(a: &Point3<f64>, b: &Point3<f64>, n: usize, with_start: bool) -> Vec<Point3<f64>> {
    let from = usize::from(!with_start);
    (from..=n)
        .map(|i| a + (b - a) * (i as f64 / n as f64))
        .collect()
}

pub(super) fn fit(demos: &[DemoPath<'_>]) -> Option<FamilyFit> {
    let carries: Vec<Carry> = demos.iter().map(carry_of).collect::<Option<_>>()?;
    let r = constant_rotation(demos, MAX_ROTATION_SPREAD_RAD)?;
    let objects: Vec<_> = demos.iter().map(|d| (d.master, d.slave)).collect();
    let model = |f: &dyn Fn(&Carry) -> f64| {
        ParamModel::choose(&carries.iter().map(f).collect::<Vec<_>>(), &objects)
    };
    // f_p: the start and the lift's top; the put-down relative to its spot (the height it
    // comes down from, the spot's height); the spot across x, y is free.
    let start: [ParamModel; 3] = std::array::from_fn(|k| model(&|c| c.start[k]));
    let top: [ParamModel; 3] = std::array::from_fn(|k| model(&|c| c.top[k]));
    let above: [ParamModel; 3] = std::array::from_fn(|k| model(&|c| c.above[k] - c.end[k]));
    let end_z = model(&|c| c.end.z);
    // The default spot: the medoid of the demos' spots.
    let spots: Vec<[f64; 2]> = carries.iter().map(|c| [c.end.x, c.end.y]).collect();
    let dist = |a: &[f64; 2], b: &[f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    let spot = *spots.iter().min_by(|a, b| {
        let cost = |s: &[f64; 2]| spots.iter().map(|o| dist(s, o)).sum::<f64>();
        cost(a).total_cmp(&cost(b))
    })?;
    let mean =
        |f: &dyn Fn(&Carry) -> f64| carries.iter().map(f).sum::<f64>() / carries.len() as f64;
    let (lift_s, transit_s, place_s) = (
        mean(&|c| c.lift_s),
        mean(&|c| c.transit_s),
        mean(&|c| c.place_s),
    );
    let mut sq = 0.0;
    for (d, c) in demos.iter().zip(&carries) {
        let v = |m: &[ParamModel; 3]| {
            Point3::from(std::array::from_fn(|k| m[k].value(d.master, d.slave)))
        };
        // This demo's own spot (its offset from the default).
        let end = Point3::new(c.end.x, c.end.y, end_z.value(d.master, d.slave));
        let above = end + v(&above).coords;
        let (s, t) = (v(&start), v(&top));
        let mut generated = line(&s, &t, LINE_SAMPLES, true);
        generated.extend(line(&t, &above, TRANSIT_SAMPLES, false));
        generated.extend(line(&above, &end, LINE_SAMPLES, false));
        let p = d.positions();
        let target: Vec<Point3<f64>> = carried_part(d.waypoints, &p)
            .iter()
            .map(|w| Point3::from(w.master_keypoint_from_slave_keypoint.translation.vector))
            .collect();
        sq += path_distance(&generated, &target).powi(2);
    }
    let rms_m = (sq / demos.len() as f64).sqrt();
    let e = |m: &[ParamModel; 3]| format!("[{}, {}, {}]", m[0].expr(), m[1].expr(), m[2].expr());
    let range = |k: usize| {
        let lo = spots.iter().map(|s| s[k] - spot[k]).fold(0.0f64, f64::min);
        let hi = spots.iter().map(|s| s[k] - spot[k]).fold(0.0f64, f64::max);
        format!("[{}, {}]", num(lo), num(hi))
    };
    let source = format!(
        "// family: carry — lift straight off, a free transit, put down straight on a free spot\n\
         // f_p (the spot across x, y is free: params.offset_x, offset_y from the demos' medoid spot;\n\
         // the demos' range of it below)\n\
         let start = {start};\n\
         let top = {top};\n\
         let above = {above};\n\
         let offset_range_x = {rx};\n\
         let offset_range_y = {ry};\n\
         let given = params;\n\
         let ox = if given.contains(\"offset_x\") {{ given.offset_x }} else {{ 0.0 }};\n\
         let oy = if given.contains(\"offset_y\") {{ given.offset_y }} else {{ 0.0 }};\n\
         let end = [{sx} + ox, {sy} + oy, {ez}];\n\
         let r = {rot};\n\
         // f_s: three lines (lift, transit, put-down), n points each, times from the demos\n\
         let corners = [start, top, [end[0] + above[0], end[1] + above[1], end[2] + above[2]], end];\n\
         let counts = [{nl}, {nt}, {nl}];\n\
         let times = [0.0, {tl}, {tt}, {tp}];\n\
         let out = [waypoint(0.0, pose(start[0], start[1], start[2]) * r)];\n\
         for leg in 0..3 {{\n\
         \x20   let a = corners[leg];\n\
         \x20   let b = corners[leg + 1];\n\
         \x20   let n = counts[leg];\n\
         \x20   for i in 1..=n {{\n\
         \x20       let s = i.to_float() / n.to_float();\n\
         \x20       let t = times[leg] + (times[leg + 1] - times[leg]) * s;\n\
         \x20       out.push(waypoint(t, pose(a[0] + (b[0] - a[0]) * s, a[1] + (b[1] - a[1]) * s, a[2] + (b[2] - a[2]) * s) * r));\n\
         \x20   }}\n\
         }}\n\
         out\n",
        start = e(&start),
        top = e(&top),
        above = e(&above),
        rx = range(0),
        ry = range(1),
        sx = num(spot[0]),
        sy = num(spot[1]),
        ez = end_z.expr(),
        rot = rotation_expr(&r),
        nl = LINE_SAMPLES,
        nt = TRANSIT_SAMPLES,
        tl = num(lift_s),
        tt = num(lift_s + transit_s),
        tp = num(lift_s + transit_s + place_s),
    );
    let far = spots
        .iter()
        .map(|s| s[0].hypot(s[1]))
        .fold(f64::INFINITY, f64::min);
    Some(FamilyFit {
        family: "carry",
        rms_m,
        source,
        semantic: format!(
            "lift the {} straight off, carry it at least {:.0} mm across and put it down straight on a free spot",
            demos[0].master.name,
            far * 1e3
        ),
        high_precision: false,
    })
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{props, waypoints};
    use super::*;
    use fmimic_shared::model::ProgramLanguage;
    use fmimic_shared::model::SkillProgram;
    use fmimic_shared::program::{ProgramInputs, ProgramLimits, run_program};
    use nalgebra::Isometry3;

    /// Up 0.1, across to `spot` with a bow of `bow` m sideways, down 0.08 onto it.
    fn carry(spot: [f64; 2], bow: f64) -> Vec<Isometry3<f64>> {
        let mut out = vec![];
        for i in 0..=8 {
            out.push(Isometry3::translation(0.0, 0.0, 0.1 * i as f64 / 8.0));
        }
        let side = nalgebra::Vector2::new(-spot[1], spot[0]).normalize() * bow;
        for i in 1..=20 {
            let s = i as f64 / 20.0;
            let b = (s * std::f64::consts::PI).sin();
            out.push(Isometry3::translation(
                spot[0] * s + side.x * b,
                spot[1] * s + side.y * b,
                0.1 - 0.12 * s,
            ));
        }
        for i in 1..=8 {
            out.push(Isometry3::translation(
                spot[0],
                spot[1],
                -0.02 - 0.05 * i as f64 / 8.0,
            ));
        }
        out
    }

    #[test]
    fn carries_to_different_spots_share_one_program_with_a_free_spot() {
        let lid = props("lid", [0.18, 0.18, 0.03]);
        let gripper = props("gripper", [0.1, 0.02, 0.1]);
        let spots = [[0.25, 0.05], [-0.1, 0.24], [0.02, -0.27]];
        let paths: Vec<Vec<Waypoint>> = spots
            .iter()
            .enumerate()
            .map(|(i, s)| waypoints(&carry(*s, 0.03 * (i as f64 - 1.0)), 0.1))
            .collect();
        let demos: Vec<DemoPath<'_>> = paths
            .iter()
            .map(|w| DemoPath {
                waypoints: w,
                master: &lid,
                slave: &gripper,
            })
            .collect();
        let fit = fit(&demos).expect("a carry");
        // The transits bow up to 3 cm apart; the lift and the put-down agree.
        assert!(fit.rms_m < 1e-3, "{}", fit.rms_m);
        let program = SkillProgram {
            language: ProgramLanguage::Rhai,
            source: fit.source.clone(),
            family: "carry".into(),
        };
        // The default spot is the medoid's, an offset moves it.
        let run = |ox: f64, oy: f64| {
            let inputs = ProgramInputs {
                master: lid.clone(),
                slave: gripper.clone(),
                master_keypoint: Isometry3::identity(),
                slave_keypoint: Isometry3::identity(),
                params: [("offset_x".to_owned(), ox), ("offset_y".to_owned(), oy)]
                    .into_iter()
                    .collect(),
            };
            run_program(&program, &inputs, &ProgramLimits::default()).unwrap()
        };
        let end = |w: &[Waypoint]| {
            w.last()
                .unwrap()
                .master_keypoint_from_slave_keypoint
                .translation
                .vector
        };
        let medoid = end(&run(0.0, 0.0));
        assert!(
            spots
                .iter()
                .any(|s| (medoid.x - s[0]).hypot(medoid.y - s[1]) < 1e-6)
        );
        let moved = end(&run(0.01, -0.02));
        assert!(
            (moved.x - medoid.x - 0.01).abs() < 1e-9 && (moved.y - medoid.y + 0.02).abs() < 1e-9
        );
        assert!((moved.z + 0.07).abs() < 1e-6, "{moved:?}");
    }

    #[test]
    fn a_lift_or_a_pull_is_no_carry() {
        let lift: Vec<Point3<f64>> = (0..10)
            .map(|i| Point3::new(0.0, 0.0, 0.01 * i as f64))
            .collect();
        assert!(carry_phases(&lift).is_none());
        let pull: Vec<Point3<f64>> = (0..10)
            .map(|i| Point3::new(0.015 * i as f64, 0.0, 0.0))
            .collect();
        assert!(carry_phases(&pull).is_none());
        let p: Vec<Point3<f64>> = carry([0.2, 0.1], 0.0)
            .iter()
            .map(|w| Point3::from(w.translation.vector))
            .collect();
        let (lift_end, place_start) = carry_phases(&p).unwrap();
        assert!((p[lift_end].z - 0.1).abs() < 0.02, "{:?}", p[lift_end]);
        assert!(p[place_start].z > p[p.len() - 1].z + 0.05);
    }
}
