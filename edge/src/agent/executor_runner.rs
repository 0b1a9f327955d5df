//! The edge's full run path as a [`TaskRunner`]: the executor (three-step retrieval, grasp and
//! trajectory candidates, feasibility, monitoring, up to 2 corrections) on the skills of the
//! agent's cache. The sim's success predicate, where the robot is a sim bridge, decides the
//! report's outcome in place of the executor's own monitoring.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

use fmimic_shared::model::{Plan, RunOutcome, RunReport};
use fmimic_shared::reasoner::Reasoner;
use fmimic_shared::text::TextEmbedder;
use fmimic_shared::validate::SCHEMA_VERSION;

use super::{SkillCache, TaskRunner};
use crate::executor::{
    ExecutorError, ExecutorParams, RunInputs, SkillRecord, SkillSource, run_task,
};
use crate::robot::{Robot, perceived_properties};

impl SkillSource for SkillCache {
    fn skills(&self) -> Result<Vec<SkillRecord>, ExecutorError> {
        let skills = self.published_skills().map_err(|e| ExecutorError::Source {
            reason: e.to_string(),
        })?;
        Ok(skills
            .into_iter()
            .map(|s| SkillRecord {
                skill_id: s.skill_id,
                version: s.version,
                status: s.status,
                content: s.content,
            })
            .collect())
    }

    fn plans(&self) -> Result<Vec<Plan>, ExecutorError> {
        SkillCache::plans(self).map_err(|e| ExecutorError::Source {
            reason: e.to_string(),
        })
    }
}

/// Runs tasks with the executor.
pub struct ExecutorRunner {
    pub params: ExecutorParams,
    pub reasoner: Box<dyn Reasoner>,
    /// Ask the bridge's success predicate at the end (a sim robot only) and record it in the
    /// report's `sim_success`, beside the executor's own outcome.
    pub query_success: bool,
    /// The text encoder of retrieval step I (BM25 when None).
    pub embedder: Option<Box<dyn TextEmbedder>>,
    /// Where each run's MCAP log is written, as `<content hash>.mcap` (kept in memory only,
    /// and dropped, when None).
    pub log_dir: Option<PathBuf>,
    runs: AtomicU64,
}

impl std::fmt::Debug for ExecutorRunner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExecutorRunner")
            .field("reasoner", &self.reasoner.name())
            .field("query_success", &self.query_success)
            .finish_non_exhaustive()
    }
}

impl ExecutorRunner {
    pub fn new(params: ExecutorParams, reasoner: Box<dyn Reasoner>, query_success: bool) -> Self {
        Self {
            params,
            reasoner,
            query_success,
            embedder: None,
            log_dir: None,
            runs: AtomicU64::new(0),
        }
    }

    /// Retrieval step I with this text encoder instead of BM25.
    pub fn with_embedder(mut self, embedder: Box<dyn TextEmbedder>) -> Self {
        self.embedder = Some(embedder);
        self
    }

    /// Keep each run's MCAP log in `dir`.
    pub fn with_log_dir(mut self, dir: PathBuf) -> Self {
        self.log_dir = Some(dir);
        self
    }

    /// Writes a run's log; a failure to write is logged, not fatal (the report still goes out,
    /// its `log` hash then names a file this edge does not hold).
    fn keep_log(&self, report: &RunReport, log_mcap: &[u8]) {
        let (Some(dir), Some(hash)) = (&self.log_dir, &report.log) else {
            return;
        };
        let path = dir.join(format!("{hash}.mcap"));
        if let Err(e) = std::fs::create_dir_all(dir).and_then(|()| std::fs::write(&path, log_mcap))
        {
            log::warn!(
                "run {}: writing its log {}: {e}",
                report.run_id,
                path.display()
            );
        }
    }
}

fn now_unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

impl TaskRunner for ExecutorRunner {
    fn run(&self, instruction: &str, cache: &SkillCache, robot: &mut dyn Robot) -> RunReport {
        let started_unix_ms = now_unix_ms();
        let n = self.runs.fetch_add(1, Ordering::Relaxed);
        let run_id = format!("{}-{started_unix_ms}-{n}", robot.name());
        let params = ExecutorParams {
            seed: self.params.seed.wrapping_add(n),
            ..self.params
        };
        let robot_name = robot.name().to_owned();
        let failure = |reason: String| RunReport {
            schema_version: SCHEMA_VERSION,
            run_id: run_id.clone(),
            robot: robot_name.clone(),
            task_text: instruction.chars().take(500).collect(),
            started_unix_ms,
            duration_s: 0.0,
            outcome: RunOutcome::Failure {
                reason: reason.chars().take(2000).collect(),
            },
            subtasks: Vec::new(),
            step_timings_s: BTreeMap::new(),
            log: None,
            sim_success: None,
        };
        // P_o of the objects present, from perception (none from a bridge that predates it).
        let perceived = match perceived_properties(robot) {
            Ok(p) => p,
            Err(e) => return failure(format!("perceiving the objects: {e}")),
        };
        let inputs = RunInputs {
            instruction,
            source: cache,
            reasoner: self.reasoner.as_ref(),
            embedder: self.embedder.as_deref(),
            perceived_properties: &perceived,
            run_id: &run_id,
        };
        let mut report = match run_task(robot, inputs, &params) {
            Ok(result) => {
                self.keep_log(&result.report, &result.log_mcap);
                result.report
            }
            Err(e) => failure(e.to_string()),
        };
        // The sim's predicate goes beside the executor's own outcome, never in its place: the
        // report says what the robot saw, and an evaluation compares the two.
        if self.query_success {
            match robot.query_success() {
                Ok(truth) => report.sim_success = Some(truth),
                Err(e) => log::warn!("run {}: asking the success predicate: {e}", report.run_id),
            }
        }
        report
    }
}
