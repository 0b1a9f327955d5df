//! Straight motion (approach, place, insert, push, pull, lift): the slave keypoint moves on a
//! line from p0 to p1 in the master keypoint frame with a constant orientation. p0 and p1 are
//! per-coordinate parameter models (an insertion's depth can follow the hole's height).

use nalgebra::Point3;

use super::{
    DemoPath, FamilyFit, ParamModel, constant_rotation, num, path_distance, rotation_expr,
    sample_count,
};

/// The first and last point of a demo's path.
type Ends = (Point3<f64>, Point3<f64>);

/// Largest rotation away from the mean orientation a line may carry (radians).
const MAX_ROTATION_SPREAD_RAD: f64 = 0.26;

pub(super) fn fit(demos: &[DemoPath<'_>]) -> Option<FamilyFit> {
    let r = constant_rotation(demos, MAX_ROTATION_SPREAD_RAD)?;
    let objects: Vec<_> = demos.iter().map(|d| (d.master, d.slave)).collect();
    let ends: Vec<Ends> = demos
        .iter()
        .map(|d| {
            let p = d.positions();
            (p[0], p[p.len() - 1])
        })
        .collect();
    let model = |f: &dyn Fn(&Ends) -> f64| {
        ParamModel::choose(&ends.iter().map(f).collect::<Vec<_>>(), &objects)
    };
    let p0: [ParamModel; 3] = std::array::from_fn(|k| model(&|e| e.0[k]));
    let p1: [ParamModel; 3] = std::array::from_fn(|k| model(&|e| e.1[k]));
    let mut sq = 0.0;
    let mut longest = 0.0f64;
    for d in demos {
        let a = Point3::from(std::array::from_fn(|k| p0[k].value(d.master, d.slave)));
        let b = Point3::from(std::array::from_fn(|k| p1[k].value(d.master, d.slave)));
        longest = longest.max((b - a).norm());
        let n = 50;
        let line: Vec<Point3<f64>> = (0..n)
            .map(|i| a + (b - a) * (i as f64 / (n - 1) as f64))
            .collect();
        sq += path_distance(&line, &d.positions()).powi(2);
    }
    let rms_m = (sq / demos.len() as f64).sqrt();
    let duration = demos.iter().map(DemoPath::duration_s).sum::<f64>() / demos.len() as f64;
    let e = |m: &[ParamModel; 3]| format!("[{}, {}, {}]", m[0].expr(), m[1].expr(), m[2].expr());
    let source = format!(
        "// family: line — straight motion of the slave keypoint in the master keypoint frame\n\
         // f_p\n\
         let p0 = {p0};\n\
         let p1 = {p1};\n\
         let r = {rot};\n\
         let n = {n};\n\
         let duration = {duration};\n\
         // f_s\n\
         let out = [];\n\
         for i in 0..n {{\n\
         \x20   let s = i.to_float() / (n - 1).to_float();\n\
         \x20   let p = pose(p0[0] + (p1[0] - p0[0]) * s, p0[1] + (p1[1] - p0[1]) * s, p0[2] + (p1[2] - p0[2]) * s);\n\
         \x20   out.push(waypoint(duration * s, p * r));\n\
         }}\n\
         out\n",
        p0 = e(&p0),
        p1 = e(&p1),
        rot = rotation_expr(&r),
        n = sample_count(longest),
        duration = num(duration),
    );
    // Motion past the contact point (z > 0 along the approach) by more than 1 cm is an
    // insertion: it needs the contact refinement.
    let depth = demos
        .iter()
        .map(|d| p1[2].value(d.master, d.slave))
        .fold(f64::NEG_INFINITY, f64::max);
    let direction = (ends[0].1 - ends[0].0).normalize();
    Some(FamilyFit {
        family: "line",
        rms_m,
        source,
        semantic: format!(
            "move the {} in a straight line ({:.2}, {:.2}, {:.2} in the {} keypoint frame) with a fixed orientation",
            demos[0].slave.name, direction.x, direction.y, direction.z, demos[0].master.name
        ),
        high_precision: depth > 0.01 && direction.z > 0.7,
    })
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{props, waypoints};
    use super::*;
    use nalgebra::Isometry3;

    #[test]
    fn a_straight_approach_fits_and_a_curve_does_not() {
        let master = props("plate", [0.2, 0.2, 0.02]);
        let slave = props("fruit", [0.05, 0.05, 0.05]);
        let straight: Vec<Isometry3<f64>> = (0..20)
            .map(|i| Isometry3::translation(0.0, 0.0, -0.08 + 0.004 * i as f64))
            .collect();
        let w = waypoints(&straight, 0.1);
        let demo = DemoPath {
            waypoints: &w,
            master: &master,
            slave: &slave,
        };
        let fit = fit(std::slice::from_ref(&demo)).unwrap();
        assert!(fit.rms_m < 1e-9, "{}", fit.rms_m);
        assert!(fit.source.contains("family: line"));
        let curve: Vec<Isometry3<f64>> = (0..20)
            .map(|i| {
                let a = i as f64 / 19.0 * std::f64::consts::PI;
                Isometry3::translation(0.05 * a.cos(), 0.05 * a.sin(), 0.0)
            })
            .collect();
        let w = waypoints(&curve, 0.1);
        let demo = DemoPath {
            waypoints: &w,
            master: &master,
            slave: &slave,
        };
        assert!(fit_one(&demo) > 0.01);
    }

    fn fit_one(d: &DemoPath<'_>) -> f64 {
        fit(std::slice::from_ref(d)).map_or(f64::INFINITY, |f| f.rms_m)
    }
}
