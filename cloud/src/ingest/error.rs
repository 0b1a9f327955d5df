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
    #[error("{path}: more than {limit} messages; refusing to read on")]
    TooManyMessages { path: PathBuf, limit: u64 },
}
