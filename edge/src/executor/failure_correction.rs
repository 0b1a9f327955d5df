//! Fine-grained action correction (paper "Fine-grained action correction"): a failure seen in
//! the object poses goes, with the object and gripper poses, to the reasoner, which answers a
//! corrective action; the executor turns it into what to run next. At most
//! [`super::ExecutorParams::max_corrections`] (the paper's 2) per subtask.

use nalgebra::{Isometry3, Translation3, Vector3};
use serde::Serialize;

use fmimic_shared::model::{Phase, pose};
use fmimic_shared::reasoner::{Correction, CorrectionAction, CorrectionRequest, Reasoner};

use super::ExecutorError;
use crate::adapter::{AdaptParams, RobotStep};

/// A failure the monitor saw.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Failure {
    pub subtask: String,
    pub phase: Phase,
    /// What was wrong, in words (for the report).
    pub what: String,
    #[serde(with = "pose")]
    pub expected_world_from_object: Isometry3<f64>,
    #[serde(with = "pose")]
    pub observed_world_from_object: Isometry3<f64>,
    #[serde(with = "pose")]
    pub world_from_gripper: Isometry3<f64>,
    /// Whether the fingers hold something.
    pub holding: bool,
    /// Whether the held object still moves with the gripper.
    pub object_follows: bool,
}

/// What the executor does next.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Recovery {
    /// Back off, then grasp again with the next candidate at the object's observed pose, and
    /// run the subtasks after the grasp again.
    Regrasp,
    /// Run the subtask again from its start, shifted by this world-frame offset (zero for a
    /// plain re-approach).
    Retry {
        offset_m: [f64; 3],
    },
    Abort {
        reason: String,
    },
}

/// Asks the reasoner for a correction of `failure` (attempt is 1-based) and maps its answer.
/// An object that no longer follows the gripper cannot be re-approached or shifted: it is
/// grasped again whatever the reasoner answers, unless it aborts.
pub fn correct(
    reasoner: &dyn Reasoner,
    failure: &Failure,
    attempt: u32,
) -> Result<(Correction, Recovery), ExecutorError> {
    let request = CorrectionRequest {
        subtask_text: failure.subtask.clone(),
        phase: failure.phase,
        attempt,
        expected_object_in_world: failure.expected_world_from_object,
        observed_object_in_world: failure.observed_world_from_object,
        gripper_in_world: failure.world_from_gripper,
        holding: failure.holding && failure.object_follows,
    };
    let correction = reasoner
        .correct(&request)
        .map_err(|source| ExecutorError::Correction {
            subtask: failure.subtask.clone(),
            source,
        })?;
    fmimic_shared::validate::Validate::validate(&correction).map_err(|e| {
        ExecutorError::Correction {
            subtask: failure.subtask.clone(),
            source: fmimic_shared::reasoner::ReasonerError::InvalidAnswer {
                call: "failure_correction",
                reason: e.to_string(),
            },
        }
    })?;
    let lost = !(failure.holding && failure.object_follows);
    let recovery = match &correction.action {
        CorrectionAction::Abort => Recovery::Abort {
            reason: correction.reason.clone(),
        },
        CorrectionAction::Regrasp => Recovery::Regrasp,
        _ if lost => Recovery::Regrasp,
        CorrectionAction::Reapproach => Recovery::Retry { offset_m: [0.0; 3] },
        CorrectionAction::Offset { offset_m } => Recovery::Retry {
            offset_m: *offset_m,
        },
    };
    Ok((correction, recovery))
}

/// Open the fingers and back off upward by the lift height from `world_from_gripper`.
pub fn back_off(world_from_gripper: &Isometry3<f64>, params: &AdaptParams) -> Vec<RobotStep> {
    vec![
        RobotStep::SetGripper {
            width_m: params.open_width_m,
            max_force_n: params.grasp_force_n,
        },
        RobotStep::MoveTo {
            world_from_gripper: Translation3::from(Vector3::new(0.0, 0.0, params.lift_m))
                * world_from_gripper,
            label: "back off".into(),
        },
    ]
}
