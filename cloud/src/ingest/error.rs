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
    #[error("{path}: file is corrupt or truncated MCAP after {messages} messages: {reason}")]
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
    /// One message does not decode, lacks a field its type needs, or does not fit its frame.
    /// `index` is the frame being assembled, `log_time_ns` the stamp that places the message.
    #[error("{path}: channel {topic}, frame {index} (t = {log_time_ns} ns): {reason}")]
    Message {
        path: PathBuf,
        topic: String,
        index: u64,
        log_time_ns: u64,
        reason: String,
    },
    /// The recording's `fmimic` metadata record is missing or malformed.
    #[error("{path}: file metadata: {reason}")]
    Metadata { path: PathBuf, reason: String },
    #[error("{path}: file has more than {limit} messages; refusing to read on")]
    TooManyMessages { path: PathBuf, limit: u64 },
    /// The recording ended without one frame: no message on the depth channel.
    #[error(
        "{path}: no frames: channel {topic} (depth) has no messages; the file's topics: [{}]",
        topics.join(", ")
    )]
    NoFrames {
        path: PathBuf,
        topic: String,
        topics: Vec<String>,
    },
    /// A channel map file that cannot be used.
    #[error("{path}: channel map: {reason}")]
    ChannelMap { path: PathBuf, reason: String },
}
