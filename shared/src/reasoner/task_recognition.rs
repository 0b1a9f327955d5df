//! Task recognition (paper "Task recognition", eq. for T_t, T_o): keyframes 𝒦 and their
//! detections T_d in, the task instruction T_t and task objects T_o with relations out.

use serde::{Deserialize, Serialize};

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
