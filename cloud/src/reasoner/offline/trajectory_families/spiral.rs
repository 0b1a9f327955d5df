//! Planar spiral (spreading, wiping a round surface): in a plane of the master keypoint frame
//! the slave keypoint turns about a centre c with a radius that grows linearly with the angle,
//! `r(θ) = r_0 + (r_1 − r_0)(θ − θ_0)/(θ_1 − θ_0)` (an Archimedean spiral), at least one full
//! turn, with a constant orientation. The outer radius is a parameter model — the paper's
//! example "radius = k · the pie's size" is what the model picks when demos on pies of
//! different sizes show it.

use nalgebra::{Matrix3, Point3, Vector3};

use super::{
    DemoPath, FamilyFit, ParamModel, constant_rotation, num, path_distance, rotation_expr,
    sample_count,
};

const MAX_ROTATION_SPREAD_RAD: f64 = 0.26;
const MAX_OUT_OF_PLANE_M: f64 = 0.006;
const MIN_TURNS: f64 = 1.0;

struct SpiralFit {
    centre: Point3<f64>,
    e1: Vector3<f64>,
    e2: Vector3<f64>,
    theta0: f64,
    theta1: f64,
    r0: f64,
    r1: f64,
    rms: f64,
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
    })
}

fn fit_demo(d: &DemoPath<'_>) -> Option<SpiralFit> {
    let points = d.positions();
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
    let normal = eig.eigenvectors.column(k).into_owned().normalize();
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
    best
}

pub(super) fn fit(demos: &[DemoPath<'_>]) -> Option<FamilyFit> {
    let r = constant_rotation(demos, MAX_ROTATION_SPREAD_RAD)?;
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
    let theta0 = fits.iter().map(|f| f.theta0).sum::<f64>() / fits.len() as f64;
    let sweep = fits.iter().map(|f| f.theta1 - f.theta0).sum::<f64>() / fits.len() as f64;
    let mut sq = 0.0;
    let mut longest = 0.0f64;
    for d in demos {
        let c = Point3::new(
            cx.value(d.master, d.slave),
            cy.value(d.master, d.slave),
            cz.value(d.master, d.slave),
        );
        let (a, b) = (r0.value(d.master, d.slave), r1.value(d.master, d.slave));
        let pts: Vec<Point3<f64>> = (0..200)
            .map(|i| {
                let s = i as f64 / 199.0;
                let th = theta0 + sweep * s;
                c + (a + (b - a) * s) * (th.cos() * first.e1 + th.sin() * first.e2)
            })
            .collect();
        longest = longest.max(pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum());
        sq += path_distance(&pts, &d.positions()).powi(2);
    }
    let rms_m = (sq / demos.len() as f64).sqrt();
    let duration = demos.iter().map(DemoPath::duration_s).sum::<f64>() / demos.len() as f64;
    let v = |x: &Vector3<f64>| format!("[{}, {}, {}]", num(x.x), num(x.y), num(x.z));
    let source = format!(
        "// family: spiral — an Archimedean spiral of the slave keypoint in a plane of the master keypoint frame\n\
         // f_p\n\
         let c = [{cx}, {cy}, {cz}];\n\
         let e1 = {e1};\n\
         let e2 = {e2};\n\
         let r0 = {r0};\n\
         let r1 = {r1};\n\
         let theta0 = {theta0};\n\
         let sweep = {sweep};\n\
         let r = {rot};\n\
         let n = {n};\n\
         let duration = {duration};\n\
         // f_s\n\
         let out = [];\n\
         for i in 0..n {{\n\
         \x20   let s = i.to_float() / (n - 1).to_float();\n\
         \x20   let th = theta0 + sweep * s;\n\
         \x20   let rad = r0 + (r1 - r0) * s;\n\
         \x20   let x = c[0] + rad * (cos(th) * e1[0] + sin(th) * e2[0]);\n\
         \x20   let y = c[1] + rad * (cos(th) * e1[1] + sin(th) * e2[1]);\n\
         \x20   let z = c[2] + rad * (cos(th) * e1[2] + sin(th) * e2[2]);\n\
         \x20   out.push(waypoint(duration * s, pose(x, y, z) * r));\n\
         }}\n\
         out\n",
        cx = cx.expr(),
        cy = cy.expr(),
        cz = cz.expr(),
        e1 = v(&first.e1),
        e2 = v(&first.e2),
        r0 = r0.expr(),
        r1 = r1.expr(),
        theta0 = num(theta0),
        sweep = num(sweep),
        rot = rotation_expr(&r),
        n = sample_count(longest),
        duration = num(duration),
    );
    Some(FamilyFit {
        family: "spiral",
        rms_m,
        source,
        semantic: format!(
            "move the {} in a spiral of {:.1} turns out to a radius of {:.0} mm over the {}",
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
}
