//! The data model: the paper's symbols as types (see DESIGN.md "Data model").
//!
//! Every stored record carries `schema_version` and a content hash; poses are
//! `nalgebra::Isometry3<f64>`, readable in JSON and packed little-endian bytes in CBOR.

mod constraints;
pub mod goal;
mod grounded;
mod hash;
mod keypoints;
pub mod model_symmetry;
mod object;
pub mod packed;
mod plan;
pub mod pose;
mod report;
mod segment;
mod skill;
mod symmetry;

pub use constraints::{GraspRegion, ProgramLanguage, SemanticConstraint, SkillProgram};
pub use goal::{GoalMiss, GoalRelation, GoalTolerance, SubtaskGoal};
pub use grounded::{EntityTrack, GroundedDemo};
pub use hash::ContentHash;
pub use keypoints::{Interaction, KeypointFrame, TimedPose, Waypoint};
pub use model_symmetry::{common_symmetry, model_symmetry};
pub use object::{MAX_MESH_VERTICES, ObjectMesh, ObjectProperties};
pub use packed::PackedF64;
pub use plan::{Plan, Relation, RelationKind, TaskObject};
pub use report::{RunOutcome, RunReport, SubtaskReport};
pub use segment::{Phase, Segment};
pub use skill::{Skill, SkillContent, SkillStatus, ValidationSummary};
pub use symmetry::{Symmetry, canonical_pose, z_turns};
