//! Segments τ_i of a demo, with contact markers t_b / t_e, phase, master / slave objects and
//! the pose tracks ξ_G, ξ_O (paper: "Human-object Interaction Grounding").

use serde::{Deserialize, Serialize};

use super::TimedPose;
use crate::validate::{self as v, Validate, ValidationError};

/// Whether a segment grasps the master object or manipulates it against the slave.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Grasp,
    Manipulation,
}

/// One segment τ_i of a demo.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    pub index: u32,
    /// Subtask text from subtask recognition ("grasp the cup by the handle").
    pub text: String,
    pub phase: Phase,
    /// O_m: in the grasp phase the grasped object; in manipulation the held object.
    pub master: String,
    /// O_s: in the grasp phase the gripper/hand; in manipulation the object acted on.
    pub slave: String,
    /// t_b, t_e: contact begin and end, frame indices of the demo.
    pub begin_frame: u32,
    pub end_frame: u32,
    /// ξ_G: gripper poses in the camera frame over the segment.
    pub gripper_in_camera: Vec<TimedPose>,
    /// ξ_O of O_m and O_s in the camera frame (empty for the gripper as slave).
    pub master_in_camera: Vec<TimedPose>,
    pub slave_in_camera: Vec<TimedPose>,
    /// A tool sweep's small objects: those the held tool (O_s) pushed towards the region O_m
    /// in this hold (video parsing, "Tool sweeps"); empty for every other segment.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gathered: Vec<String>,
}

impl Validate for Segment {
    fn validate(&self) -> Result<(), ValidationError> {
        v::text("text", &self.text, v::MAX_TEXT_BYTES)?;
        v::name("master", &self.master)?;
        v::name("slave", &self.slave)?;
        if self.end_frame < self.begin_frame {
            return Err(ValidationError::Invalid {
                field: "end_frame".into(),
                reason: format!("t_e = {} before t_b = {}", self.end_frame, self.begin_frame),
            });
        }
        v::each("gripper_in_camera", &self.gripper_in_camera, v::MAX_ITEMS)?;
        v::each("master_in_camera", &self.master_in_camera, v::MAX_ITEMS)?;
        v::each("slave_in_camera", &self.slave_in_camera, v::MAX_ITEMS)?;
        v::items("gathered", self.gathered.len(), v::MAX_ITEMS)?;
        for name in &self.gathered {
            v::name("gathered", name)?;
        }
        Ok(())
    }
}
