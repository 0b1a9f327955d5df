//! Trajectory families for the offline reasoner's manipulation constraints (DESIGN.md
//! "Reasoner"): each family fits the demos' waypoints χ (slave keypoint in the master keypoint
//! frame) with a few parameters, expresses the parameters as functions of the object
//! properties P_o where the demos show that they scale, and writes the skill program (f_p: the
//! parameter expressions, f_s: the waypoint generator). Model selection takes the simplest
//! family that fits every demo within tolerance: line, rotation about an axis, a turn about
//! an axis and back, spiral, the
//! demonstrated path scaled to the master's bounding box (always fits one demo), a stroke with a
//! free lane, start and end (demos that each swept another lane), then a carry with a free spot
//! to put the object down (demos that each put it somewhere else).

mod arc;
pub mod carry;
pub mod free_offset;
pub mod free_parameter;
mod line;
mod param_model;
mod path;
mod spiral;
mod stroke;
mod turn_and_back;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use fmimic_shared::model::{ObjectProperties, Waypoint};

pub use param_model::{Feature, ParamModel};

/// One demo as a family sees it: its waypoints and its objects.
#[derive(Debug, Clone)]
pub struct DemoPath<'a> {
    pub waypoints: &'a [Waypoint],
    pub master: &'a ObjectProperties,
    pub slave: &'a ObjectProperties,
}

impl DemoPath<'_> {
    pub fn positions(&self) -> Vec<Point3<f64>> {
        self.waypoints
            .iter()
            .map(|w| Point3::from(w.master_keypoint_from_slave_keypoint.translation.vector))
            .collect()
    }

    pub fn duration_s(&self) -> f64 {
        match (self.waypoints.first(), self.waypoints.last()) {
            (Some(a), Some(b)) => (b.t_s - a.t_s).max(0.0),
            _ => 0.0,
        }
    }
}

/// A family's fit: the program it writes and how well the family explains the demos.
#[derive(Debug, Clone, PartialEq)]
pub struct FamilyFit {
    pub family: &'static str,
    /// RMS of the family's positions against the demos' (metres), over all demos.
    pub rms_m: f64,
    pub source: String,
    /// Φ_s in words.
    pub semantic: String,
    /// Contact-rich motion into the master (an insertion) that needs refinement.
    pub high_precision: bool,
}

/// Every family's fit, in the order of preference (simplest first); families that do not
/// apply (too few points, no rotation, not a full turn) are absent.
/// `master_keypoint` is ℱ_m (object_from_keypoint), which the scaled path needs to reach the
/// master's bounding box.
pub fn fit_all(demos: &[DemoPath<'_>], master_keypoint: &Isometry3<f64>) -> Vec<FamilyFit> {
    if demos.is_empty() || demos.iter().any(|d| d.waypoints.len() < 2) {
        return vec![];
    }
    [
        line::fit(demos),
        arc::fit(demos),
        turn_and_back::fit(demos),
        spiral::fit(demos),
        path::fit(demos, master_keypoint),
        stroke::fit(demos),
        carry::fit(demos),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// Mean distance from each point of `a` to the polyline `b`, and back, averaged: a path
/// distance that ignores timing.
pub fn path_distance(a: &[Point3<f64>], b: &[Point3<f64>]) -> f64 {
    fn one_way(a: &[Point3<f64>], b: &[Point3<f64>]) -> f64 {
        if a.is_empty() || b.is_empty() {
            return f64::INFINITY;
        }
        let d: f64 = a.iter().map(|p| distance_to_polyline(p, b)).sum();
        d / a.len() as f64
    }
    0.5 * (one_way(a, b) + one_way(b, a))
}

/// Distance from `p` to the polyline through `line`.
pub fn distance_to_polyline(p: &Point3<f64>, line: &[Point3<f64>]) -> f64 {
    if line.len() == 1 {
        return (p - line[0]).norm();
    }
    line.windows(2)
        .map(|w| distance_to_segment(p, &w[0], &w[1]))
        .fold(f64::INFINITY, f64::min)
}

pub fn distance_to_segment(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let s = if len2 < 1e-18 {
        0.0
    } else {
        ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
    };
    (p - (a + s * ab)).norm()
}

/// A float literal for a program: always with a decimal point, enough digits for 1e-9 m.
pub fn num(x: f64) -> String {
    let x = if x == 0.0 { 0.0 } else { x };
    format!("{x:.9}")
}

/// A rotation as `pose_axis_angle(0.0, 0.0, 0.0, ax, ay, az, angle)`.
pub fn rotation_expr(q: &UnitQuaternion<f64>) -> String {
    let (axis, angle) = q
        .axis_angle()
        .map(|(a, angle)| (a.into_inner(), angle))
        .unwrap_or((Vector3::z(), 0.0));
    format!(
        "pose_axis_angle(0.0, 0.0, 0.0, {}, {}, {}, {})",
        num(axis.x),
        num(axis.y),
        num(axis.z),
        num(angle)
    )
}

/// A pose as `pose(x, y, z) * rotation`.
pub fn pose_expr(p: &Isometry3<f64>) -> String {
    let t = p.translation.vector;
    format!(
        "pose({}, {}, {}) * {}",
        num(t.x),
        num(t.y),
        num(t.z),
        rotation_expr(&p.rotation)
    )
}

/// The chordal mean of rotations (fine for the tightly clustered rotations a family keeps).
pub fn mean_rotation(rotations: &[UnitQuaternion<f64>]) -> UnitQuaternion<f64> {
    let Some(first) = rotations.first() else {
        return UnitQuaternion::identity();
    };
    let mut sum = nalgebra::Vector4::zeros();
    for q in rotations {
        let v = q.as_ref().coords;
        // Same hemisphere as the first, so q and -q do not cancel.
        let sign = if v.dot(&first.as_ref().coords) < 0.0 {
            -1.0
        } else {
            1.0
        };
        sum += sign * v;
    }
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(sum))
}

/// The mean orientation of every demo's waypoints, if none turns further than `max_spread_rad`
/// from it (the families that keep the slave's orientation fixed).
pub fn constant_rotation(
    demos: &[DemoPath<'_>],
    max_spread_rad: f64,
) -> Option<UnitQuaternion<f64>> {
    let rotations: Vec<UnitQuaternion<f64>> = demos
        .iter()
        .flat_map(|d| {
            d.waypoints
                .iter()
                .map(|w| w.master_keypoint_from_slave_keypoint.rotation)
        })
        .collect();
    let r = mean_rotation(&rotations);
    (!rotations.iter().any(|q| q.angle_to(&r) > max_spread_rad)).then_some(r)
}

/// Number of generated waypoints for a path of `length_m`: one every 5 mm, 10 to 200.
pub fn sample_count(length_m: f64) -> usize {
    ((length_m / 0.005).ceil() as usize).clamp(10, 200)
}

#[cfg(test)]
pub(crate) mod test_support {
    use super::*;
    use fmimic_shared::model::ObjectProperties;

    pub fn props(name: &str, size: [f64; 3]) -> ObjectProperties {
        ObjectProperties {
            name: name.into(),
            category: name.into(),
            bbox_size_m: size,
            object_from_bbox: Isometry3::translation(0.0, 0.0, size[2] / 2.0),
            mesh: None,
            perceived_symmetry: None,
        }
    }

    /// Runs a family's program `source` on `master` and `slave` with identity keypoint frames.
    pub fn run_source(
        source: &str,
        family: &str,
        master: ObjectProperties,
        slave: ObjectProperties,
        params: std::collections::BTreeMap<String, f64>,
    ) -> Vec<Waypoint> {
        use fmimic_shared::model::{ProgramLanguage, SkillProgram};
        use fmimic_shared::program::{ProgramInputs, ProgramLimits, run_program};
        let program = SkillProgram {
            language: ProgramLanguage::Rhai,
            source: source.to_owned(),
            family: family.to_owned(),
        };
        let inputs = ProgramInputs {
            master,
            slave,
            master_keypoint: Isometry3::identity(),
            slave_keypoint: Isometry3::identity(),
            params,
        };
        run_program(&program, &inputs, &ProgramLimits::default())
            .unwrap_or_else(|e| panic!("{e}\n{source}"))
    }

    /// The waypoints' positions.
    pub fn positions_of(w: &[Waypoint]) -> Vec<Point3<f64>> {
        w.iter()
            .map(|w| Point3::from(w.master_keypoint_from_slave_keypoint.translation.vector))
            .collect()
    }

    pub fn waypoints(poses: &[Isometry3<f64>], dt: f64) -> Vec<Waypoint> {
        poses
            .iter()
            .enumerate()
            .map(|(i, p)| Waypoint {
                t_s: i as f64 * dt,
                master_keypoint_from_slave_keypoint: *p,
            })
            .collect()
    }
}
