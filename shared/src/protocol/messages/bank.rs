//! Messages of the knowledge bank: records on `<p>/bank/skills/…` and `<p>/bank/plans/…`,
//! retrieval on `<p>/bank/query`, lifecycle events on `<p>/bank/events`.

use serde::{Deserialize, Serialize};

use crate::model::{ContentHash, ObjectProperties, Phase, Plan, RunReport, Skill};
use crate::protocol::codec::Message;
use crate::validate::{self as v, Validate, ValidationError};

impl Message for Skill {
    const NAME: &'static str = "Skill";
}
impl Message for Plan {
    const NAME: &'static str = "Plan";
}
impl Message for RunReport {
    const NAME: &'static str = "RunReport";
}

/// The paper's three-step retrieval: text similarity top N_t → semantic filter N_Φ →
/// object-shape similarity against the given objects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RetrievalRequest {
    pub schema_version: u32,
    pub request_id: u64,
    pub task_text: String,
    pub subtask_text: String,
    pub phase: Option<Phase>,
    pub master: Option<ObjectProperties>,
    pub slave: Option<ObjectProperties>,
    /// N_t: candidates kept by text similarity.
    pub top_text: u32,
    /// N_Φ: candidates kept by the semantic filter.
    pub top_semantic: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RankedSkill {
    pub skill_id: String,
    pub version: u32,
    pub content_hash: ContentHash,
    pub text_score: f64,
    pub shape_score: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RetrievalResponse {
    pub schema_version: u32,
    pub request_id: u64,
    /// Best first.
    pub ranked: Vec<RankedSkill>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BankEventKind {
    Published,
    Retired,
}

/// A change in what the fleet may run. `seq` increases by one per event, so an edge can tell
/// what it missed and resync.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BankEvent {
    pub schema_version: u32,
    pub seq: u64,
    pub kind: BankEventKind,
    pub skill_id: String,
    pub version: u32,
    pub content_hash: ContentHash,
    pub unix_ms: u64,
}

impl Validate for RetrievalRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("RetrievalRequest", self.schema_version)?;
        v::text("task_text", &self.task_text, v::MAX_TEXT_BYTES)?;
        v::text("subtask_text", &self.subtask_text, v::MAX_TEXT_BYTES)?;
        if let Some(m) = &self.master {
            m.validate().map_err(|e| v::prefix("master", e))?;
        }
        if let Some(s) = &self.slave {
            s.validate().map_err(|e| v::prefix("slave", e))?;
        }
        v::in_range("top_text", f64::from(self.top_text), 1.0, 1000.0)?;
        v::in_range(
            "top_semantic",
            f64::from(self.top_semantic),
            1.0,
            f64::from(self.top_text),
        )
    }
}

impl Validate for RankedSkill {
    fn validate(&self) -> Result<(), ValidationError> {
        v::name("skill_id", &self.skill_id)?;
        self.content_hash.validate()?;
        v::finite("text_score", self.text_score)?;
        v::finite("shape_score", self.shape_score)
    }
}

impl Validate for RetrievalResponse {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("RetrievalResponse", self.schema_version)?;
        v::each("ranked", &self.ranked, 1000)
    }
}

impl Validate for BankEvent {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("BankEvent", self.schema_version)?;
        v::name("skill_id", &self.skill_id)?;
        self.content_hash.validate()
    }
}

impl Message for RetrievalRequest {
    const NAME: &'static str = "RetrievalRequest";
}
impl Message for RetrievalResponse {
    const NAME: &'static str = "RetrievalResponse";
}
impl Message for BankEvent {
    const NAME: &'static str = "BankEvent";
}
