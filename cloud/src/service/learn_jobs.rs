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
use fmimic_shared::protocol::{
    DemoSource, JobState, LearnChunk, LearnProgress, LearnRequest, decode, encode,
};
use fmimic_shared::validate::SCHEMA_VERSION;
use zenoh::Wait;
use zenoh::query::Query;

use super::bank_queryables::{refuse, reply, serve_queryable};
use super::learn_upload::{ChunkOutcome, Upload, Uploads};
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

/// Grounds and learns the job's demos (paths the cloud reads) and stores what was learned.
fn run_job(
    shared: &Shared,
    jobs: &Jobs,
    learner: &dyn Learner,
    job_id: String,
    task_text: Option<String>,
    paths: Vec<PathBuf>,
) {
    set_progress(
        shared,
        jobs,
        progress(&job_id, "grounding_and_learning", 0.05, JobState::Running),
    );
    let state = match learner.learn(&paths, task_text.as_deref()) {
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

/// The queryables of learn jobs (`<p>/learn/<job>`) and of their demo chunks
/// (`<p>/learn/<job>/chunk`).
pub(crate) fn spawn(shared: &Arc<Shared>) -> Result<Vec<JoinHandle<()>>, ServiceError> {
    let jobs = Jobs::default();
    let uploads = Uploads::default();
    let (j, u) = (Arc::clone(&jobs), Arc::clone(&uploads));
    let learn = serve_queryable(
        shared,
        "learn",
        shared.keys.learn_all(),
        move |shared, query| serve_learn(shared, &j, &u, query),
    )?;
    let chunks = serve_queryable(
        shared,
        "learn-chunks",
        shared.keys.learn_chunks_all(),
        move |shared, query| serve_chunk(shared, &jobs, &uploads, query),
    )?;
    Ok(vec![learn, chunks])
}

/// Starts a job's thread: the service keeps answering meanwhile.
fn start_job(
    shared: &Arc<Shared>,
    jobs: &Jobs,
    learner: Arc<dyn Learner>,
    job_id: String,
    task_text: Option<String>,
    paths: Vec<PathBuf>,
) {
    let shared = Arc::clone(shared);
    let jobs = Arc::clone(jobs);
    let name = format!("learn-{job_id}");
    let spawned = std::thread::Builder::new()
        .name(name)
        .spawn(move || run_job(&shared, &jobs, learner.as_ref(), job_id, task_text, paths));
    if let Err(e) = spawned {
        log::error!("starting a learn job: {e}");
    }
}

fn serve_chunk(shared: &Arc<Shared>, jobs: &Jobs, uploads: &Uploads, query: &Query) {
    let key = query.key_expr().as_str().to_owned();
    let Some(job_id) = shared.keys.parse_learn_chunk(&key) else {
        return refuse(shared, query, &format!("{key}: not a learn chunk key"));
    };
    let bytes = query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default();
    let chunk: LearnChunk = match decode(&bytes) {
        Ok(c) => c,
        Err(e) => return refuse(shared, query, &e.to_string()),
    };
    if chunk.job_id != job_id {
        return refuse(
            shared,
            query,
            &format!(
                "a chunk of job {} sent on the key of job {job_id}",
                chunk.job_id
            ),
        );
    }
    let mut open = uploads.lock().unwrap_or_else(|p| p.into_inner());
    let Some(upload) = open.get_mut(&job_id) else {
        drop(open);
        // Chunks of a job already complete are retries: answer with its progress.
        let known = jobs
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(&job_id)
            .cloned();
        return match known {
            Some(p) => reply(query, &key, &p),
            None => refuse(
                shared,
                query,
                &format!("no upload open for learn job {job_id}"),
            ),
        };
    };
    match upload.take(&chunk) {
        Err(reason) => {
            drop(open);
            refuse(shared, query, &reason);
        }
        Ok(ChunkOutcome::Received { fraction }) => {
            drop(open);
            let p = progress(
                &job_id,
                "receiving_demos",
                0.05 * fraction,
                JobState::Running,
            );
            set_progress(shared, jobs, p.clone());
            reply(query, &key, &p);
        }
        Ok(ChunkOutcome::Corrupt { reason }) => {
            open.remove(&job_id);
            drop(open);
            let p = progress(
                &job_id,
                "receiving_demos",
                0.05,
                JobState::Failed {
                    error: truncate(reason),
                },
            );
            set_progress(shared, jobs, p.clone());
            reply(query, &key, &p);
        }
        Ok(ChunkOutcome::Complete { paths }) => {
            let task_text = open.remove(&job_id).and_then(|u| u.request.task_text);
            drop(open);
            let Some(learner) = shared.options.learner.clone() else {
                return refuse(shared, query, "this cloud service runs no learner");
            };
            let p = progress(&job_id, "queued", 0.05, JobState::Running);
            set_progress(shared, jobs, p.clone());
            reply(query, &key, &p);
            start_job(shared, jobs, learner, job_id, task_text, paths);
        }
    }
}

fn serve_learn(shared: &Arc<Shared>, jobs: &Jobs, uploads: &Uploads, query: &Query) {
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
    let Some(learner) = shared.options.learner.clone() else {
        return refuse(shared, query, "this cloud service runs no learner");
    };
    if request
        .demos
        .iter()
        .any(|d| matches!(d, DemoSource::Chunked { .. }))
    {
        // The demos come as chunks on `<p>/learn/<job>/chunk`; the job starts with the last.
        let upload = match Upload::open(request, &shared.options.upload_dir) {
            Ok(u) => u,
            Err(reason) => return refuse(shared, query, &reason),
        };
        uploads
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .insert(job_id.clone(), upload);
        let first = progress(&job_id, "receiving_demos", 0.0, JobState::Running);
        set_progress(shared, jobs, first.clone());
        return reply(query, &key, &first);
    }
    let first = progress(&job_id, "queued", 0.0, JobState::Running);
    set_progress(shared, jobs, first.clone());
    reply(query, &key, &first);
    let paths = request
        .demos
        .iter()
        .filter_map(|d| match d {
            DemoSource::Path { path } => Some(PathBuf::from(path)),
            DemoSource::Chunked { .. } => None,
        })
        .collect();
    start_job(shared, jobs, learner, job_id, request.task_text, paths);
}
