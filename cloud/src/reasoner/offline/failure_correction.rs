//! Offline failure correction, from the observed error of the step (paper "Fine-grained action
//! correction"): a grasp that holds nothing is grasped again; a manipulation that left the
//! object off its goal is run again shifted by the observed error when the error is small
//! enough to be a perception offset (under 5 cm), else approached again from the start; after
//! the paper's 2 corrections, stop.

use fmimic_shared::model::Phase;
use fmimic_shared::reasoner::{Correction, CorrectionAction, CorrectionRequest};

/// Corrections after which the step is given up (paper: 2).
pub const MAX_CORRECTIONS: u32 = 2;
/// Errors under this are offsets to correct; over it the motion went wrong (metres).
const OFFSET_LIMIT_M: f64 = 0.05;

pub(super) fn correct(request: &CorrectionRequest) -> Correction {
    if request.attempt > MAX_CORRECTIONS {
        return Correction {
            action: CorrectionAction::Abort,
            reason: format!("{MAX_CORRECTIONS} corrections did not succeed"),
        };
    }
    let error = request.expected_object_in_world.translation.vector
        - request.observed_object_in_world.translation.vector;
    let (action, reason) = match request.phase {
        Phase::Grasp if !request.holding => (
            CorrectionAction::Regrasp,
            "the gripper closed on nothing: grasp again at the observed object pose".to_owned(),
        ),
        Phase::Grasp => (
            CorrectionAction::Reapproach,
            format!(
                "the object is held but {:.0} mm from where the grasp should leave it",
                error.norm() * 1e3
            ),
        ),
        Phase::Manipulation if error.norm() <= OFFSET_LIMIT_M => (
            CorrectionAction::Offset {
                offset_m: [error.x, error.y, error.z],
            },
            format!(
                "the object ended {:.1} mm off its goal: run the motion again shifted by the error",
                error.norm() * 1e3
            ),
        ),
        Phase::Manipulation => (
            CorrectionAction::Reapproach,
            format!(
                "the object ended {:.0} mm off its goal: approach again",
                error.norm() * 1e3
            ),
        ),
    };
    Correction { action, reason }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Isometry3;

    fn request(phase: Phase, holding: bool, off: f64, attempt: u32) -> CorrectionRequest {
        CorrectionRequest {
            subtask_text: "put the fruit on the plate".into(),
            phase,
            attempt,
            expected_object_in_world: Isometry3::translation(0.5, 0.0, 0.1),
            observed_object_in_world: Isometry3::translation(0.5 - off, 0.0, 0.1),
            gripper_in_world: Isometry3::identity(),
            holding,
        }
    }

    #[test]
    fn each_failure_gets_its_correction() {
        assert_eq!(
            correct(&request(Phase::Grasp, false, 0.0, 1)).action,
            CorrectionAction::Regrasp
        );
        let offset = correct(&request(Phase::Manipulation, true, 0.01, 1)).action;
        match offset {
            CorrectionAction::Offset { offset_m } => assert!((offset_m[0] - 0.01).abs() < 1e-12),
            other => panic!("expected an offset, got {other:?}"),
        }
        assert_eq!(
            correct(&request(Phase::Manipulation, true, 0.2, 2)).action,
            CorrectionAction::Reapproach
        );
        assert_eq!(
            correct(&request(Phase::Grasp, false, 0.0, 3)).action,
            CorrectionAction::Abort
        );
    }
}
