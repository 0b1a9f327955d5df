//! The executor: the paper's run path on one robot (DESIGN.md "The paths through the system",
//! Run). Instruction + scene → high-level plan → per subtask three-step retrieval → grasp
//! candidates in the learned grasp regions → trajectory candidates from the skill programs →
//! feasibility (workspace, limits, parry3d collisions) → execution on a [`crate::robot::Robot`]
//! → monitoring of the object poses with up to 2 corrections → a run report and an MCAP log.
//! One file per step of the paper.

mod collision_shapes;
mod contact_search;
mod error;
mod execute;
mod failure_correction;
mod feasibility;
mod gather_check;
mod goal_check;
mod grasp_candidates;
mod high_level_plan;
mod open_loop_check;
mod pose_filter;
mod pose_variants;
mod retrieval;
mod run;
mod run_log;
mod skill_source;
mod trajectory_candidates;

pub use collision_shapes::{
    GripperGeometry, SceneShape, box_collisions, gripper_collisions, scene_shapes,
};
pub use contact_search::{ContactSearchParams, offset_pose, shortfall, spiral_offsets};
pub use error::ExecutorError;
pub use execute::{
    FollowCheck, MonitorParams, execute_steps, follow_check, grasp_encloses, holding, observed_pose,
};
pub use failure_correction::{Failure, Recovery, back_off, correct};
pub use feasibility::{
    Carried, Feasibility, FeasibilityParams, PLACE_MARGIN_M, feasibility, feasibility_carrying,
    rank,
};
pub use goal_check::{GoalCheck, GoalCheckParams, ObservedRelation, goal_check, observed_relation};
pub use grasp_candidates::{GraspCandidate, GraspPad, grasp_candidates, padded_region};
pub use high_level_plan::{HighLevelPlan, detections, high_level_plan};
pub use open_loop_check::{CheckedPlan, OpenLoopCheckParams, checked_open_loop_plan};
pub use pose_filter::{PoseFilterParams, filtered, robust_mean};
pub use pose_variants::{
    SceneVariant, apply_to_observation, half_turns, scene_variants, symmetric_about_axis,
    symmetry_turn_variants,
};
pub use retrieval::{RetrievalParams, Retrieved, retrieve_skill, shape_similarity, text_scores};
pub use run::{
    ExecutorParams, RunInputs, RunResult, planning_properties, run_task, scene_from_observation,
};
pub use run_log::{RunLog, TOPICS, Topic};
pub use skill_source::{InMemorySkills, SkillRecord, SkillSource};
pub use trajectory_candidates::{
    TrajectoryCandidate, shifted, trajectory_candidates, with_fixed_grasp,
};
