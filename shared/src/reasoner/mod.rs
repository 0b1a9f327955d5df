//! The reasoner: one trait for every place the paper asks a VLM (DESIGN.md "Reasoner"). Each
//! call takes what the paper's prompt would carry, as values (and, where the paper shows the
//! VLM an image, the rendered PNG), and answers with values that the caller checks before use.
//! Backends live where their dependencies do: the offline reasoner and the OpenAI-compatible
//! client in the cloud crate.
//!
//! | call | paper section |
//! |---|---|
//! | [`Reasoner::recognize_task`] | Task recognition |
//! | [`Reasoner::recognize_subtasks`] | Subtask recognition |
//! | [`Reasoner::group_grasps`] | Learning with hierarchical constraint representations (I) |
//! | [`Reasoner::manipulation_constraint`] | Learning with hierarchical constraint representations (II) |
//! | [`Reasoner::plan`] | High-level planning |
//! | [`Reasoner::filter_semantic`] | Skill knowledge retrieval (II) |
//! | [`Reasoner::compare`] | Iterative comparison |
//! | [`Reasoner::correct`] | Fine-grained action correction |

mod failure_correction;
mod grasp_grouping;
mod iterative_comparison;
mod manipulation_constraint;
mod planning;
mod semantic_filter;
mod subtask_recognition;
mod task_recognition;

use thiserror::Error;

pub use failure_correction::{Correction, CorrectionAction, CorrectionRequest};
pub use grasp_grouping::{GraspGroup, GraspGrouping, GraspGroupingRequest};
pub use iterative_comparison::{ComparisonAnswer, ComparisonRequest};
pub use manipulation_constraint::{ManipulationConstraint, ManipulationConstraintRequest};
pub use planning::{PlanAnswer, PlanningRequest};
pub use semantic_filter::{SemanticFilter, SemanticFilterRequest, SkillCandidate};
pub use subtask_recognition::{
    ContactSummary, SubtaskLabel, SubtaskRecognition, SubtaskRecognitionRequest,
};
pub use task_recognition::{Detection, TaskRecognition, TaskRecognitionRequest};

#[derive(Debug, Clone, PartialEq, Error)]
pub enum ReasonerError {
    /// The backend cannot answer without this input (the offline reasoner needs the task text).
    #[error("{call}: missing input: {what}")]
    MissingInput {
        call: &'static str,
        what: &'static str,
    },
    /// The backend found no answer it stands behind (e.g. no trajectory family fits).
    #[error("{call}: no answer: {reason}")]
    NoAnswer { call: &'static str, reason: String },
    /// An answer that does not satisfy the call's schema.
    #[error("{call}: invalid answer: {reason}")]
    InvalidAnswer { call: &'static str, reason: String },
    /// The backend could not be reached or answered with an error, after its retries.
    #[error("{call}: backend unavailable: {reason}")]
    Unavailable { call: &'static str, reason: String },
}

/// Every VLM call of the method. Implementations must be `Send + Sync` so that a service can
/// share one backend between its jobs.
pub trait Reasoner: Send + Sync {
    /// A short name for logs and caches (`offline`, `openai:gpt-4o`).
    fn name(&self) -> String;

    /// T_t and T_o from keyframes and detections.
    fn recognize_task(
        &self,
        request: &TaskRecognitionRequest,
    ) -> Result<TaskRecognition, ReasonerError>;

    /// Text, phase, master and slave of every segment.
    fn recognize_subtasks(
        &self,
        request: &SubtaskRecognitionRequest,
    ) -> Result<SubtaskRecognition, ReasonerError>;

    /// Φ_s for grasping: the grasp keypoint frames grouped by object part.
    fn group_grasps(&self, request: &GraspGroupingRequest) -> Result<GraspGrouping, ReasonerError>;

    /// Φ_s and Φ_g (a skill program) for a manipulation.
    fn manipulation_constraint(
        &self,
        request: &ManipulationConstraintRequest,
    ) -> Result<ManipulationConstraint, ReasonerError>;

    /// The steps T_τi and task objects T_o for an instruction in a scene.
    fn plan(&self, request: &PlanningRequest) -> Result<PlanAnswer, ReasonerError>;

    /// The N_Φ candidates whose semantic constraints fit the subtask.
    fn filter_semantic(
        &self,
        request: &SemanticFilterRequest,
    ) -> Result<SemanticFilter, ReasonerError>;

    /// One iteration of adapting a retrieved skill to the perceived objects.
    fn compare(&self, request: &ComparisonRequest) -> Result<ComparisonAnswer, ReasonerError>;

    /// A corrective action for a failed step.
    fn correct(&self, request: &CorrectionRequest) -> Result<Correction, ReasonerError>;
}
