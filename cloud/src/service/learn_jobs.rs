//! Learn jobs on `<p>/learn/<job>`: a query carrying a `LearnRequest` starts the job and is
//! answered with its first `LearnProgress`; a query without payload asks for its progress,
//! which is also put on the job's key at every stage. The job grounds and learns the demos
//! (through a [`Learner`]), stores the plan and each skill as a candidate version, and with
//! [`PublishPolicy::Publish`] publishes them.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use fmimic_shared::model::{Skill, SkillStatus, ValidationSummary};
use fmimic_shared::protocol::{DemoSource, JobState, LearnProgress, LearnRequest, decode, encode};
use fmimic_shared::validate::SCHEMA_VERSION;
use zenoh::Wait;
use zenoh::query::Query;

use super::bank_queryables::{refuse, reply, serve_queryable};
use super::{ServiceError, Shared, now_unix_ms};
use crate::bank::{Bank, BankError};
use crate::learner::LearnedTask;

/// Grounds and learns a task from demo files (the root command plugs in `fmimic learn`'s path).
pub trait Learner: Send + Sync {
    fn learn(&self, demos: &[PathBuf], task_text: Option<&str>) -> Result<LearnedTask, String>;
}

/// What a learn job does with the skills it stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PublishPolicy {
    /// Leave them candidates (a validation job or an operator publishes them).
    Candidate,
    /// Publish them at once, recorded as not validated.
    Publish,
}

/// The validation record of a version published without a validation job: zero episodes, so
/// nobody mistakes it for a measured success rate.
pub const UNVALIDATED_BACKEND: &str = "none (published without validation)";

/// Publishes a candidate or validated version. A candidate passes through `validated` with an
/// empty [`ValidationSummary`] whose backend says it was not validated.
pub fn publish_without_validation(
    bank: &mut Bank,
    skill_id: &str,
    version: u32,
    now_unix_ms: u64,
) -> Result<Skill, BankError> {
    let skill = bank.skill(skill_id, Some(version))?;
    if skill.status == SkillStatus::Candidate {
        let summary = ValidationSummary {
            episodes: 0,
            successes: 0,
            first_seed: 0,
            backend: UNVALIDATED_BACKEND.into(),
        };
        bank.set_status(
            skill_id,
            version,
            SkillStatus::Validated,
            Some(summary),
            now_unix_ms,
        )?;
    }
    bank.set_status(skill_id, version, SkillStatus::Published, None, now_unix_ms)
}

fn progress(job_id: &str, stage: &str, fraction: f64, state: JobState) -> LearnProgress {
    LearnProgress {
        schema_version: SCHEMA_VERSION,
        job_id: job_id.to_owned(),
        stage: stage.to_owned(),
        fraction,
        state,
    }
}

type Jobs = Arc<Mutex<BTreeMap<String, LearnProgress>>>;

fn set_progress(shared: &Shared, jobs: &Jobs, p: LearnProgress) {
    if let Ok(key) = shared.keys.learn_job(&p.job_id)
        && let Ok(bytes) = encode(&p)
        && let Err(e) = shared.session.put(key, bytes).wait()
    {
        log::warn!("publishing progress of {}: {e}", p.job_id);
    }
    log::info!(
        "learn job {}: {} {:.0}% {:?}",
        p.job_id,
        p.stage,
        p.fraction * 100.0,
        p.state
    );
    jobs.lock()
        .unwrap_or_else(|p| p.into_inner())
        .insert(p.job_id.clone(), p);
}

/// Stores what was learned; returns the skill ids in plan order.
fn store(shared: &Shared, learned: &LearnedTask) -> Result<Vec<String>, BankError> {
    let now = now_unix_ms();
    let mut bank = shared.bank();
    let mut ids = Vec::new();
    for stored in bank.insert_learned(learned, now)? {
        if shared.options.publish == PublishPolicy::Publish
            && stored.status != SkillStatus::Published
        {
            publish_without_validation(&mut bank, &stored.skill_id, stored.version, now)?;
        }
        ids.push(stored.skill_id);
    }
    Ok(ids)
}

fn run_job(shared: &Shared, jobs: &Jobs, learner: &dyn Learner, request: LearnRequest) {
    let job_id = request.job_id.clone();
    let paths: Vec<PathBuf> = request
        .demos
        .iter()
        .filter_map(|d| match d {
            DemoSource::Path { path } => Some(PathBuf::from(path)),
            DemoSource::Chunked { .. } => None,
        })
        .collect();
    set_progress(
        shared,
        jobs,
        progress(&job_id, "grounding_and_learning", 0.05, JobState::Running),
    );
    let state = match learner.learn(&paths, request.task_text.as_deref()) {
        Err(error) => JobState::Failed {
            error: truncate(error),
        },
        Ok(learned) => {
            set_progress(
                shared,
                jobs,
                progress(&job_id, "bank_insert", 0.9, JobState::Running),
            );
            match store(shared, &learned) {
                Ok(skill_ids) => JobState::Done { skill_ids },
                Err(e) => JobState::Failed {
                    error: truncate(e.to_string()),
                },
            }
        }
    };
    set_progress(shared, jobs, progress(&job_id, "done", 1.0, state));
}

fn truncate(mut s: String) -> String {
    let max = fmimic_shared::validate::MAX_TEXT_BYTES;
    if s.len() > max {
        let mut cut = max;
        while !s.is_char_boundary(cut) {
            cut -= 1;
        }
        s.truncate(cut);
    }
    s
}

pub(crate) fn spawn(shared: &Arc<Shared>) -> Result<JoinHandle<()>, ServiceError> {
    let jobs = Jobs::default();
    serve_queryable(
        shared,
        "learn",
        shared.keys.learn_all(),
        move |shared, query| serve_learn(shared, &jobs, query),
    )
}

fn serve_learn(shared: &Arc<Shared>, jobs: &Jobs, query: &Query) {
    let key = query.key_expr().as_str().to_owned();
    let Some(job_id) = shared.keys.parse_learn_job(&key) else {
        return refuse(shared, query, &format!("{key}: not a learn job key"));
    };
    let payload = query.payload().map(|p| p.to_bytes().into_owned());
    let known = jobs
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .get(&job_id)
        .cloned();
    let Some(bytes) = payload.filter(|b| !b.is_empty()) else {
        return match known {
            Some(p) => reply(query, &key, &p),
            None => refuse(shared, query, &format!("no learn job {job_id}")),
        };
    };
    let request: LearnRequest = match decode(&bytes) {
        Ok(r) => r,
        Err(e) => return refuse(shared, query, &e.to_string()),
    };
    if request.job_id != job_id {
        return refuse(
            shared,
            query,
            &format!("job {} sent on the key of job {job_id}", request.job_id),
        );
    }
    if let Some(p) = known {
        // The same job again (a retried request): its progress, not a second run.
        return reply(query, &key, &p);
    }
    if request
        .demos
        .iter()
        .any(|d| matches!(d, DemoSource::Chunked { .. }))
    {
        return refuse(
            shared,
            query,
            "demos sent in chunks are not accepted by this service: give a path",
        );
    }
    let Some(learner) = shared.options.learner.clone() else {
        return refuse(shared, query, "this cloud service runs no learner");
    };
    let first = progress(&job_id, "queued", 0.0, JobState::Running);
    jobs.lock()
        .unwrap_or_else(|p| p.into_inner())
        .insert(job_id.clone(), first.clone());
    reply(query, &key, &first);
    // The job runs on its own thread: the service keeps answering meanwhile.
    let shared = Arc::clone(shared);
    let jobs = Arc::clone(jobs);
    let spawned = std::thread::Builder::new()
        .name(format!("learn-{job_id}"))
        .spawn(move || run_job(&shared, &jobs, learner.as_ref(), request));
    if let Err(e) = spawned {
        log::error!("starting learn job {job_id}: {e}");
    }
}
