//! The skill learner (paper "Skill Learner with Hierarchical Representations"): grounded demos
//! → keypoint frames and waypoints → grasping constraints (grouped keypoint frames → bounded
//! regions) and manipulation constraints (a skill program checked against the demos) → skills
//! and a plan for the knowledge bank. One file per step.

pub mod constrained_motion;
mod error;
pub mod grasp_constraints;
pub mod grasp_opening;
pub mod grasp_seating;
pub mod hand_opening;
mod held_object;
pub mod keypoint_waypoint_extraction;
mod learn;
pub mod manipulation_constraints;
pub mod object_properties;
pub mod object_symmetry;
pub mod reach;
pub mod subtask_goal;
pub mod symmetric_turn;

pub use error::LearnError;
pub use grasp_constraints::grasp_region;
pub use hand_opening::{OpeningTrack, read_opening_track};
pub use keypoint_waypoint_extraction::{
    ExtractionParams, GraspInteraction, ManipulationInteraction, SegmentView,
};
pub use learn::{DemoInput, LearnedSkill, LearnedTask, LearnerParams, learn, skill_slug};
pub use manipulation_constraints::{LearnedConstraints, ManipulationDemo, ProgramCheckParams};
