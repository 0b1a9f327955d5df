//! A fleet inside one process, on embedded defaults (`fmimic demo`, `fmimic eval`): the cloud
//! service on a bank file, one edge agent driving a simulated robot (the sim bridge as a child
//! process on stdio) with the edge executor as its task runner, and an operator session that
//! sends run requests. They are three Zenoh peer sessions talking over loopback TCP — no
//! router, no multicast scouting, nothing to start by hand — so every skill and every run goes
//! the way it goes on a deployed fleet: bank events to the edge's cache, run requests to the
//! edge over the bus, reports back to the cloud from the edge's outbox.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use fmimic_cloud::bank::Bank;
use fmimic_cloud::reasoner::OfflineReasoner;
use fmimic_cloud::service::{CloudOptions, CloudService};
use fmimic_edge::agent::{EdgeAgent, EdgeOptions, ExecutorRunner};
use fmimic_edge::executor::ExecutorParams;
use fmimic_shared::model::RunOutcome;
use fmimic_shared::protocol::{Keys, RunRequest, RunResult, SimScene};
use fmimic_shared::validate::SCHEMA_VERSION;
use serde::Serialize;
use zenoh::Wait;

use crate::fleet_cli::request_run;
use crate::run_local::{Perception, stdio_sim_robot};

/// Settings of a [`LocalFleet`].
#[derive(Debug, Clone)]
pub struct LocalFleetOptions {
    /// The edge's robot name.
    pub robot: String,
    /// Perception noise and per-episode bias of the simulated robot's object poses.
    pub perception: Perception,
    /// The bank file, the edge's cache and its run logs live here.
    pub dir: PathBuf,
}

/// The cloud, one edge and an operator session in this process.
pub struct LocalFleet {
    pub keys: Keys,
    pub robot: String,
    pub dir: PathBuf,
    operator: zenoh::Session,
    edge: Option<EdgeAgent>,
    cloud: Option<CloudService>,
}

impl std::fmt::Debug for LocalFleet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocalFleet")
            .field("robot", &self.robot)
            .field("dir", &self.dir)
            .finish_non_exhaustive()
    }
}

/// A loopback TCP port nobody listens on right now.
fn free_port() -> Result<u16> {
    let listener =
        std::net::TcpListener::bind("127.0.0.1:0").context("finding a free loopback port")?;
    Ok(listener.local_addr()?.port())
}

/// A peer session listening on `listen` and connecting to `connect`.
fn peer_session(listen: Option<u16>, connect: &[u16]) -> Result<zenoh::Session> {
    let mut config = zenoh::Config::default();
    let mut set = |key: &str, value: String| {
        config
            .insert_json5(key, &value)
            .map_err(|e| anyhow::anyhow!("zenoh config {key} = {value}: {e}"))
    };
    set("mode", "\"peer\"".into())?;
    set("scouting/multicast/enabled", "false".into())?;
    let listen: Vec<String> = listen
        .iter()
        .map(|p| format!("tcp/127.0.0.1:{p}"))
        .collect();
    set("listen/endpoints", serde_json::to_string(&listen)?)?;
    let connect: Vec<String> = connect
        .iter()
        .map(|p| format!("tcp/127.0.0.1:{p}"))
        .collect();
    set("connect/endpoints", serde_json::to_string(&connect)?)?;
    zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("opening a zenoh session: {e}"))
}

impl LocalFleet {
    /// Starts the cloud on `<dir>/bank.sqlite` and the edge of `options.robot`, and waits until
    /// the edge answers on the bus.
    pub fn start(options: &LocalFleetOptions) -> Result<Self> {
        std::fs::create_dir_all(&options.dir)
            .with_context(|| format!("creating {}", options.dir.display()))?;
        let keys = Keys::default();
        let (cloud_port, edge_port) = (free_port()?, free_port()?);

        let bank_path = options.dir.join(fmimic_cloud::bank::BANK_FILE);
        let bank = Bank::open(&bank_path).with_context(|| format!("{}", bank_path.display()))?;
        let cloud_options = CloudOptions {
            keys: keys.clone(),
            name: "local".into(),
            ..CloudOptions::default()
        };
        let cloud = CloudService::start(peer_session(Some(cloud_port), &[])?, bank, cloud_options)
            .context("starting the cloud service")?;

        let robot = stdio_sim_robot(&options.robot, options.perception)?;
        let runner = ExecutorRunner::new(
            ExecutorParams::default(),
            Box::new(OfflineReasoner::default()),
            true,
        )
        .with_log_dir(options.dir.join("runs"));
        let mut edge_options = EdgeOptions::new(&options.robot);
        edge_options.keys = keys.clone();
        let cache = options.dir.join(format!("edge-{}.sqlite", options.robot));
        let edge = EdgeAgent::start(
            peer_session(Some(edge_port), &[cloud_port])?,
            Box::new(robot),
            &cache,
            Arc::new(runner),
            edge_options,
        )
        .context("starting the edge agent")?;

        let operator = peer_session(None, &[cloud_port, edge_port])?;
        let fleet = Self {
            keys,
            robot: options.robot.clone(),
            dir: options.dir.clone(),
            operator,
            edge: Some(edge),
            cloud: Some(cloud),
        };
        fleet.wait_for_edge(Duration::from_secs(20))?;
        Ok(fleet)
    }

    /// Waits for the edge's liveliness token as the operator sees it.
    fn wait_for_edge(&self, timeout: Duration) -> Result<()> {
        let key = self.keys.fleet_robot(&self.robot)?;
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            let replies = self
                .operator
                .liveliness()
                .get(&key)
                .timeout(Duration::from_millis(500))
                .wait()
                .map_err(|e| anyhow::anyhow!("asking liveliness of {key}: {e}"))?;
            if replies.recv().is_ok() {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        bail!(
            "the edge of {} did not appear on the bus within {timeout:?}",
            self.robot
        )
    }

    fn cloud(&self) -> Result<&CloudService> {
        self.cloud.as_ref().context("the cloud service is stopped")
    }

    fn edge(&self) -> Result<&EdgeAgent> {
        self.edge.as_ref().context("the edge agent is stopped")
    }

    /// Runs `f` on the cloud's bank (its changes go out as bank events).
    pub fn with_bank<T>(&self, f: impl FnOnce(&mut Bank) -> T) -> Result<T> {
        Ok(self.cloud()?.with_bank(f))
    }

    /// Waits until every version and every plan is in the edge's cache; returns how long that
    /// took.
    pub fn wait_until_cached(
        &self,
        versions: &[(String, u32)],
        plan_ids: &[&str],
        timeout: Duration,
    ) -> Result<Duration> {
        let started = Instant::now();
        let edge = self.edge()?;
        loop {
            let missing = edge.with_cache(|c| {
                let plans = c.plans().unwrap_or_default();
                versions
                    .iter()
                    .filter(|(id, v)| !c.has_skill(id, *v).unwrap_or(false))
                    .count()
                    + plan_ids
                        .iter()
                        .filter(|id| !plans.iter().any(|p| p.plan_id == **id))
                        .count()
            });
            if missing == 0 {
                return Ok(started.elapsed());
            }
            if started.elapsed() > timeout {
                bail!(
                    "{missing} of {} published versions and plans did not reach the edge of {} \
                     within {timeout:?}",
                    versions.len() + plan_ids.len(),
                    self.robot
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Sends a run request to the edge over the bus and waits for its reply.
    pub fn run(&self, instruction: &str, scene: SimScene, timeout_s: f64) -> Result<RunResult> {
        let request = RunRequest {
            schema_version: SCHEMA_VERSION,
            request_id: crate::now_unix_ms(),
            instruction: instruction.to_owned(),
            sim_scene: Some(scene),
        };
        Ok(request_run(&self.operator, &self.keys, &self.robot, &request, timeout_s)?.result)
    }

    /// Waits until the cloud stored `count` reports and the edge's outbox is empty.
    pub fn wait_for_reports(&self, count: u64, timeout: Duration) -> Result<()> {
        let deadline = Instant::now() + timeout;
        loop {
            let stored = self.with_bank(|b| b.report_totals())??.runs;
            let queued = self.edge()?.outbox()?.len();
            if stored >= count && queued == 0 {
                return Ok(());
            }
            if Instant::now() > deadline {
                bail!(
                    "the cloud has {stored} of {count} run reports ({queued} still in the edge's \
                     outbox) after {timeout:?}"
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Where the fleet keeps its files.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Stops the edge, then the cloud.
    pub fn stop(mut self) {
        if let Some(edge) = self.edge.take() {
            edge.stop();
        }
        if let Some(cloud) = self.cloud.take() {
            cloud.stop();
        }
    }
}

impl Drop for LocalFleet {
    fn drop(&mut self) {
        if let Some(edge) = self.edge.take() {
            edge.stop();
        }
        if let Some(cloud) = self.cloud.take() {
            cloud.stop();
        }
    }
}

/// One run asked of the edge, as a row of a table (`fmimic demo`, `fmimic eval`).
#[derive(Debug, Clone, Serialize)]
pub struct RunRow {
    pub seed: u64,
    /// Whether the task was done: the sim's success predicate (ground truth); false when the
    /// sim could not be asked.
    pub success: bool,
    /// What the robot's report said: success or not.
    pub reported_success: bool,
    /// The report's failure reason, or why the run was refused.
    pub error: Option<String>,
    /// Corrections over all subtasks.
    pub corrections: u32,
    /// The run's own duration from its report; the time the request took when refused.
    pub duration_s: f64,
}

impl RunRow {
    /// The row of `result`, a run on scene seed `seed` that took `elapsed_s` to answer.
    pub fn new(seed: u64, result: &RunResult, elapsed_s: f64) -> Self {
        match result {
            RunResult::Report(report) => Self {
                seed,
                success: report.sim_success.unwrap_or(false),
                reported_success: report.outcome == RunOutcome::Success,
                error: match &report.outcome {
                    RunOutcome::Success => None,
                    RunOutcome::Failure { reason } => Some(reason.clone()),
                },
                corrections: report.subtasks.iter().map(|s| s.corrections).sum(),
                duration_s: report.duration_s,
            },
            RunResult::Refused { reason } => Self {
                seed,
                success: false,
                reported_success: false,
                error: Some(format!("the edge refused the run: {reason}")),
                corrections: 0,
                duration_s: elapsed_s,
            },
        }
    }
}
