//! What can go wrong in an edge agent.

use thiserror::Error;

use crate::robot::RobotError;

#[derive(Debug, Error)]
pub enum AgentError {
    #[error("edge cache {path}: {reason}")]
    Cache { path: String, reason: String },
    #[error("edge cache record {what}: {reason}")]
    CorruptCache { what: String, reason: String },
    #[error("zenoh: {what}: {reason}")]
    Zenoh { what: String, reason: String },
    #[error("invalid key segment: {0}")]
    Key(#[from] fmimic_shared::validate::ValidationError),
    #[error("robot: {0}")]
    Robot(#[from] RobotError),
    #[error("the cloud did not answer {what} within {timeout_ms} ms")]
    CloudTimeout { what: String, timeout_ms: u64 },
    #[error("the cloud refused {what}: {reason}")]
    CloudRefused { what: String, reason: String },
    #[error("skill {skill_id}@{version} arrived with content {got}, the event said {expected}")]
    HashMismatch {
        skill_id: String,
        version: u32,
        expected: String,
        got: String,
    },
    #[error("starting thread {name}: {reason}")]
    Thread { name: String, reason: String },
}

impl From<rusqlite::Error> for AgentError {
    fn from(e: rusqlite::Error) -> Self {
        AgentError::Cache {
            path: String::new(),
            reason: e.to_string(),
        }
    }
}

pub(crate) fn zenoh_err(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> AgentError {
    let what = what.into();
    move |e| AgentError::Zenoh {
        what,
        reason: e.to_string(),
    }
}
