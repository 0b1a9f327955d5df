//! Run reports: what a robot did with a task, sent from the edge to the cloud.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::ContentHash;
use crate::validate::{self as v, Validate, ValidationError};

/// How a run (or one subtask of it) ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunOutcome {
    Success,
    Failure { reason: String },
}

/// One subtask of a run: the skill version used and the corrections it needed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubtaskReport {
    pub subtask_text: String,
    pub skill_id: String,
    pub skill_version: u32,
    pub outcome: RunOutcome,
    pub corrections: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunReport {
    pub schema_version: u32,
    pub run_id: String,
    pub robot: String,
    pub task_text: String,
    pub started_unix_ms: u64,
    pub duration_s: f64,
    pub outcome: RunOutcome,
    pub subtasks: Vec<SubtaskReport>,
    /// Wall time per step of the run path ("plan", "retrieve", "execute", …), seconds.
    pub step_timings_s: BTreeMap<String, f64>,
    /// The MCAP log of the run, when one was written.
    pub log: Option<ContentHash>,
    /// The simulated scene's own success predicate, asked after the run (evaluation ground
    /// truth beside the robot's own `outcome`, never in place of it); none on a real robot.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sim_success: Option<bool>,
}

impl Validate for RunOutcome {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            RunOutcome::Success => Ok(()),
            RunOutcome::Failure { reason } => v::text("reason", reason, v::MAX_TEXT_BYTES),
        }
    }
}

impl Validate for SubtaskReport {
    fn validate(&self) -> Result<(), ValidationError> {
        v::text("subtask_text", &self.subtask_text, v::MAX_TEXT_BYTES)?;
        v::name("skill_id", &self.skill_id)?;
        self.outcome.validate().map_err(|e| v::prefix("outcome", e))
    }
}

impl Validate for RunReport {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("RunReport", self.schema_version)?;
        v::name("run_id", &self.run_id)?;
        v::name("robot", &self.robot)?;
        v::text("task_text", &self.task_text, v::MAX_TEXT_BYTES)?;
        v::in_range("duration_s", self.duration_s, 0.0, 1e7)?;
        self.outcome
            .validate()
            .map_err(|e| v::prefix("outcome", e))?;
        v::each("subtasks", &self.subtasks, 1024)?;
        v::items("step_timings_s", self.step_timings_s.len(), 1024)?;
        for (k, t) in &self.step_timings_s {
            v::text("step_timings_s key", k, v::MAX_NAME_BYTES)?;
            v::in_range(&format!("step_timings_s.{k}"), *t, 0.0, 1e7)?;
        }
        if let Some(h) = &self.log {
            h.validate()?;
        }
        Ok(())
    }
}
