//! Errors of the OpenAI-compatible backend. Each becomes a [`ReasonerError`] at the trait
//! boundary: bad answers → `InvalidAnswer`, an unreachable or refusing server → `Unavailable`.

use std::path::PathBuf;

use fmimic_shared::reasoner::ReasonerError;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum OpenAiError {
    /// A config value out of its allowed range or form.
    #[error("reasoner config: {field}: {reason}")]
    Config { field: &'static str, reason: String },
    /// The config names an API key variable that the environment does not set.
    #[error("reasoner config: environment variable {var} (api_key_env) is not set")]
    MissingApiKey { var: String },
    /// The cache directory could not be created.
    #[error("reasoner cache {}: {source}", dir.display())]
    CacheDir {
        dir: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The server refused the request (a 4xx other than 408 / 429): not retried.
    #[error("{call}: HTTP {status} from {url}: {message}")]
    Refused {
        call: &'static str,
        url: String,
        status: u16,
        message: String,
    },
    /// 429 / 5xx / timeouts / connection failures, every retry used.
    #[error("{call}: no answer from {url} after {attempts} attempts: {last}")]
    Unreachable {
        call: &'static str,
        url: String,
        attempts: u32,
        last: String,
    },
    /// Every answer the model gave failed parsing or validation.
    #[error("{call}: invalid answer after {attempts} attempts: {field}: {reason}")]
    InvalidAnswer {
        call: &'static str,
        field: String,
        reason: String,
        attempts: u32,
    },
}

impl OpenAiError {
    /// The trait-level error for a failed call (the call's name is not repeated in `reason`).
    pub fn into_reasoner_error(self, call: &'static str) -> ReasonerError {
        match self {
            OpenAiError::InvalidAnswer {
                field,
                reason,
                attempts,
                ..
            } => ReasonerError::InvalidAnswer {
                call,
                reason: format!("{field}: {reason} (after {attempts} attempts)"),
            },
            OpenAiError::Refused {
                url,
                status,
                message,
                ..
            } => ReasonerError::Unavailable {
                call,
                reason: format!("HTTP {status} from {url}: {message}"),
            },
            OpenAiError::Unreachable {
                url,
                attempts,
                last,
                ..
            } => ReasonerError::Unavailable {
                call,
                reason: format!("no answer from {url} after {attempts} attempts: {last}"),
            },
            other => ReasonerError::Unavailable {
                call,
                reason: other.to_string(),
            },
        }
    }
}
