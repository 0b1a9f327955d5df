//! The reasoner: one trait for every place the paper asks a VLM (DESIGN.md "Reasoner"). Each
//! call takes what the paper's prompt would carry, as values, and answers with validated
//! values. Backends live where their dependencies do (the offline reasoner in the cloud
//! crate). So far: task recognition; the learner's calls join as they are built.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::model::TaskObject;

/// An object detected on a keyframe: its label and its 3-D axis-aligned bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    pub label: String,
    /// Bounds of the object's observed points; in the world frame (z up) when
    /// `TaskRecognitionRequest::world_frame`, else in the camera frame.
    pub min: [f64; 3],
    pub max: [f64; 3],
    pub points: usize,
}

/// Task recognition (paper: keyframes 𝒦 + detections → T_t, T_o).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskRecognitionRequest {
    /// Frame indices of the keyframes (every 3 s, at least 5).
    pub keyframes: Vec<u64>,
    /// Detections on the first keyframe.
    pub detections: Vec<Detection>,
    /// Whether the detections' bounds are in a z-up world frame.
    pub world_frame: bool,
    /// The instruction when the user or the recording gives it.
    pub task_hint: Option<String>,
}

/// T_t and T_o with their relations ("pie: (in plate)").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskRecognition {
    pub task_text: String,
    pub objects: Vec<TaskObject>,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum ReasonerError {
    /// The backend cannot answer without this input (the offline reasoner needs the task text).
    #[error("{call}: missing input: {what}")]
    MissingInput {
        call: &'static str,
        what: &'static str,
    },
    /// An answer that does not satisfy the call's schema.
    #[error("{call}: invalid answer: {reason}")]
    InvalidAnswer { call: &'static str, reason: String },
}

/// Every VLM call of the method.
pub trait Reasoner {
    /// T_t and T_o from keyframes and detections.
    fn recognize_task(
        &self,
        request: &TaskRecognitionRequest,
    ) -> Result<TaskRecognition, ReasonerError>;
}
