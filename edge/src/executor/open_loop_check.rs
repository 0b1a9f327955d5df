//! The open-loop plan with the executor's plan-time checks (paper "Skill Adapter", last
//! paragraph: trajectory candidates are checked for feasibility and the most feasible is run).
//! An open-loop plan (`adapter::plan_open_loop`) is run step by step without looking; the
//! executor checks each candidate before it moves (`feasibility.rs`: the gripper's path, and
//! what it carries where it lets it go) and, when none is feasible, plans again with a
//! symmetric object's canonical frame turned about its axis (`pose_variants.rs`). This does the
//! same for the whole plan: it plans on the scene, then on the scene's symmetry-turn variants in
//! the executor's order, checks each plan, and keeps the first feasible one (else the most
//! feasible, with its first problem).
//!
//! A plan is checked group by group, as the executor checks a grasp with the skills that follow
//! it while the object stays held: a group is a grasp and the skills up to the next grasp; its
//! skills' objects are no obstacles to it; the grasped object (when the grasp encloses it) is
//! carried from where the fingers close to where they open. An open-loop plan does not know
//! where the gripper stands before it: the path is checked from the plan's first pose.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::Isometry3;

use fmimic_shared::model::{ObjectProperties, Phase, SkillContent};

use super::collision_shapes::{SceneShape, scene_shapes};
use super::execute::{MonitorParams, grasp_encloses};
use super::feasibility::{Carried, Feasibility, FeasibilityParams, feasibility_approaching, rank};
use super::pose_variants::{symmetric_about_axis, symmetry_turn_variants};
use super::run::{ExecutorParams, planning_properties};
use crate::adapter::{
    AdaptError, AdaptParams, OpenLoopPlan, RobotStep, SceneObject, plan_open_loop,
};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OpenLoopCheckParams {
    pub adapt: AdaptParams,
    pub feasibility: FeasibilityParams,
    /// A grasp whose TCP lies within this of the object's box encloses it, and carries it
    /// (`MonitorParams::enclose_margin_m`).
    pub enclose_margin_m: f64,
    /// Turns about the axis tried for a symmetric object: k·2π/n (`ExecutorParams`).
    pub symmetry_turns: usize,
    /// The most variant scenes planned (`ExecutorParams::max_pose_variants`).
    pub max_variants: usize,
}

impl Default for OpenLoopCheckParams {
    /// The executor's checks, with the open-loop plan's own adaptation (a sweep's free values
    /// chosen for the scene: nothing corrects an open-loop stroke afterwards).
    fn default() -> Self {
        let executor = ExecutorParams::default();
        Self {
            adapt: AdaptParams::default(),
            feasibility: executor.feasibility,
            enclose_margin_m: MonitorParams::default().enclose_margin_m,
            symmetry_turns: executor.symmetry_turns,
            max_variants: executor.max_pose_variants,
        }
    }
}

/// The plan chosen, how feasible it is, and the frame it was planned in.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedPlan {
    pub plan: OpenLoopPlan,
    pub feasibility: Feasibility,
    /// Turns about the symmetry axis of the objects turned for this plan (rad); empty: the
    /// canonical frames' convention.
    pub symmetry_turns: BTreeMap<String, f64>,
    /// Plans made and checked (the scene's and its variants' up to the chosen one).
    pub plans_checked: usize,
    /// When a variant's plan was chosen: the first problem of the plan on the scene as given.
    pub infeasible_as_given: Option<String>,
}

/// The open-loop plan of `skills` on `scene` (with the perceived properties where known), checked
/// as the executor checks its candidates (module docs). An error when the scene as given cannot
/// be planned on (as `plan_open_loop`); a variant that cannot is skipped.
pub fn checked_open_loop_plan(
    skills: &[(String, SkillContent)],
    scene: &[SceneObject],
    params: &OpenLoopCheckParams,
) -> Result<CheckedPlan, AdaptError> {
    let scene = planning_scene(skills, scene);
    let plan = plan_open_loop(skills, &scene, &params.adapt)?;
    let feasibility = check(skills, &scene, &plan, params);
    let mut checked = vec![CheckedPlan {
        plan,
        feasibility,
        symmetry_turns: BTreeMap::new(),
        plans_checked: 1,
        infeasible_as_given: None,
    }];
    if !checked[0].feasibility.fully_feasible() {
        let objects: BTreeSet<&String> = skills
            .iter()
            .flat_map(|(_, s)| [&s.master.name, &s.slave.name])
            .collect();
        let symmetric = symmetric_about_axis(objects, skills.iter().map(|(_, s)| s), &scene);
        let variants = symmetry_turn_variants(
            &scene,
            &symmetric,
            params.symmetry_turns,
            params.max_variants,
        );
        for v in variants {
            let Ok(plan) = plan_open_loop(skills, &v.scene, &params.adapt) else {
                continue;
            };
            let feasibility = check(skills, &v.scene, &plan, params);
            let feasible = feasibility.fully_feasible();
            checked.push(CheckedPlan {
                plan,
                feasibility,
                symmetry_turns: v.symmetry_turns,
                plans_checked: checked.len() + 1,
                infeasible_as_given: checked[0].feasibility.first_problem.clone(),
            });
            if feasible {
                break;
            }
        }
    }
    let feasibilities: Vec<Feasibility> = checked.iter().map(|c| c.feasibility.clone()).collect();
    let best = rank(&feasibilities)[0];
    let plans_checked = checked.len();
    let mut chosen = checked.swap_remove(best);
    chosen.plans_checked = plans_checked;
    Ok(chosen)
}

/// The scene with the properties the executor plans and checks with (`planning_properties`):
/// the skills' own for their objects, the perceived ones for the others.
fn planning_scene(skills: &[(String, SkillContent)], scene: &[SceneObject]) -> Vec<SceneObject> {
    let perceived: BTreeMap<String, ObjectProperties> = scene
        .iter()
        .filter_map(|o| Some((o.name.clone(), o.properties.clone()?)))
        .collect();
    let properties = planning_properties(skills.iter().map(|(_, s)| s), &perceived);
    scene
        .iter()
        .map(|o| SceneObject {
            properties: properties.get(&o.name).cloned(),
            ..o.clone()
        })
        .collect()
}

/// The feasibility of `plan` (made on `scene`), group by group (module docs), as one.
fn check(
    skills: &[(String, SkillContent)],
    scene: &[SceneObject],
    plan: &OpenLoopPlan,
    params: &OpenLoopCheckParams,
) -> Feasibility {
    let shapes = scene_shapes(scene, params.feasibility.table_z_m);
    let first_of_group: Vec<usize> = (0..skills.len())
        .filter(|&k| k == 0 || skills[k].1.phase == Phase::Grasp)
        .collect();
    let step_of = |k: usize| {
        plan.skill_starts
            .get(k)
            .copied()
            .unwrap_or(plan.steps.len())
            .min(plan.steps.len())
    };
    let parts: Vec<Feasibility> = first_of_group
        .iter()
        .enumerate()
        .map(|(g, &a)| {
            let b = first_of_group.get(g + 1).copied().unwrap_or(skills.len());
            let group = &skills[a..b];
            let (from, to) = (step_of(a), step_of(b));
            let excluded: BTreeSet<String> = group
                .iter()
                .flat_map(|(_, s)| [s.master.name.clone(), s.slave.name.clone()])
                .collect();
            let carried = carried_by_grasp(&group[0].1, scene, &shapes, params);
            let (start, width) = state_before(&plan.steps, from);
            let fp = FeasibilityParams {
                initial_width_m: width.unwrap_or(params.feasibility.initial_width_m),
                ..params.feasibility
            };
            let steps = &plan.steps[from..to.max(from)];
            match start.or_else(|| first_pose(steps)) {
                Some(start) => {
                    let approached = (group[0].1.phase == Phase::Grasp)
                        .then_some(group[0].1.master.name.as_str());
                    feasibility_approaching(
                        &start,
                        steps,
                        &shapes,
                        &excluded,
                        approached,
                        carried.as_ref(),
                        &fp,
                    )
                }
                // No motion at all: nothing to check.
                None => combined(&[]),
            }
        })
        .collect();
    combined(&parts)
}

/// What a grasp skill's grasp (at `AdaptParams::grasp_u` of its first region) carries: its
/// object's box, when the grasp encloses it (as the executor decides for a grasp candidate).
fn carried_by_grasp(
    skill: &SkillContent,
    scene: &[SceneObject],
    shapes: &[SceneShape],
    params: &OpenLoopCheckParams,
) -> Option<Carried> {
    if skill.phase != Phase::Grasp {
        return None;
    }
    let object = &skill.master.name;
    let grasp = skill.grasp_regions.first()?.grasp_at(params.adapt.grasp_u);
    let props = scene
        .iter()
        .find(|o| &o.name == object)
        .and_then(|o| o.properties.as_ref())
        .unwrap_or(&skill.master);
    if !grasp_encloses(props, &grasp, params.enclose_margin_m) {
        return None;
    }
    let shape = shapes.iter().find(|s| &s.name == object)?.clone();
    Some(Carried {
        shape,
        gripper_from_box: None,
    })
}

/// The last commanded pose and finger opening before step `index`.
fn state_before(steps: &[RobotStep], index: usize) -> (Option<Isometry3<f64>>, Option<f64>) {
    let mut pose = None;
    let mut width = None;
    for s in &steps[..index] {
        match s {
            RobotStep::MoveTo {
                world_from_gripper, ..
            } => pose = Some(*world_from_gripper),
            RobotStep::SetGripper { width_m, .. } => width = Some(*width_m),
        }
    }
    (pose, width)
}

fn first_pose(steps: &[RobotStep]) -> Option<Isometry3<f64>> {
    steps.iter().find_map(|s| match s {
        RobotStep::MoveTo {
            world_from_gripper, ..
        } => Some(*world_from_gripper),
        RobotStep::SetGripper { .. } => None,
    })
}

/// The groups' feasibilities as one plan's: counts added, the fraction over all samples, the
/// first group's problem first.
fn combined(parts: &[Feasibility]) -> Feasibility {
    let samples: usize = parts.iter().map(|f| f.samples).sum();
    let feasible: f64 = parts.iter().map(|f| f.fraction * f.samples as f64).sum();
    Feasibility {
        fraction: if samples > 0 {
            feasible / samples as f64
        } else {
            1.0
        },
        samples,
        collisions: parts.iter().map(|f| f.collisions).sum(),
        out_of_workspace: parts.iter().map(|f| f.out_of_workspace).sum(),
        over_limit: parts.iter().map(|f| f.over_limit).sum(),
        first_problem: parts.iter().find_map(|f| f.first_problem.clone()),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::executor::grasp_candidates::tests::{props, skill};
    use crate::executor::{PLACE_MARGIN_M, box_collisions};
    use fmimic_shared::model::{GraspRegion, ProgramLanguage, SkillProgram, Symmetry};
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    use std::f64::consts::{FRAC_PI_4, PI};

    /// How far the held motion carries the lid along its canonical frame's x (m).
    const CARRY_M: f64 = 0.35;

    /// Grasp the lid (symmetric about z) at its knob from above, carry it `CARRY_M` along its
    /// canonical x, 3 cm above where it stood, and let go.
    fn lid_skills() -> Vec<(String, SkillContent)> {
        let lid = props("lid", [0.18, 0.18, 0.036]);
        let base = SkillContent {
            task_text: "take the lid off".into(),
            subtask_text: "grasp the lid".into(),
            master: lid,
            grasp_regions: vec![GraspRegion {
                group: 0,
                part: "knob".into(),
                object_from_region: Isometry3::from_parts(
                    Translation3::new(0.0, 0.0, 0.02),
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
                ),
                region_from_grasp: Isometry3::identity(),
                translation_bounds_m: [[0.0; 2]; 3],
                rotation_bounds_rad: [[0.0; 2]; 3],
            }],
            symmetries: BTreeMap::from([("lid".to_owned(), Symmetry::AboutZ)]),
            mating_turns: BTreeMap::new(),
            ..skill([[0.0; 2]; 3])
        };
        // χ in the grasp frame (its z points down): up 10 cm, across, down to 3 cm up.
        let source = format!(
            "let chi = [];\n\
             chi.push(waypoint(0.0, pose(0.0, 0.0, 0.0)));\n\
             chi.push(waypoint(1.0, pose(0.0, 0.0, -0.1)));\n\
             chi.push(waypoint(2.0, pose({CARRY_M}, 0.0, -0.1)));\n\
             chi.push(waypoint(3.0, pose({CARRY_M}, 0.0, -0.03)));\n\
             chi\n"
        );
        let carry = SkillContent {
            subtask_text: "take the lid off".into(),
            phase: Phase::Manipulation,
            grasp_regions: vec![],
            program: Some(SkillProgram {
                language: ProgramLanguage::Rhai,
                source,
                family: "test".into(),
            }),
            release_after: true,
            ..base.clone()
        };
        vec![("grasp".into(), base), ("carry".into(), carry)]
    }

    /// The lid on the table at the origin, and a 4.5 cm high trivet just inside the lid's rim
    /// where the learned carry puts it down (its box, when perceived).
    fn scene(trivet_perceived: bool) -> Vec<SceneObject> {
        vec![
            SceneObject {
                name: "lid".into(),
                world_from_object: Isometry3::identity(),
                properties: None,
                symmetry_turn_rad: 0.0,
            },
            SceneObject {
                name: "trivet".into(),
                world_from_object: Isometry3::translation(CARRY_M + 0.06, 0.0, 0.0),
                properties: trivet_perceived.then(|| props("trivet", [0.04, 0.06, 0.045])),
                symmetry_turn_rad: 0.0,
            },
        ]
    }

    /// The lid's box where the plan lets go of it (the pose before the fingers open, with the
    /// lid held as it was where they closed).
    fn lid_box_at_release(plan: &OpenLoopPlan) -> Isometry3<f64> {
        let lid = props("lid", [0.18, 0.18, 0.036]);
        let mut last = None;
        let mut at_close = None;
        let mut width = f64::INFINITY;
        for s in &plan.steps {
            match s {
                RobotStep::MoveTo {
                    world_from_gripper, ..
                } => last = Some(*world_from_gripper),
                RobotStep::SetGripper { width_m, .. } => {
                    if *width_m < width && width.is_finite() {
                        at_close = last;
                    } else if *width_m > width && at_close.is_some() {
                        let gripper_from_lid = at_close.unwrap().inverse();
                        return last.unwrap() * gripper_from_lid * lid.object_from_bbox;
                    }
                    width = *width_m;
                }
            }
        }
        panic!("the plan never lets go of the lid")
    }

    fn hits_trivet(world_from_lid_box: &Isometry3<f64>, trivet: &SceneShape) -> bool {
        let half = [
            0.09 - PLACE_MARGIN_M,
            0.09 - PLACE_MARGIN_M,
            0.018 - PLACE_MARGIN_M,
        ];
        !box_collisions(world_from_lid_box, &half, std::iter::once(trivet)).is_empty()
    }

    #[test]
    fn a_lid_put_down_on_a_perceived_obstacle_is_planned_turned_about_its_axis() {
        let skills = lid_skills();
        let scene = scene(true);
        let params = OpenLoopCheckParams::default();
        let trivet = scene_shapes(&scene, None)
            .into_iter()
            .find(|s| s.name == "trivet")
            .unwrap();
        // The convention's frame puts the lid down on the trivet: the check says so.
        let default = plan_open_loop(&skills, &scene, &params.adapt).unwrap();
        let at = lid_box_at_release(&default);
        assert!(hits_trivet(&at, &trivet), "{at}");
        let f = check(&skills, &planning_scene(&skills, &scene), &default, &params);
        let problem = f.first_problem.clone().unwrap_or_default();
        assert!(
            problem.contains("release") && problem.contains("trivet"),
            "{f:?}"
        );
        // The first turn (2π/8) carries it clear; that plan is the adapter's on the turned frame.
        let checked = checked_open_loop_plan(&skills, &scene, &params).unwrap();
        assert_eq!(checked.symmetry_turns.len(), 1, "{checked:?}");
        assert!((checked.symmetry_turns["lid"] - FRAC_PI_4).abs() < 1e-12);
        assert!(checked.feasibility.fully_feasible(), "{checked:?}");
        assert_eq!(checked.plans_checked, 2);
        assert_eq!(checked.infeasible_as_given.as_ref(), Some(&problem));
        let at = lid_box_at_release(&checked.plan);
        assert!(!hits_trivet(&at, &trivet), "{at}");
        // Put down CARRY_M from where it stood along the turned x, 3 cm up (within 1 mm).
        let expected = Vector3::new(CARRY_M * FRAC_PI_4.cos(), CARRY_M * FRAC_PI_4.sin(), 0.048);
        assert!((at.translation.vector - expected).norm() < 1e-3, "{at}");
        let turned: Vec<SceneObject> = scene
            .iter()
            .map(|o| SceneObject {
                symmetry_turn_rad: if o.name == "lid" { FRAC_PI_4 } else { 0.0 },
                ..o.clone()
            })
            .collect();
        assert_eq!(
            checked.plan,
            plan_open_loop(&skills, &turned, &params.adapt).unwrap()
        );
    }

    #[test]
    fn a_symmetry_the_perceived_model_does_not_keep_is_not_taken_and_the_mating_turn_is() {
        // The skills' lid keeps a half turn about z (a hexagonal peg's grip block, say); the lid
        // on the scene stands turned 150°, so its canonical frame is at −30°.
        let half = Symmetry::Finite {
            rotations_xyzw: vec![[0.0, 0.0, 1.0, 0.0]],
        };
        let params = OpenLoopCheckParams::default();
        let yaw = 150f64.to_radians();
        let carried_towards = |perceived: Option<Symmetry>, mating: bool| {
            let skills: Vec<(String, SkillContent)> = lid_skills()
                .into_iter()
                .map(|(id, mut s)| {
                    s.symmetries = BTreeMap::from([("lid".to_owned(), half.clone())]);
                    if mating {
                        s.mating_turns = BTreeMap::from([("lid".to_owned(), [0.0, 0.0, 1.0, 0.0])]);
                    }
                    (id, s)
                })
                .collect();
            let mut lid = props("lid", [0.18, 0.18, 0.036]);
            lid.perceived_symmetry = perceived;
            let scene = vec![SceneObject {
                name: "lid".into(),
                world_from_object: Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
                ),
                properties: Some(lid),
                symmetry_turn_rad: 0.0,
            }];
            let checked = checked_open_loop_plan(&skills, &scene, &params).unwrap();
            let at = lid_box_at_release(&checked.plan).translation.vector;
            at.y.atan2(at.x).to_degrees()
        };
        let none = Symmetry::Finite {
            rotations_xyzw: vec![],
        };
        // Nothing perceived of the model, or a model that keeps the half turn: canonical.
        assert!((carried_towards(None, false) + 30.0).abs() < 0.5);
        assert!((carried_towards(Some(Symmetry::AboutZ), false) + 30.0).abs() < 0.5);
        // A model that keeps no turn: the lid's own frame …
        assert!((carried_towards(Some(none.clone()), false) - 150.0).abs() < 0.5);
        // … or, with a mating turn, that frame turned back by it.
        assert!((carried_towards(Some(none), true) + 30.0).abs() < 0.5);
    }

    #[test]
    fn a_scene_without_perceived_boxes_plans_as_before() {
        let skills = lid_skills();
        let params = OpenLoopCheckParams::default();
        let scene = scene(false);
        let checked = checked_open_loop_plan(&skills, &scene, &params).unwrap();
        assert_eq!(
            checked.plan,
            plan_open_loop(&skills, &scene, &params.adapt).unwrap()
        );
        assert!(checked.symmetry_turns.is_empty());
        assert_eq!(checked.plans_checked, 1);
        assert_eq!(checked.infeasible_as_given, None);
        assert!(checked.feasibility.fully_feasible(), "{checked:?}");
        assert!(checked.feasibility.samples > 10, "{checked:?}");
    }

    #[test]
    fn a_scene_without_the_skills_object_is_an_error() {
        let skills = lid_skills();
        let scene: Vec<SceneObject> = scene(true)
            .into_iter()
            .filter(|o| o.name != "lid")
            .collect();
        let e = checked_open_loop_plan(&skills, &scene, &OpenLoopCheckParams::default());
        assert!(
            matches!(&e, Err(AdaptError::MissingObject { object, .. }) if object == "lid"),
            "{e:?}"
        );
    }
}
