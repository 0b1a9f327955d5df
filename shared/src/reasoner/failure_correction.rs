//! Fine-grained action correction (paper "Fine-grained action correction"): when monitoring
//! the object poses shows a failed step, the object and end-effector poses go to the reasoner,
//! which answers a corrective action.

use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};

use crate::model::{Phase, pose};
use crate::validate::{self as v, Validate, ValidationError};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CorrectionRequest {
    pub subtask_text: String,
    pub phase: Phase,
    /// 1-based; the paper allows 2 corrections.
    pub attempt: u32,
    /// Where the step should have left the master object, and where it is.
    #[serde(with = "pose")]
    pub expected_object_in_world: Isometry3<f64>,
    #[serde(with = "pose")]
    pub observed_object_in_world: Isometry3<f64>,
    #[serde(with = "pose")]
    pub gripper_in_world: Isometry3<f64>,
    /// Whether the gripper holds something (fingers stopped before closing).
    pub holding: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum CorrectionAction {
    /// Open, back off, grasp again from the object's observed pose.
    Regrasp,
    /// Back off along the approach and run the motion again.
    Reapproach,
    /// Run the motion again shifted by this world-frame offset.
    Offset { offset_m: [f64; 3] },
    /// Nothing sensible to do: stop and report.
    Abort,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Correction {
    pub action: CorrectionAction,
    pub reason: String,
}

impl Validate for Correction {
    fn validate(&self) -> Result<(), ValidationError> {
        if let CorrectionAction::Offset { offset_m } = &self.action {
            v::finite_all("action.offset_m", offset_m)?;
            let n = Vector3::from(*offset_m).norm();
            v::in_range("action.offset_m", n, 0.0, 0.5)?;
        }
        v::text("reason", &self.reason, v::MAX_TEXT_BYTES)
    }
}
