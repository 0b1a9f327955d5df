//! What can go wrong running the cloud service.

use thiserror::Error;

use crate::bank::BankError;

#[derive(Debug, Error)]
pub enum ServiceError {
    #[error("zenoh: {what}: {reason}")]
    Zenoh { what: String, reason: String },
    #[error("bank: {0}")]
    Bank(#[from] BankError),
    #[error("invalid key segment: {0}")]
    Key(#[from] fmimic_shared::validate::ValidationError),
    #[error("starting thread {name}: {reason}")]
    Thread { name: String, reason: String },
}

pub(crate) fn zenoh_err(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> ServiceError {
    let what = what.into();
    move |e| ServiceError::Zenoh {
        what,
        reason: e.to_string(),
    }
}
