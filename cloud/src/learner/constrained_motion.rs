//! The part of a demo's motion a manipulation constraint describes (paper "Learning with
//! hierarchical constraint representations", (II)), so that several demos can share one
//! program:
//!
//! - **Onto a master** (a tool or a carried object on its target): the waypoints from the start
//!   of the final approach along z_s (the pre-contact direction that defines ℱ, eq. for z_s) to
//!   t_e. Before it the slave comes from wherever it was picked up — a free-space transit that
//!   differs in every demo and that the adapter plans itself (lift, transit above the first
//!   waypoint, descend).
//! - **Held motion** (the gripper moving a grasped object: a pull, a lift, a swing): the
//!   gripper's motion as a rigid motion of the object frame, `M(t) = g · χ(t) · g⁻¹` with g the
//!   grasp (object_from_gripper) and χ the gripper in the grasp frame frozen at the grasp. A
//!   drawer pulled from a grasp turned 180° about the approach moves the same way in the
//!   object frame while its χ runs the other way. The program makes M and turns it back into
//!   the grasp it runs with: `χ = g⁻¹ · M · g` ([`held_program`]).

use nalgebra::{Isometry3, Vector3};

use fmimic_shared::model::Waypoint;

/// A move more than this far from the approach direction is still the transit (radians).
const APPROACH_CONE_RAD: f64 = std::f64::consts::FRAC_PI_4;
/// Moves shorter than this say nothing about their direction (m).
const MIN_MOVE_M: f64 = 0.002;
/// Waypoints this close to the deepest depth along the approach are in contact (m): the depth
/// a wipe or a spread keeps varies by the demonstrator's few millimetres.
pub const CONTACT_BAND_M: f64 = 0.003;

/// The waypoints from the start of the final approach along +z of the master keypoint frame,
/// times starting at 0. At least the last two waypoints are kept.
pub fn constrained_part(waypoints: &[Waypoint]) -> Vec<Waypoint> {
    let position = |w: &Waypoint| w.master_keypoint_from_slave_keypoint.translation.vector;
    let along_approach = |a: &Waypoint, b: &Waypoint| {
        let d: Vector3<f64> = position(b) - position(a);
        d.norm() < MIN_MOVE_M || d.z >= d.norm() * APPROACH_CONE_RAD.cos()
    };
    // The contact: the first waypoint that comes within `CONTACT_BAND_M` of the deepest one
    // along the approach; the final approach is the run of moves along it that ends there.
    // What follows the contact (the place, a wipe) is kept. A wipe skims at one depth, so its
    // deepest point is anywhere on it; the first one that reaches that depth is where it began.
    let Some(deepest) = waypoints
        .iter()
        .map(|w| position(w).z)
        .max_by(f64::total_cmp)
    else {
        return vec![];
    };
    let Some(contact) = waypoints
        .iter()
        .position(|w| position(w).z >= deepest - CONTACT_BAND_M)
    else {
        return vec![];
    };
    let mut start = contact.min(waypoints.len().saturating_sub(2));
    for i in (0..contact).rev() {
        if !along_approach(&waypoints[i], &waypoints[i + 1]) {
            break;
        }
        start = i;
    }
    let kept = &waypoints[start.min(waypoints.len())..];
    let t0 = kept.first().map_or(0.0, |w| w.t_s);
    kept.iter()
        .map(|w| Waypoint {
            t_s: w.t_s - t0,
            master_keypoint_from_slave_keypoint: w.master_keypoint_from_slave_keypoint,
        })
        .collect()
}

/// M(t) = g · χ(t) · g⁻¹ of a held motion, with g = object_from_grasp.
pub fn object_frame_motion(
    waypoints: &[Waypoint],
    object_from_grasp: &Isometry3<f64>,
) -> Vec<Waypoint> {
    waypoints
        .iter()
        .map(|w| Waypoint {
            t_s: w.t_s,
            master_keypoint_from_slave_keypoint: object_from_grasp
                * w.master_keypoint_from_slave_keypoint
                * object_from_grasp.inverse(),
        })
        .collect()
}

/// A program that makes M(t) turned into one that makes χ(t) for the grasp it is given as
/// `master_keypoint` (object_from_grasp). M was fitted in the object frame itself, so the
/// program that makes it sees the identity as its `master_keypoint` (a scaled path maps it
/// into the master's bounding box).
pub fn held_program(source: &str) -> String {
    format!(
        "// the motion M(t) of the object frame, turned into the grasp frame: χ = g⁻¹ · M · g\n\
         let g = master_keypoint;\n\
         let motion = {{\n\
         let master_keypoint = pose(0.0, 0.0, 0.0);\n\
         {source}}};\n\
         let g_inv = g.inverse();\n\
         let chi = [];\n\
         for w in motion {{\n\
         \x20   chi.push(waypoint(w.t_s, g_inv * w.pose * g));\n\
         }}\n\
         chi\n"
    )
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use nalgebra::UnitQuaternion;

    fn at(t_s: f64, x: f64, y: f64, z: f64) -> Waypoint {
        Waypoint {
            t_s,
            master_keypoint_from_slave_keypoint: Isometry3::translation(x, y, z),
        }
    }

    #[test]
    fn the_transit_before_the_final_approach_is_cut_off() {
        // Across 40 mm, then down 60 mm along +z onto the contact, then a 2 mm settle.
        let w = vec![
            at(0.0, 0.04, 0.0, -0.06),
            at(0.2, 0.02, 0.0, -0.061),
            at(0.4, 0.0, 0.0, -0.06),
            at(0.6, 0.0, 0.0, -0.03),
            at(0.8, 0.0, 0.0, 0.0),
            at(1.0, 0.001, 0.0, 0.0),
        ];
        let kept = constrained_part(&w);
        assert_eq!(kept.len(), 4, "{kept:?}");
        assert!((kept[0].t_s).abs() < 1e-12);
        assert!((kept[0].master_keypoint_from_slave_keypoint.translation.z + 0.06).abs() < 1e-12);
    }

    #[test]
    fn a_wipe_is_kept_from_where_it_first_reaches_its_depth() {
        // Down 50 mm onto the surface, then a wipe at one depth whose deepest point (by the
        // demonstrator's 1 mm) is near its end, then a lift: the whole wipe is kept.
        let mut w = vec![at(0.0, 0.05, 0.0, -0.05), at(0.2, 0.0, 0.0, -0.05)];
        w.push(at(0.4, 0.0, 0.0, -0.025));
        for i in 0..20 {
            let z = if i == 17 { 0.001 } else { 0.0 };
            w.push(at(0.6 + 0.1 * f64::from(i), 0.003 * f64::from(i), 0.0, z));
        }
        w.push(at(2.8, 0.057, 0.0, -0.06));
        let kept = constrained_part(&w);
        assert_eq!(kept.len(), w.len() - 1, "{kept:?}");
        assert!((kept[0].master_keypoint_from_slave_keypoint.translation.z + 0.05).abs() < 1e-12);
    }

    #[test]
    fn a_pull_is_the_same_object_motion_from_a_turned_grasp() {
        let grasp = Isometry3::translation(0.05, 0.0, 0.09)
            * UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        let turned = grasp * UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::PI);
        // The drawer comes out along object +x by 0.14 m: χ in each grasp's own frame.
        let pull = Isometry3::translation(0.14, 0.0, 0.0);
        let chi = |g: &Isometry3<f64>| {
            vec![
                at(0.0, 0.0, 0.0, 0.0),
                Waypoint {
                    t_s: 1.0,
                    master_keypoint_from_slave_keypoint: g.inverse() * pull * g,
                },
            ]
        };
        let (a, b) = (chi(&grasp), chi(&turned));
        // Opposite in the grasp frames …
        let ya = a[1].master_keypoint_from_slave_keypoint.translation.vector;
        let yb = b[1].master_keypoint_from_slave_keypoint.translation.vector;
        assert!((ya + yb).norm() < 1e-9 && ya.norm() > 0.1);
        // … one motion of the object frame.
        let ma = object_frame_motion(&a, &grasp);
        let mb = object_frame_motion(&b, &turned);
        let d = ma[1].master_keypoint_from_slave_keypoint.translation.vector
            - mb[1].master_keypoint_from_slave_keypoint.translation.vector;
        assert!(d.norm() < 1e-9);
        assert!(
            (ma[1].master_keypoint_from_slave_keypoint.translation.vector
                - pull.translation.vector)
                .norm()
                < 1e-9
        );
    }

    #[test]
    fn a_held_program_fitted_in_the_object_frame_sees_no_grasp_inside() {
        // Regression (1-demo press_button, take_lid_off_saucepan: scaled path fitted at 0 mm,
        // replayed 30–150 mm off): the motion is fitted with master_keypoint = identity, so it
        // must run with it too; the grasp only turns its result.
        use fmimic_shared::model::{ObjectProperties, ProgramLanguage, SkillProgram};
        use fmimic_shared::program::{ProgramInputs, ProgramLimits, run_program};
        let props = |name: &str| ObjectProperties {
            name: name.into(),
            category: name.into(),
            bbox_size_m: [0.1, 0.1, 0.05],
            object_from_bbox: Isometry3::identity(),
            mesh: None,
            perceived_symmetry: None,
        };
        let grasp = Isometry3::translation(0.05, 0.0, 0.09)
            * UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        // M(t): the object frame's own keypoint, moved 0.1 m along object +x.
        let motion = "let out = []; out.push(waypoint(0.0, master_keypoint)); \
                      out.push(waypoint(1.0, pose(0.1, 0.0, 0.0) * master_keypoint)); out";
        let program = SkillProgram {
            language: ProgramLanguage::Rhai,
            source: held_program(motion),
            family: "test".into(),
        };
        let inputs = ProgramInputs {
            master: props("drawer"),
            slave: props("gripper"),
            master_keypoint: grasp,
            slave_keypoint: Isometry3::identity(),
            params: Default::default(),
        };
        let chi = run_program(&program, &inputs, &ProgramLimits::default()).unwrap();
        assert_eq!(chi.len(), 2);
        assert!(
            chi[0]
                .master_keypoint_from_slave_keypoint
                .translation
                .vector
                .norm()
                < 1e-9
        );
        let want = grasp.inverse() * Isometry3::translation(0.1, 0.0, 0.0) * grasp;
        let got = chi[1].master_keypoint_from_slave_keypoint;
        assert!((got.translation.vector - want.translation.vector).norm() < 1e-9);
    }
}
