//! What can go wrong with the knowledge bank.

use std::path::PathBuf;

use fmimic_shared::model::{ContentHash, SkillStatus};
use fmimic_shared::text::TextError;
use fmimic_shared::validate::ValidationError;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum BankError {
    #[error("bank database: {0}")]
    Sqlite(#[from] rusqlite::Error),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("bank schema version {found} is newer than this build's {supported}: upgrade fmimic")]
    NewerSchema { found: u32, supported: u32 },
    #[error("invalid {what}: {source}")]
    Invalid {
        what: String,
        source: ValidationError,
    },
    #[error("{what}: {value} does not fit the bank's 64-bit signed integers")]
    OutOfRange { what: &'static str, value: u64 },
    #[error("skill {skill_id} references mesh {hash}, which is neither given nor stored")]
    MissingMesh { skill_id: String, hash: ContentHash },
    #[error("no skill {skill_id}{}", version_suffix(.version))]
    UnknownSkill {
        skill_id: String,
        version: Option<u32>,
    },
    #[error("no mesh {hash}")]
    UnknownMesh { hash: ContentHash },
    #[error("no plan {plan_id}")]
    UnknownPlan { plan_id: String },
    #[error("plan {plan_id} is stored with other content ({stored}); plans are immutable")]
    PlanConflict { plan_id: String, stored: String },
    #[error(
        "skill {skill_id} version {version} is stored with content {stored}, not {given}; \
         versions are immutable"
    )]
    VersionConflict {
        skill_id: String,
        version: u32,
        stored: String,
        given: ContentHash,
    },
    #[error("skill {skill_id} version {version}: {from:?} → {to:?} is not an allowed transition")]
    Transition {
        skill_id: String,
        version: u32,
        from: SkillStatus,
        to: SkillStatus,
    },
    #[error(
        "skill {skill_id} version {version}: a validation summary is {}",
        summary_rule(.required)
    )]
    ValidationSummary {
        skill_id: String,
        version: u32,
        required: bool,
    },
    #[error("corrupt bank record {what}: {reason}")]
    Corrupt { what: String, reason: String },
    #[error("encoding {what}: {reason}")]
    Encode { what: String, reason: String },
    #[error("bundle {path}, line {line}: {reason}")]
    Bundle {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("text embedding: {0}")]
    Text(#[from] TextError),
}

fn version_suffix(version: &Option<u32>) -> String {
    version.map(|v| format!(" version {v}")).unwrap_or_default()
}

fn summary_rule(required: &bool) -> &'static str {
    if *required {
        "required to become validated"
    } else {
        "only given when becoming validated"
    }
}
