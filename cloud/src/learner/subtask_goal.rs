//! The goal of a manipulation subtask: where each demo's motion ended (t_e), in object frames,
//! with the demos' spread (`fmimic_shared::model::goal`). The executor checks it after the
//! subtask (docs/EXECUTOR.md, "End-state checks").
//!
//! Each demo's relation comes from its own keypoint frames: χ(t_e) is in the frames ℱ_m, ℱ_s
//! that demo's interaction was extracted with.
//! - Onto a master: master_from_slave = ℱ_m · χ(t_e) · ℱ_s⁻¹.
//! - A held motion (the slave is the gripper): ℱ_m = g = object_from_grasp and χ(t) is the
//!   gripper in the grasp frame frozen at the grasp, so the object's displacement is
//!   M(t_e) = g · χ(t_e) · g⁻¹ (`constrained_motion::object_frame_motion`).

use std::collections::BTreeMap;

use nalgebra::Isometry3;

use fmimic_shared::model::{GoalRelation, SubtaskGoal, Symmetry, z_turns};

use super::manipulation_constraints::ManipulationDemo;

/// Whether an object's frame is only defined up to a turn about its z axis.
fn turns_about_z(symmetries: &BTreeMap<String, Symmetry>, name: &str) -> bool {
    match symmetries.get(name) {
        Some(Symmetry::AboutZ | Symmetry::Spherical) => true,
        Some(s) => z_turns(s).is_some(),
        None => false,
    }
}

/// One demo's relation at t_e, if its motion has a waypoint.
fn relation_at_end(demo: &ManipulationDemo, held: bool) -> Option<Isometry3<f64>> {
    let i = &demo.interaction;
    let chi = i.waypoints.last()?.master_keypoint_from_slave_keypoint;
    Some(if held {
        i.master_keypoint * chi * i.master_keypoint.inverse()
    } else {
        i.master_keypoint * chi * i.slave_keypoint.inverse()
    })
}

/// The goal of a manipulation learned from `demos` less the `outliers` (0-based; all demos when
/// every one is an outlier); `release_after`: the fingers open when the motion is done.
pub fn manipulation_goal(
    demos: &[ManipulationDemo],
    outliers: &[usize],
    symmetries: &BTreeMap<String, Symmetry>,
    release_after: bool,
) -> Option<SubtaskGoal> {
    let first = demos.first()?;
    let held = first.slave.category == "gripper";
    let kept: Vec<&ManipulationDemo> = demos
        .iter()
        .enumerate()
        .filter(|(k, _)| !outliers.contains(k))
        .map(|(_, d)| d)
        .collect();
    let kept = if kept.is_empty() {
        demos.iter().collect()
    } else {
        kept
    };
    let relations: Vec<Isometry3<f64>> = kept
        .iter()
        .filter_map(|d| relation_at_end(d, held))
        .collect();
    let (relation, about_axis) = if held {
        (
            GoalRelation::HeldDisplacement,
            turns_about_z(symmetries, &first.master.name),
        )
    } else {
        (
            GoalRelation::SlaveInMaster,
            turns_about_z(symmetries, &first.master.name),
        )
    };
    SubtaskGoal::from_demos(relation, about_axis, &relations, !release_after)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learner::ManipulationInteraction;
    use fmimic_shared::model::{ObjectProperties, Waypoint};
    use nalgebra::{UnitQuaternion, Vector3};

    fn props(name: &str, category: &str) -> ObjectProperties {
        ObjectProperties {
            name: name.into(),
            category: category.into(),
            bbox_size_m: [0.1, 0.1, 0.05],
            object_from_bbox: Isometry3::identity(),
            mesh: None,
            perceived_symmetry: None,
        }
    }

    fn demo(
        master_keypoint: Isometry3<f64>,
        slave_keypoint: Isometry3<f64>,
        end: Isometry3<f64>,
        slave: ObjectProperties,
    ) -> ManipulationDemo {
        ManipulationDemo {
            interaction: ManipulationInteraction {
                master_keypoint,
                slave_keypoint,
                waypoints: vec![
                    Waypoint {
                        t_s: 0.0,
                        master_keypoint_from_slave_keypoint: Isometry3::translation(0.0, 0.0, 0.1),
                    },
                    Waypoint {
                        t_s: 1.0,
                        master_keypoint_from_slave_keypoint: end,
                    },
                ],
            },
            master: props("board", "board"),
            slave,
        }
    }

    #[test]
    fn a_placement_goal_is_the_slave_in_the_master_object_frame() {
        // ℱ_m 3 cm above the board's origin, ℱ_s 2 cm above the peg's: χ(t_e) = identity puts
        // the peg's origin 1 cm above the board's.
        let d = demo(
            Isometry3::translation(0.0, 0.0, 0.03),
            Isometry3::translation(0.0, 0.0, 0.02),
            Isometry3::identity(),
            props("peg", "peg"),
        );
        let g = manipulation_goal(&[d], &[], &BTreeMap::new(), true).unwrap();
        assert_eq!(g.relation, GoalRelation::SlaveInMaster);
        approx::assert_relative_eq!(g.position_m[2], 0.01, epsilon = 1e-12);
        assert!(!g.holding);
        assert!(!g.about_axis);
    }

    #[test]
    fn a_held_motion_goal_is_the_objects_displacement_in_its_grasp_frame() {
        // Grasped 5 cm in front of the drawer's origin, pulled 15 cm along the grasp's z
        // (which points along the drawer's -x).
        let object_from_grasp = Isometry3::from_parts(
            nalgebra::Translation3::new(0.05, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2),
        );
        let pulled = Isometry3::translation(0.0, 0.0, 0.15);
        let d = demo(
            object_from_grasp,
            Isometry3::identity(),
            pulled,
            props("gripper", "gripper"),
        );
        let mut sym = BTreeMap::new();
        sym.insert("board".to_owned(), Symmetry::AboutZ);
        let g = manipulation_goal(&[d], &[], &BTreeMap::new(), false).unwrap();
        assert_eq!(g.relation, GoalRelation::HeldDisplacement);
        approx::assert_relative_eq!(g.position_m[0], -0.15, epsilon = 1e-9);
        approx::assert_relative_eq!(g.position_m[2], 0.0, epsilon = 1e-9);
        assert!(g.holding);
        let d2 = demo(
            object_from_grasp,
            Isometry3::identity(),
            pulled,
            props("gripper", "gripper"),
        );
        assert!(
            manipulation_goal(&[d2], &[], &sym, false)
                .unwrap()
                .about_axis
        );
    }

    #[test]
    fn outliers_are_left_out_of_the_goal() {
        let slave = props("peg", "peg");
        let at = |z| {
            demo(
                Isometry3::identity(),
                Isometry3::identity(),
                Isometry3::translation(0.0, 0.0, z),
                slave.clone(),
            )
        };
        let demos = [at(-0.02), at(-0.021), at(0.05)];
        let g = manipulation_goal(&demos, &[2], &BTreeMap::new(), true).unwrap();
        assert_eq!(g.demos, 2);
        assert!(g.spread_m[2] < 0.001);
        let all = manipulation_goal(&demos, &[0, 1, 2], &BTreeMap::new(), true).unwrap();
        assert_eq!(all.demos, 3);
    }
}
