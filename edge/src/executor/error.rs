//! Errors of the executor (the paper's run path), one variant per thing that can be wrong.

use thiserror::Error;

use fmimic_shared::reasoner::ReasonerError;
use fmimic_shared::text::TextError;

use crate::adapter::AdaptError;
use crate::robot::RobotError;

#[derive(Debug, Error)]
pub enum ExecutorError {
    /// The skill source (a file, the edge's cache) could not be read.
    #[error("skill source: {reason}")]
    Source { reason: String },
    #[error("the instruction is empty")]
    EmptyInstruction,
    /// The robot perceives an object at a pose with NaN or infinite values.
    #[error("perceived object {name}: pose is not finite ({pose})")]
    BadPerceivedPose { name: String, pose: String },
    /// An object of the task is no longer among the perceived ones.
    #[error("perceived scene: {object} is no longer perceived")]
    ObjectLost { object: String },
    #[error("the robot perceives no objects")]
    EmptyScene,
    #[error("high-level planning: {source}")]
    Planning {
        #[source]
        source: ReasonerError,
    },
    #[error("high-level planning: the reasoner's plan is invalid: {reason}")]
    InvalidPlan { reason: String },
    #[error("retrieval for {subtask:?}: text similarity: {source}")]
    TextSimilarity {
        subtask: String,
        #[source]
        source: TextError,
    },
    #[error("retrieval for {subtask:?}: semantic filter: {source}")]
    SemanticFilter {
        subtask: String,
        #[source]
        source: ReasonerError,
    },
    #[error("retrieval for {subtask:?}: the semantic filter's answer is invalid: {reason}")]
    InvalidSemanticFilter { subtask: String, reason: String },
    /// No usable skill: the source is empty, or no skill's objects are in the scene.
    #[error("retrieval for {subtask:?}: no skill fits ({reason})")]
    NoSkill { subtask: String, reason: String },
    #[error("subtask {subtask:?}: adaptation: {source}")]
    Adapt {
        subtask: String,
        #[source]
        source: AdaptError,
    },
    /// The adapter's plan of the skills so far is not a prefix of its plan with one more skill.
    #[error("subtask {subtask:?}: the adapter's plans are not incremental")]
    NotIncremental { subtask: String },
    /// Every candidate trajectory leaves the workspace, exceeds the limits or collides.
    #[error("subtask {subtask:?}: no feasible candidate of {candidates} (best: {best})")]
    NoFeasibleCandidate {
        subtask: String,
        candidates: usize,
        best: String,
    },
    #[error("subtask {subtask:?}: robot: {source}")]
    Robot {
        subtask: String,
        #[source]
        source: RobotError,
    },
    #[error("subtask {subtask:?}: failure correction: {source}")]
    Correction {
        subtask: String,
        #[source]
        source: ReasonerError,
    },
    /// The monitor saw a failure the allowed corrections did not fix.
    #[error("subtask {subtask:?}: {what}")]
    CorrectionsExhausted { subtask: String, what: String },
    #[error("subtask {subtask:?}: the reasoner aborted: {reason}")]
    Aborted { subtask: String, reason: String },
    #[error("run log: {reason}")]
    Log { reason: String },
    #[error("parameter {name} = {value}: {reason}")]
    BadParameter {
        name: &'static str,
        value: String,
        reason: &'static str,
    },
}
