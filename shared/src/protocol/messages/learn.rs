//! Learn jobs on `<p>/learn/<job>`: a request naming demos (by path or sent in chunks), the
//! chunks, and progress replies.

use serde::{Deserialize, Serialize};

use crate::model::{ContentHash, packed};
use crate::protocol::codec::Message;
use crate::validate::{self as v, Validate, ValidationError};

/// Largest chunk of a demo sent over the bus.
pub const MAX_CHUNK_BYTES: usize = 4 * 1024 * 1024;
/// Largest demo sent in chunks.
pub const MAX_DEMO_BYTES: u64 = 8 * 1024 * 1024 * 1024;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DemoSource {
    /// A file the cloud can read.
    Path { path: String },
    /// A file sent as `chunk_count` [`LearnChunk`]s, checked against its hash on arrival.
    Chunked {
        name: String,
        total_bytes: u64,
        chunk_count: u32,
        content_hash: ContentHash,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnRequest {
    pub schema_version: u32,
    pub job_id: String,
    /// T_t when the user gives it; otherwise task recognition finds it.
    pub task_text: Option<String>,
    pub demos: Vec<DemoSource>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnChunk {
    pub schema_version: u32,
    pub job_id: String,
    pub demo_index: u32,
    pub chunk_index: u32,
    #[serde(with = "packed::bytes")]
    pub data: Vec<u8>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobState {
    Running,
    Done { skill_ids: Vec<String> },
    Failed { error: String },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnProgress {
    pub schema_version: u32,
    pub job_id: String,
    /// The paper step running ("video_parsing", "interaction_estimation", …).
    pub stage: String,
    pub fraction: f64,
    pub state: JobState,
}

impl Validate for DemoSource {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            DemoSource::Path { path } => {
                if path.is_empty() {
                    return Err(ValidationError::Invalid {
                        field: "path".into(),
                        reason: "empty path".into(),
                    });
                }
                v::text("path", path, v::MAX_TEXT_BYTES)
            }
            DemoSource::Chunked {
                name,
                total_bytes,
                chunk_count,
                content_hash,
            } => {
                v::name("name", name)?;
                content_hash.validate()?;
                if *total_bytes == 0 || *total_bytes > MAX_DEMO_BYTES {
                    return Err(ValidationError::Invalid {
                        field: "total_bytes".into(),
                        reason: format!("{total_bytes} outside 1..={MAX_DEMO_BYTES}"),
                    });
                }
                let needed = total_bytes.div_ceil(MAX_CHUNK_BYTES as u64);
                if u64::from(*chunk_count) < needed {
                    return Err(ValidationError::Invalid {
                        field: "chunk_count".into(),
                        reason: format!("{chunk_count} chunks cannot carry {total_bytes} bytes"),
                    });
                }
                Ok(())
            }
        }
    }
}

impl Validate for LearnRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("LearnRequest", self.schema_version)?;
        v::name("job_id", &self.job_id)?;
        if let Some(t) = &self.task_text {
            v::text("task_text", t, v::MAX_TEXT_BYTES)?;
        }
        if self.demos.is_empty() {
            return Err(ValidationError::Invalid {
                field: "demos".into(),
                reason: "no demo given".into(),
            });
        }
        v::each("demos", &self.demos, 64)
    }
}

impl Validate for LearnChunk {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("LearnChunk", self.schema_version)?;
        v::name("job_id", &self.job_id)?;
        if self.data.len() > MAX_CHUNK_BYTES {
            return Err(ValidationError::TooLong {
                field: "data".into(),
                len: self.data.len(),
                max: MAX_CHUNK_BYTES,
            });
        }
        Ok(())
    }
}

impl Validate for LearnProgress {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("LearnProgress", self.schema_version)?;
        v::name("job_id", &self.job_id)?;
        v::text("stage", &self.stage, v::MAX_NAME_BYTES)?;
        v::in_range("fraction", self.fraction, 0.0, 1.0)?;
        match &self.state {
            JobState::Running => Ok(()),
            JobState::Done { skill_ids } => {
                v::items("skill_ids", skill_ids.len(), 1024)?;
                skill_ids.iter().try_for_each(|s| v::name("skill_ids", s))
            }
            JobState::Failed { error } => v::text("error", error, v::MAX_TEXT_BYTES),
        }
    }
}

impl Message for LearnRequest {
    const NAME: &'static str = "LearnRequest";
}
impl Message for LearnChunk {
    const NAME: &'static str = "LearnChunk";
}
impl Message for LearnProgress {
    const NAME: &'static str = "LearnProgress";
}
