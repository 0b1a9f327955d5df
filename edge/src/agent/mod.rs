//! `fmimic serve edge --robot R`: the agent of one robot (DESIGN.md "Run", "Report").
//!
//! - a durable cache of published skills and plans ([`SkillCache`], its own SQLite file),
//!   synced from `<p>/bank/events` and, on every (re)connect of a cloud
//!   (`<p>/cloud/*` liveliness) and every `resync_period`, from the events since its cursor;
//! - runs on request (`<p>/edge/<robot>/run`: `RunRequest` → `RunReply`) through a
//!   [`TaskRunner`] on the robot, from the cache: the cloud need not be reachable;
//! - an outbox of run reports on disk, delivered one by one and deleted only once the cloud
//!   acknowledged each;
//! - a liveliness token `<p>/fleet/<robot>` while it runs.

mod cache;
mod error;
mod executor_runner;
mod outbox;
mod runner;
mod sync;

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use fmimic_shared::model::RunReport;
use fmimic_shared::protocol::{BankEvent, Keys, RunReply, RunRequest, RunResult, decode, encode};
use fmimic_shared::validate::SCHEMA_VERSION;
use zenoh::Wait;
use zenoh::sample::SampleKind;

pub use cache::SkillCache;
pub use error::AgentError;
pub use executor_runner::ExecutorRunner;
pub use runner::{OpenLoopOptions, OpenLoopRunner, TaskRunner, select_skills};
pub use sync::SyncTimeouts;

use crate::robot::Robot;
use error::zenoh_err;
use sync::lock;

const POLL: Duration = Duration::from_millis(50);

/// Settings of an edge agent.
#[derive(Debug, Clone)]
pub struct EdgeOptions {
    pub keys: Keys,
    pub robot: String,
    pub timeouts: SyncTimeouts,
    /// A full catch-up (events since the cursor, plans, outbox) at least this often.
    pub resync_period: Duration,
}

impl EdgeOptions {
    pub fn new(robot: &str) -> Self {
        Self {
            keys: Keys::default(),
            robot: robot.to_owned(),
            timeouts: SyncTimeouts::default(),
            resync_period: Duration::from_secs(2),
        }
    }
}

struct Shared {
    session: zenoh::Session,
    options: EdgeOptions,
    cache: Mutex<SkillCache>,
    /// A second connection to the same file for runs: a long run does not hold up sync.
    run_cache: Mutex<SkillCache>,
    robot: Mutex<Box<dyn Robot>>,
    runner: Arc<dyn TaskRunner>,
    stop: AtomicBool,
    /// Set when a catch-up is due (a gap in the live events, a cloud appeared).
    resync: AtomicBool,
    refused: AtomicU64,
}

impl Shared {
    fn refuse(&self, key: &str, reason: &str) {
        self.refused.fetch_add(1, Ordering::Relaxed);
        log::warn!("refused a message on {key}: {reason}");
    }

    /// Catch-up from the events since the cursor, the plans, then the outbox.
    fn resync(&self) {
        let (session, keys, t) = (&self.session, &self.options.keys, &self.options.timeouts);
        match sync::catch_up(session, keys, &self.cache, t) {
            Ok(0) => {}
            Ok(n) => log::info!("{}: applied {n} bank events", self.options.robot),
            Err(e) => log::debug!("{}: catch-up: {e}", self.options.robot),
        }
        if let Err(e) = sync::sync_plans(session, keys, &self.cache, t) {
            log::debug!("{}: plans: {e}", self.options.robot);
        }
        match outbox::deliver(session, keys, &self.cache, t.query) {
            Ok(0) => {}
            Ok(n) => log::info!("{}: delivered {n} run reports", self.options.robot),
            Err(e) => log::debug!("{}: outbox: {e}", self.options.robot),
        }
    }

    fn run(&self, request: &RunRequest) -> RunResult {
        let mut robot = self.robot.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(scene) = &request.sim_scene
            && let Err(e) = robot.reset(&scene.task, scene.variant, scene.seed)
        {
            return RunResult::Refused {
                reason: e.to_string(),
            };
        }
        let report = {
            let cache = lock(&self.run_cache);
            self.runner
                .run(&request.instruction, &cache, robot.as_mut())
        };
        if let Err(e) = lock(&self.cache).outbox_push(&report, report.started_unix_ms) {
            log::error!("queueing report {}: {e}", report.run_id);
        }
        // Deliver now when the cloud is there; else the outbox keeps it for later.
        let (s, k, t) = (&self.session, &self.options.keys, &self.options.timeouts);
        if let Err(e) = outbox::deliver(s, k, &self.cache, t.query) {
            log::debug!("{}: outbox: {e}", self.options.robot);
        }
        RunResult::Report(report)
    }
}

/// A running edge agent; stops on [`EdgeAgent::stop`] or drop.
pub struct EdgeAgent {
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
    _token: zenoh::liveliness::LivelinessToken,
}

impl std::fmt::Debug for EdgeAgent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EdgeAgent")
            .field("robot", &self.shared.options.robot)
            .finish()
    }
}

fn spawn(
    shared: &Arc<Shared>,
    name: &str,
    mut step: impl FnMut(&Arc<Shared>) -> bool + Send + 'static,
) -> Result<JoinHandle<()>, AgentError> {
    let shared = Arc::clone(shared);
    std::thread::Builder::new()
        .name(format!("edge-{name}"))
        .spawn(move || {
            while !shared.stop.load(Ordering::Relaxed) {
                if !step(&shared) {
                    break;
                }
            }
        })
        .map_err(|e| AgentError::Thread {
            name: name.to_owned(),
            reason: e.to_string(),
        })
}

impl EdgeAgent {
    pub fn start(
        session: zenoh::Session,
        robot: Box<dyn Robot>,
        cache_path: &Path,
        runner: Arc<dyn TaskRunner>,
        options: EdgeOptions,
    ) -> Result<Self, AgentError> {
        let keys = options.keys.clone();
        let run_key = keys.edge_run(&options.robot)?;
        let token_key = keys.fleet_robot(&options.robot)?;
        let shared = Arc::new(Shared {
            session: session.clone(),
            options,
            cache: Mutex::new(SkillCache::open(cache_path)?),
            run_cache: Mutex::new(SkillCache::open(cache_path)?),
            robot: Mutex::new(robot),
            runner,
            stop: AtomicBool::new(false),
            resync: AtomicBool::new(true),
            refused: AtomicU64::new(0),
        });
        let mut threads = Vec::new();

        // Live events: the next one is applied at once; a gap asks for a catch-up.
        let events_key = keys.bank_events();
        let events = session
            .declare_subscriber(events_key.clone())
            .wait()
            .map_err(zenoh_err(format!("subscribing to {events_key}")))?;
        threads.push(spawn(&shared, "events", move |shared| {
            match events.recv_timeout(POLL) {
                Ok(Some(sample)) => {
                    let key = sample.key_expr().as_str();
                    match decode::<BankEvent>(&sample.payload().to_bytes()) {
                        Ok(event) => {
                            let last = lock(&shared.cache).last_seq().unwrap_or(0);
                            if event.seq == last + 1 {
                                let (s, k, t) = (
                                    &shared.session,
                                    &shared.options.keys,
                                    shared.options.timeouts.query,
                                );
                                if let Err(e) = sync::apply(s, k, &shared.cache, &event, t) {
                                    log::warn!("applying event {}: {e}", event.seq);
                                }
                                // Plans have no events of their own: a new skill is the moment
                                // to refresh them (its task's plan was stored just before).
                                shared.resync.store(true, Ordering::Relaxed);
                            } else if event.seq > last {
                                shared.resync.store(true, Ordering::Relaxed);
                            }
                        }
                        Err(e) => shared.refuse(key, &e.to_string()),
                    }
                    true
                }
                Ok(None) => true,
                Err(_) => false,
            }
        })?);

        // A cloud (re)appearing: catch up and deliver the outbox.
        let clouds_key = keys.cloud_all();
        let clouds = session
            .liveliness()
            .declare_subscriber(clouds_key.clone())
            .history(true)
            .wait()
            .map_err(zenoh_err(format!("subscribing to liveliness {clouds_key}")))?;
        threads.push(spawn(&shared, "clouds", move |shared| {
            match clouds.recv_timeout(POLL) {
                Ok(Some(sample)) => {
                    if sample.kind() == SampleKind::Put {
                        log::info!("cloud up: {}", sample.key_expr());
                        shared.resync.store(true, Ordering::Relaxed);
                    }
                    true
                }
                Ok(None) => true,
                Err(_) => false,
            }
        })?);

        // Catch-ups: when due, and every resync period.
        let mut last = Instant::now();
        threads.push(spawn(&shared, "sync", move |shared| {
            if shared.resync.swap(false, Ordering::Relaxed)
                || last.elapsed() >= shared.options.resync_period
            {
                shared.resync();
                last = Instant::now();
            } else {
                std::thread::sleep(Duration::from_millis(10));
            }
            true
        })?);

        // Runs requested over the bus.
        let runs = session
            .declare_queryable(run_key.clone())
            .wait()
            .map_err(zenoh_err(format!("declaring the queryable {run_key}")))?;
        threads.push(spawn(&shared, "runs", move |shared| {
            match runs.recv_timeout(POLL) {
                Ok(Some(query)) => {
                    let key = query.key_expr().as_str().to_owned();
                    let bytes = query
                        .payload()
                        .map(|p| p.to_bytes().into_owned())
                        .unwrap_or_default();
                    match decode::<RunRequest>(&bytes) {
                        Ok(request) => {
                            let result = shared.run(&request);
                            let reply = RunReply {
                                schema_version: SCHEMA_VERSION,
                                request_id: request.request_id,
                                result,
                            };
                            match encode(&reply) {
                                Ok(b) => {
                                    if let Err(e) = query.reply(key, b).wait() {
                                        log::warn!("run reply: {e}");
                                    }
                                }
                                Err(e) => log::error!("run reply not encodable: {e}"),
                            }
                        }
                        Err(e) => {
                            shared.refuse(&key, &e.to_string());
                            if let Err(e) = query.reply_err(e.to_string()).wait() {
                                log::warn!("error reply: {e}");
                            }
                        }
                    }
                    true
                }
                Ok(None) => true,
                Err(_) => false,
            }
        })?);

        let token = session
            .liveliness()
            .declare_token(token_key)
            .wait()
            .map_err(zenoh_err("declaring the fleet liveliness token"))?;
        log::info!("edge {} up", shared.options.robot);
        Ok(Self {
            shared,
            threads,
            _token: token,
        })
    }

    /// Runs an instruction here (as a run request would), queueing its report.
    pub fn run(&self, request: &RunRequest) -> RunResult {
        self.shared.run(request)
    }

    /// Runs `f` on the cache (status, tests).
    pub fn with_cache<T>(&self, f: impl FnOnce(&SkillCache) -> T) -> T {
        f(&lock(&self.shared.cache))
    }

    /// Reports waiting for the cloud's acknowledgement.
    pub fn outbox(&self) -> Result<Vec<RunReport>, AgentError> {
        lock(&self.shared.cache).outbox()
    }

    pub fn refused_count(&self) -> u64 {
        self.shared.refused.load(Ordering::Relaxed)
    }

    pub fn stop(mut self) {
        self.halt();
    }

    fn halt(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            if t.join().is_err() {
                log::error!("an edge agent thread panicked");
            }
        }
    }
}

impl Drop for EdgeAgent {
    fn drop(&mut self) {
        self.halt();
    }
}
