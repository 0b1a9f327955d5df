//! Errors of demo ingest: each names the file, and the channel / message where it applies.

use std::path::PathBuf;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum IngestError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The MCAP container itself is malformed (bad magic, truncated record, bad CRC, a record
    /// longer than the limit, a message on an undeclared channel…).
    #[error("{path}: corrupt or truncated MCAP after {messages} messages: {reason}")]
    Mcap {
        path: PathBuf,
        messages: u64,
        reason: String,
    },
    /// A channel's schema cannot be used (unparsable descriptor, missing message type…).
    #[error("{path}: channel {topic}: schema {schema}: {reason}")]
    Schema {
        path: PathBuf,
        topic: String,
        schema: String,
        reason: String,
    },
    /// One message does not decode, or lacks a field its type needs.
    #[error("{path}: channel {topic}, message {index} (t = {log_time_ns} ns): {reason}")]
    Message {
        path: PathBuf,
        topic: String,
        index: u64,
        log_time_ns: u64,
        reason: String,
    },
    /// The recording's `fmimic` metadata record is missing or malformed.
    #[error("{path}: metadata: {reason}")]
    Metadata { path: PathBuf, reason: String },
    #[error("{path}: more than {limit} messages; refusing to read on")]
    TooManyMessages { path: PathBuf, limit: u64 },
}
