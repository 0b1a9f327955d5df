//! `fmimic serve cloud`: the knowledge bank on the bus (DESIGN.md "Zenoh", docs/FLEET.md).
//!
//! One Zenoh session; each key the service listens on has its own thread with a blocking loop
//! over a FIFO channel, so the bank stays synchronous behind one mutex:
//!
//! - `<p>/bank/skills/**`, `<p>/bank/plans/*`: records (queryables);
//! - `<p>/bank/query`: retrieval → `RetrievalResponse`;
//! - `<p>/bank/events`: `BankEvent`s, read from the bank's event log (so events written by
//!   another process, or while the service was down, go out too), and
//!   `<p>/bank/events/since/<seq>` for an edge catching up;
//! - `<p>/learn/<job>`: learn jobs with `LearnProgress`;
//! - `<p>/fleet/*/reports/*`: `RunReport`s (put, or queried with the report as payload and
//!   acknowledged with a `ReportAck`), stored once per run id;
//! - `<p>/fleet/*` liveliness: fleet members; `<p>/cloud/<name>` its own token and
//!   `<p>/cloud/<name>/status` a JSON status.
//!
//! Every message is decoded and validated on receipt; a bad one is logged, counted, answered
//! with an error reply where the sender waits for one, and the service keeps serving.

mod bank_queryables;
mod error;
mod event_publisher;
mod fleet_members;
mod learn_jobs;
mod reports;

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use fmimic_shared::protocol::Keys;
use zenoh::Wait;

pub use error::ServiceError;
pub use learn_jobs::{Learner, PublishPolicy, UNVALIDATED_BACKEND, publish_without_validation};

use crate::bank::Bank;
use error::zenoh_err;

/// How often a loop looks at its stop flag while its channel is quiet.
const POLL: Duration = Duration::from_millis(50);

/// Settings of the cloud service.
#[derive(Clone)]
pub struct CloudOptions {
    pub keys: Keys,
    /// The service's name in `<p>/cloud/<name>`.
    pub name: String,
    /// Runs learn jobs; without one, learn requests are refused.
    pub learner: Option<Arc<dyn Learner>>,
    pub publish: PublishPolicy,
    /// How often the event log is read for new events.
    pub event_poll: Duration,
}

impl std::fmt::Debug for CloudOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CloudOptions")
            .field("keys", &self.keys)
            .field("name", &self.name)
            .field("learner", &self.learner.is_some())
            .field("publish", &self.publish)
            .field("event_poll", &self.event_poll)
            .finish()
    }
}

impl Default for CloudOptions {
    fn default() -> Self {
        Self {
            keys: Keys::default(),
            name: "cloud".into(),
            learner: None,
            publish: PublishPolicy::Candidate,
            event_poll: Duration::from_millis(10),
        }
    }
}

/// State the service's threads share.
pub(crate) struct Shared {
    pub bank: Mutex<Bank>,
    pub keys: Keys,
    pub session: zenoh::Session,
    pub options: CloudOptions,
    pub members: Mutex<BTreeMap<String, u64>>,
    pub refused: AtomicU64,
    pub stop: AtomicBool,
}

impl Shared {
    pub fn bank(&self) -> MutexGuard<'_, Bank> {
        // A thread that panicked with the lock held left the bank as SQLite left it: every
        // write is one transaction, so the data is consistent; go on.
        self.bank.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Logs and counts a refused message.
    pub fn refuse(&self, key: &str, reason: &str) {
        self.refused.fetch_add(1, Ordering::Relaxed);
        log::warn!("refused a message on {key}: {reason}");
    }

    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// A running cloud service; stops (threads joined, token withdrawn) on [`CloudService::stop`]
/// or drop.
pub struct CloudService {
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
    _token: zenoh::liveliness::LivelinessToken,
}

impl std::fmt::Debug for CloudService {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CloudService")
            .field("name", &self.shared.options.name)
            .field("threads", &self.threads.len())
            .finish()
    }
}

/// Current time as Unix milliseconds.
pub(crate) fn now_unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// Runs `step` until the service stops; `step` returns false when its channel closed.
fn spawn_loop(
    shared: &Arc<Shared>,
    name: &str,
    mut step: impl FnMut(&Arc<Shared>) -> bool + Send + 'static,
) -> Result<JoinHandle<()>, ServiceError> {
    let shared = Arc::clone(shared);
    std::thread::Builder::new()
        .name(format!("cloud-{name}"))
        .spawn(move || {
            while !shared.stopping() {
                if !step(&shared) {
                    break;
                }
            }
        })
        .map_err(|e| ServiceError::Thread {
            name: name.to_owned(),
            reason: e.to_string(),
        })
}

impl CloudService {
    /// Serves `bank` on `session` until stopped.
    pub fn start(
        session: zenoh::Session,
        bank: Bank,
        options: CloudOptions,
    ) -> Result<Self, ServiceError> {
        let keys = options.keys.clone();
        let shared = Arc::new(Shared {
            bank: Mutex::new(bank),
            keys: keys.clone(),
            session: session.clone(),
            options: options.clone(),
            members: Mutex::new(BTreeMap::new()),
            refused: AtomicU64::new(0),
            stop: AtomicBool::new(false),
        });
        let mut threads = vec![
            bank_queryables::spawn_skills(&shared)?,
            bank_queryables::spawn_plans(&shared)?,
            bank_queryables::spawn_retrieval(&shared)?,
            bank_queryables::spawn_events_since(&shared)?,
            event_publisher::spawn(&shared)?,
            fleet_members::spawn(&shared)?,
            fleet_members::spawn_status(&shared)?,
            learn_jobs::spawn(&shared)?,
        ];
        threads.extend(reports::spawn(&shared)?);
        // Declared last: an edge that sees the token finds every queryable up.
        let token = session
            .liveliness()
            .declare_token(keys.cloud(&options.name)?)
            .wait()
            .map_err(zenoh_err("declaring the cloud's liveliness token"))?;
        log::info!(
            "cloud {} serving the bank under {}/",
            options.name,
            keys.prefix()
        );
        Ok(Self {
            shared,
            threads,
            _token: token,
        })
    }

    /// Messages refused so far (bad CBOR, wrong version, oversized, invalid, foreign keys).
    pub fn refused_count(&self) -> u64 {
        self.shared.refused.load(Ordering::Relaxed)
    }

    /// Robots whose edge liveliness token is up.
    pub fn members(&self) -> Vec<String> {
        self.shared
            .members
            .lock()
            .map(|m| m.keys().cloned().collect())
            .unwrap_or_default()
    }

    /// Runs `f` on the bank (tests, in-process tools).
    pub fn with_bank<T>(&self, f: impl FnOnce(&mut Bank) -> T) -> T {
        f(&mut self.shared.bank())
    }

    /// Stops every loop and waits for them.
    pub fn stop(mut self) {
        self.halt();
    }

    fn halt(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            if t.join().is_err() {
                log::error!("a cloud service thread panicked");
            }
        }
    }
}

impl Drop for CloudService {
    fn drop(&mut self) {
        self.halt();
    }
}
