//! Messages between edges and the cloud about runs: a run request to an edge
//! (`<p>/edge/<robot>/run`) and its reply, and the cloud's acknowledgement of a delivered
//! `RunReport` (`<p>/fleet/<robot>/reports/<run>` queried with the report as payload).

use serde::{Deserialize, Serialize};

use crate::model::RunReport;
use crate::protocol::codec::Message;
use crate::protocol::messages::robot::Variant;
use crate::validate::{self as v, Validate, ValidationError};

/// A sim scene to reset before the run (a sim bridge only).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimScene {
    pub task: String,
    pub variant: Variant,
    pub seed: u64,
}

/// Run a task on a robot: the instruction T_t, and for a sim robot the scene to reset first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRequest {
    pub schema_version: u32,
    pub request_id: u64,
    pub instruction: String,
    pub sim_scene: Option<SimScene>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunResult {
    /// The run happened (successfully or not): its report, also queued for the cloud.
    Report(RunReport),
    /// The run could not start (bad request, robot unreachable, no skill for the task).
    Refused { reason: String },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunReply {
    pub schema_version: u32,
    pub request_id: u64,
    pub result: RunResult,
}

/// The cloud has stored the report `run_id` (`duplicate`: it had it already).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportAck {
    pub schema_version: u32,
    pub run_id: String,
    pub duplicate: bool,
}

impl Validate for RunRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("RunRequest", self.schema_version)?;
        v::text("instruction", &self.instruction, v::MAX_TEXT_BYTES)?;
        if self.instruction.trim().is_empty() {
            return Err(ValidationError::Invalid {
                field: "instruction".into(),
                reason: "empty instruction".into(),
            });
        }
        if let Some(s) = &self.sim_scene {
            v::name("sim_scene.task", &s.task)?;
        }
        Ok(())
    }
}

impl Validate for RunReply {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("RunReply", self.schema_version)?;
        match &self.result {
            RunResult::Report(r) => r.validate().map_err(|e| v::prefix("result.report", e)),
            RunResult::Refused { reason } => v::text("result.refused", reason, v::MAX_TEXT_BYTES),
        }
    }
}

impl Validate for ReportAck {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("ReportAck", self.schema_version)?;
        v::name("run_id", &self.run_id)
    }
}

impl Message for RunRequest {
    const NAME: &'static str = "RunRequest";
}
impl Message for RunReply {
    const NAME: &'static str = "RunReply";
}
impl Message for ReportAck {
    const NAME: &'static str = "ReportAck";
}
