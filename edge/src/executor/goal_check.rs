//! End-state checks (docs/EXECUTOR.md): after a subtask, the executor observes the scene and
//! compares the relation the skill's goal is of (`fmimic_shared::model::goal`) with the goal
//! the demos reached at t_e. A miss is a failure that goes to failure correction like any
//! other the monitor sees; a run whose last check fails is reported failed with the measured
//! error.
//!
//! The objects are taken in the frames the skill's keypoint frames are in (`skill_frame`: the
//! canonical frame of a symmetric object), as the adapter plans in them. The tolerance is the
//! demos' spread plus the perception error the check must allow ([`GoalCheckParams`]).

use nalgebra::{Isometry3, Translation3, Vector3};
use serde::Serialize;

use fmimic_shared::model::{GoalMiss, GoalRelation, GoalTolerance, SkillContent, SubtaskGoal};

use super::ExecutorError;
use crate::adapter::{SceneObject, skill_frame};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalCheckParams {
    /// Whether subtasks are checked against their goals at all.
    pub enabled: bool,
    /// Whether a held motion's displacement goal is checked. Off: its goal comes from the
    /// demo's χ, the gripper's motion, and a part on a joint stops at its limit while the
    /// demonstrator's hand slides on along the handle (open_drawer: the drawer fully open,
    /// 23 mm short of the hand's pull, failed the check and was pulled again). Checking it needs
    /// the object's own track at t_e in the goal.
    pub held_displacement: bool,
    /// `floor_m` / `floor_rad`: the error of a relation between two perceived objects that is
    /// not the subtask's: 3σ of the filtered per-reply noise of both (σ 5 mm / 2° over 48
    /// observations: about 3 mm / 1.2° for the pair) plus a steady bias of up to 2.5 mm /
    /// 1.5° on each object, which no filter removes: 8 mm and 5°. `spread_factor` 1: the
    /// demos' own spread as it was measured.
    pub tolerance: GoalTolerance,
}

impl Default for GoalCheckParams {
    fn default() -> Self {
        Self {
            enabled: true,
            held_displacement: false,
            tolerance: GoalTolerance {
                floor_m: 0.008,
                floor_rad: 5f64.to_radians(),
                spread_factor: 1.0,
            },
        }
    }
}

/// What a check measured, for the run log and the failure's words.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoalCheck {
    pub relation: GoalRelation,
    pub miss: GoalMiss,
    pub reached: bool,
    /// Where the object whose pose the relation measures would stand at the goal, in the
    /// world: its observed pose moved by the position error, expressed in the world.
    #[serde(with = "fmimic_shared::model::pose")]
    pub expected_world_from_object: Isometry3<f64>,
}

impl GoalCheck {
    /// The miss in words: the largest position error and the angle error.
    pub fn describe(&self, skill: &SkillContent) -> String {
        let e = &self.miss.position_error_m;
        let largest = e.iter().map(|x| x.abs()).fold(0.0, f64::max);
        let what = match self.relation {
            GoalRelation::HeldDisplacement => format!("the {} moved", skill.master.name),
            _ => format!("the {} lies", skill.slave.name),
        };
        format!(
            "{what} {:.0} mm / {:.1}° from the demos' end state ({:.1}× the tolerance; error \
             per axis {:.1}, {:.1}, {:.1} mm)",
            largest * 1e3,
            self.miss.angle_error_rad.abs().to_degrees(),
            self.miss.ratio,
            e[0] * 1e3,
            e[1] * 1e3,
            e[2] * 1e3
        )
    }
}

/// (world_from_reference, reference_from_object) of an observed relation.
pub type ObservedRelation = (Isometry3<f64>, Isometry3<f64>);

/// The relation `goal` is of in `scene`, with the objects in the skill's frames:
/// (world_from_reference, reference_from_object), the reference the master (slave in master)
/// or the master at its grasp (a displacement), whose pose `master_at_grasp` gives. `None` for
/// a grasp's goal (the grasp is checked by the fingers) or a displacement whose grasp pose is
/// not known.
pub fn observed_relation(
    skill_id: &str,
    skill: &SkillContent,
    goal: &SubtaskGoal,
    scene: &[SceneObject],
    master_at_grasp: Option<&SceneObject>,
) -> Result<Option<ObservedRelation>, ExecutorError> {
    let frame = |scene: &[SceneObject], name: &str| {
        skill_frame(scene, skill_id, skill, name)
            .map(|o| o.world_from_object)
            .map_err(|source| ExecutorError::Adapt {
                subtask: skill.subtask_text.clone(),
                source,
            })
    };
    let (reference, object) = match goal.relation {
        GoalRelation::Holding => return Ok(None),
        GoalRelation::SlaveInMaster => (
            frame(scene, &skill.master.name)?,
            frame(scene, &skill.slave.name)?,
        ),
        GoalRelation::HeldDisplacement => match master_at_grasp {
            Some(at_grasp) => (
                frame(std::slice::from_ref(at_grasp), &skill.master.name)?,
                frame(scene, &skill.master.name)?,
            ),
            None => return Ok(None),
        },
    };
    Ok(Some((reference, reference.inverse() * object)))
}

/// The position error of `miss` as a vector in the reference frame (about the axis: along the
/// relation's radial direction and z).
fn error_in_reference(
    goal: &SubtaskGoal,
    relation: &Isometry3<f64>,
    miss: &GoalMiss,
) -> Vector3<f64> {
    let e = miss.position_error_m;
    if !goal.about_axis {
        return Vector3::new(e[0], e[1], e[2]);
    }
    let t = relation.translation.vector;
    let r = t.x.hypot(t.y);
    let radial = if r > 1e-9 {
        Vector3::new(t.x / r, t.y / r, 0.0)
    } else {
        Vector3::zeros()
    };
    radial * e[0] + Vector3::z() * e[2]
}

/// Checks `skill`'s goal on `scene`; `None` when the skill has no goal to observe.
pub fn goal_check(
    skill_id: &str,
    skill: &SkillContent,
    scene: &[SceneObject],
    master_at_grasp: Option<&SceneObject>,
    params: &GoalCheckParams,
) -> Result<Option<GoalCheck>, ExecutorError> {
    let Some(goal) = skill.goal.as_ref().filter(|g| {
        params.enabled && (g.relation != GoalRelation::HeldDisplacement || params.held_displacement)
    }) else {
        return Ok(None);
    };
    let Some((world_from_reference, relation)) =
        observed_relation(skill_id, skill, goal, scene, master_at_grasp)?
    else {
        return Ok(None);
    };
    let miss = goal.miss(&relation, &params.tolerance);
    let world_from_object = world_from_reference * relation;
    let correction = world_from_reference.rotation * -error_in_reference(goal, &relation, &miss);
    Ok(Some(GoalCheck {
        relation: goal.relation,
        reached: miss.ratio <= 1.0,
        expected_world_from_object: Translation3::from(correction) * world_from_object,
        miss,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use fmimic_shared::model::{Phase, SemanticConstraint};

    fn props(name: &str) -> fmimic_shared::model::ObjectProperties {
        fmimic_shared::model::ObjectProperties {
            name: name.into(),
            category: name.into(),
            bbox_size_m: [0.05, 0.05, 0.05],
            object_from_bbox: Isometry3::identity(),
            mesh: None,
            perceived_symmetry: None,
        }
    }

    fn skill(goal: SubtaskGoal) -> SkillContent {
        SkillContent {
            task_text: "insert the peg".into(),
            subtask_text: "insert the peg into the board".into(),
            phase: Phase::Manipulation,
            master: props("board"),
            slave: props("peg"),
            keypoint_frames: vec![],
            demo_waypoints: vec![],
            semantic: SemanticConstraint::default(),
            grasp_regions: vec![],
            program: None,
            high_precision: true,
            source_demos: vec![],
            release_after: true,
            reproduction_error_m: None,
            program_error: None,
            open_width_m: None,
            symmetries: Default::default(),
            mating_turns: Default::default(),
            gathered: vec![],
            goal: Some(goal),
        }
    }

    fn object(name: &str, at: Isometry3<f64>) -> SceneObject {
        SceneObject {
            name: name.into(),
            world_from_object: at,
            properties: None,
            symmetry_turn_rad: 0.0,
        }
    }

    fn params() -> GoalCheckParams {
        GoalCheckParams {
            enabled: true,
            held_displacement: true,
            tolerance: GoalTolerance {
                floor_m: 0.008,
                floor_rad: 0.1,
                spread_factor: 1.0,
            },
        }
    }

    #[test]
    fn a_peg_on_top_of_the_board_misses_and_the_correction_points_into_the_hole() {
        let goal = SubtaskGoal::from_demos(
            GoalRelation::SlaveInMaster,
            false,
            &[Isometry3::translation(0.0, 0.0, -0.02)],
            false,
        )
        .unwrap();
        let s = skill(goal);
        // The board turned a quarter about z and moved: the relation is in its frame.
        let board = Isometry3::new(
            Vector3::new(0.4, 0.1, 0.0),
            Vector3::z() * std::f64::consts::FRAC_PI_2,
        );
        let on_top = board * Isometry3::translation(0.003, 0.0, 0.001);
        let scene = [object("board", board), object("peg", on_top)];
        let c = goal_check("s", &s, &scene, None, &params())
            .unwrap()
            .unwrap();
        assert!(!c.reached, "{c:?}");
        assert!((c.miss.position_error_m[2] - 0.021).abs() < 1e-9);
        // The expected pose is the goal's, in the world.
        let expected = board * Isometry3::translation(0.0, 0.0, -0.02);
        let off = c.expected_world_from_object.translation.vector - expected.translation.vector;
        assert!(off.norm() < 1e-6, "{off:?}");
        let inside = board * Isometry3::translation(0.002, 0.001, -0.018);
        let scene = [object("board", board), object("peg", inside)];
        assert!(
            goal_check("s", &s, &scene, None, &params())
                .unwrap()
                .unwrap()
                .reached
        );
    }

    #[test]
    fn a_displacement_needs_the_grasp_pose_and_a_missing_object_is_an_error() {
        let goal = SubtaskGoal::from_demos(
            GoalRelation::HeldDisplacement,
            false,
            &[Isometry3::translation(-0.15, 0.0, 0.0)],
            false,
        )
        .unwrap();
        let mut s = skill(goal);
        s.master = props("drawer");
        s.slave = props("gripper");
        let closed = Isometry3::translation(0.5, 0.0, 0.1);
        let half = Isometry3::translation(0.43, 0.0, 0.1);
        let scene = [object("drawer", half)];
        assert!(
            goal_check("s", &s, &scene, None, &params())
                .unwrap()
                .is_none()
        );
        let at_grasp = object("drawer", closed);
        let c = goal_check("s", &s, &scene, Some(&at_grasp), &params())
            .unwrap()
            .unwrap();
        assert!(!c.reached);
        assert!((c.miss.position_error_m[0] - 0.08).abs() < 1e-9);
        assert!((c.expected_world_from_object.translation.x - 0.35).abs() < 1e-9);
        assert!(goal_check("s", &s, &[], Some(&at_grasp), &params()).is_err());
    }
}
