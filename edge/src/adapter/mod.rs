//! Skill adaptation to the scene in front of a robot (paper "Skill Adapter …" and the last
//! paragraph of "Learning with hierarchical constraint representations"): grasp candidates
//! from the learned grasp regions, trajectory candidates from the skill program evaluated on
//! the perceived objects' properties and keypoint frames, turned into gripper poses in the
//! world frame through the perceived object poses.

mod error;
pub mod gathering;
mod open_loop_plan;

pub use error::AdaptError;
pub use open_loop_plan::{
    AdaptParams, OpenLoopPlan, RobotStep, SceneObject, plan_open_loop, scene_symmetry, skill_frame,
    skill_trajectory,
};
