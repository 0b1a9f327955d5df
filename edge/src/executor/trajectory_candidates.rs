//! Trajectory candidates (paper "Skill Adapter": trajectory candidates from the manipulation
//! constraints, turned into world-frame poses with the perceived object poses x^O_W and the
//! keypoint frames ℱ; end-effector candidates from each grasp candidate). The adapter
//! (`plan_open_loop`) evaluates the skill programs; this file fixes each candidate's grasp and
//! cuts the subtask's own steps out of the task's plan.

use nalgebra::Isometry3;

use fmimic_shared::model::{Phase, SkillContent};

use super::ExecutorError;
use super::grasp_candidates::GraspCandidate;
use crate::adapter::{AdaptParams, RobotStep, SceneObject, plan_open_loop};

/// A grasp skill whose only region is the single grasp `object_from_gripper` (zero extent), so
/// that the adapter grasps exactly there.
pub fn with_fixed_grasp(skill: &SkillContent, object_from_gripper: Isometry3<f64>) -> SkillContent {
    let mut fixed = skill.clone();
    let (group, part) = skill
        .grasp_regions
        .first()
        .map(|r| (r.group, r.part.clone()))
        .unwrap_or((0, "grasp".into()));
    fixed.grasp_regions = vec![fmimic_shared::model::GraspRegion {
        group,
        part,
        object_from_region: object_from_gripper,
        region_from_grasp: Isometry3::identity(),
        translation_bounds_m: [[0.0; 2]; 3],
        rotation_bounds_rad: [[0.0; 2]; 3],
    }];
    fixed
}

/// One candidate for a subtask.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryCandidate {
    /// The grasp, for a grasp subtask.
    pub grasp: Option<GraspCandidate>,
    /// The subtask's own steps.
    pub steps: Vec<RobotStep>,
    /// The steps of the following skills while the object stays held: checked for
    /// feasibility with the candidate, run later (re-planned on the scene then).
    pub lookahead: Vec<RobotStep>,
}

fn plan(
    subtask: &str,
    skills: &[(String, SkillContent)],
    scene: &[SceneObject],
    params: &AdaptParams,
) -> Result<Vec<RobotStep>, ExecutorError> {
    plan_open_loop(skills, scene, params)
        .map(|p| p.steps)
        .map_err(|source| ExecutorError::Adapt {
            subtask: subtask.to_owned(),
            source,
        })
}

/// The steps `plan(longer)` adds after `plan(shorter)`: the adapter appends each skill's steps
/// after the earlier ones', so the earlier plan is a prefix of the longer one.
fn suffix(
    subtask: &str,
    shorter: &[RobotStep],
    longer: Vec<RobotStep>,
) -> Result<Vec<RobotStep>, ExecutorError> {
    if !longer.starts_with(shorter) {
        return Err(ExecutorError::NotIncremental {
            subtask: subtask.to_owned(),
        });
    }
    Ok(longer[shorter.len()..].to_vec())
}

/// Candidates for `current`, after the skills already run (`done`, grasps fixed to the ones
/// made) and before `following` (looked ahead for feasibility), on `scene`. A grasp skill gives
/// one candidate per grasp; a manipulation gives one (its program is deterministic given the
/// grasp already made).
pub fn trajectory_candidates(
    subtask: &str,
    done: &[(String, SkillContent)],
    current: &(String, SkillContent),
    following: &[(String, SkillContent)],
    scene: &[SceneObject],
    grasps: &[GraspCandidate],
    params: &AdaptParams,
) -> Result<Vec<TrajectoryCandidate>, ExecutorError> {
    let before = plan(subtask, done, scene, params)?;
    let variants: Vec<(Option<GraspCandidate>, (String, SkillContent))> =
        if current.1.phase == Phase::Grasp {
            grasps
                .iter()
                .map(|g| {
                    (
                        Some(g.clone()),
                        (
                            current.0.clone(),
                            with_fixed_grasp(&current.1, g.object_from_gripper),
                        ),
                    )
                })
                .collect()
        } else {
            vec![(None, current.clone())]
        };
    let mut out = Vec::with_capacity(variants.len());
    for (grasp, skill) in variants {
        let mut skills = done.to_vec();
        skills.push(skill);
        let with_current = plan(subtask, &skills, scene, params)?;
        skills.extend_from_slice(following);
        let all = plan(subtask, &skills, scene, params)?;
        let lookahead = suffix(subtask, &with_current, all)?;
        let steps = suffix(subtask, &before, with_current)?;
        out.push(TrajectoryCandidate {
            grasp,
            steps,
            lookahead,
        });
    }
    Ok(out)
}

/// The steps with every pose shifted by a world-frame offset (a correction).
pub fn shifted(steps: &[RobotStep], offset_m: [f64; 3]) -> Vec<RobotStep> {
    let t = nalgebra::Translation3::new(offset_m[0], offset_m[1], offset_m[2]);
    steps
        .iter()
        .map(|s| match s {
            RobotStep::MoveTo {
                world_from_gripper,
                label,
            } => RobotStep::MoveTo {
                world_from_gripper: t * world_from_gripper,
                label: label.clone(),
            },
            other => other.clone(),
        })
        .collect()
}
