//! Errors of skill adaptation.

use thiserror::Error;

use fmimic_shared::program::ProgramError;

#[derive(Debug, Error)]
pub enum AdaptError {
    #[error("skill {skill_id}: the scene has no {object}")]
    MissingObject { skill_id: String, object: String },
    #[error("skill {skill_id}: no grasp region")]
    NoGraspRegion { skill_id: String },
    #[error("skill {skill_id}: no program ({reason})")]
    NoProgram { skill_id: String, reason: String },
    #[error("skill {skill_id}: the {slave} is not held (no grasp before this manipulation)")]
    NotHeld { skill_id: String, slave: String },
    #[error("skill {skill_id}: program: {source}")]
    Program {
        skill_id: String,
        #[source]
        source: ProgramError,
    },
    #[error("skill {skill_id}: keypoint frame {index} missing")]
    MissingKeypoint { skill_id: String, index: u32 },
    #[error("scene object {name}: pose is not finite")]
    BadPose { name: String },
}
