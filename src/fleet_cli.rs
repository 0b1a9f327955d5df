//! The fleet commands: `fmimic serve cloud`, `fmimic serve edge --robot R`, `fmimic router`,
//! `fmimic run --robot R "instruction"`, `fmimic fleet publish|status` (docs/FLEET.md).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use fmimic_cloud::bank::{BANK_FILE, Bank};
use fmimic_cloud::learner::LearnedTask;
use fmimic_cloud::reasoner::OfflineReasoner;
use fmimic_cloud::service::{CloudOptions, CloudService, Learner, PublishPolicy};
use fmimic_edge::agent::{
    EdgeAgent, EdgeOptions, ExecutorRunner, OpenLoopOptions, OpenLoopRunner, TaskRunner,
};
use fmimic_edge::executor::ExecutorParams;
use fmimic_edge::robot::{Variant, ZenohRobot, ZenohRobotTimeouts};
use fmimic_shared::protocol::{Keys, RunReply, RunRequest, RunResult, SimScene, decode, encode};
use fmimic_shared::validate::SCHEMA_VERSION;
use zenoh::Wait;

/// Zenoh session settings shared by the fleet commands.
#[derive(Args, Debug, Clone, Default)]
pub struct BusArgs {
    /// A Zenoh config file (JSON5; defaults: infra/zenoh/{cloud,edge,router}.json5).
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Session mode, overriding the config file's.
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Endpoint to listen on (repeatable; replaces the config file's).
    #[arg(long, value_name = "EP")]
    pub listen: Vec<String>,
    /// Endpoint to connect to (repeatable; replaces the config file's).
    #[arg(long, value_name = "EP")]
    pub connect: Vec<String>,
    /// Key prefix of the deployment.
    #[arg(long, default_value = fmimic_shared::protocol::DEFAULT_PREFIX)]
    pub prefix: String,
}

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Peer,
    Client,
    Router,
}

impl Mode {
    fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// The default config file of a role, from the source tree.
pub fn default_config_file(role: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("infra/zenoh/{role}.json5"))
}

/// The Zenoh config of a role: the file (the role's default when none is given and it
/// exists, else Zenoh's defaults with multicast scouting off), then the overrides.
pub fn zenoh_config(bus: &BusArgs, role: &str) -> Result<zenoh::Config> {
    let file = bus
        .zenoh_config
        .clone()
        .or_else(|| Some(default_config_file(role)).filter(|f| f.exists()));
    let mut config = match &file {
        Some(f) => zenoh::Config::from_file(f)
            .map_err(|e| anyhow::anyhow!("zenoh config {}: {e}", f.display()))?,
        None => {
            let mut c = zenoh::Config::default();
            set(&mut c, "scouting/multicast/enabled", "false")?;
            c
        }
    };
    if let Some(mode) = bus.mode {
        set(&mut config, "mode", &format!("\"{}\"", mode.as_str()))?;
    }
    if !bus.listen.is_empty() {
        set(
            &mut config,
            "listen/endpoints",
            &serde_json::to_string(&bus.listen)?,
        )?;
    } else if bus.mode == Some(Mode::Client) {
        // A client reaches the bus through the endpoints it connects to; it does not keep the
        // file's listeners (two clients on one machine would fight over the cloud's port).
        set(&mut config, "listen/endpoints", "[]")?;
    }
    if !bus.connect.is_empty() {
        set(
            &mut config,
            "connect/endpoints",
            &serde_json::to_string(&bus.connect)?,
        )?;
    }
    Ok(config)
}

fn set(config: &mut zenoh::Config, key: &str, value: &str) -> Result<()> {
    config
        .insert_json5(key, value)
        .map_err(|e| anyhow::anyhow!("zenoh config {key} = {value}: {e}"))
}

fn open_session(bus: &BusArgs, role: &str) -> Result<zenoh::Session> {
    let config = zenoh_config(bus, role)?;
    zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("opening the zenoh session: {e}"))
}

#[derive(Subcommand, Debug)]
pub enum ServeCommand {
    /// The knowledge bank on the bus: records, retrieval, events, learn jobs, run reports.
    Cloud {
        #[command(flatten)]
        bus: BusArgs,
        /// The service's name (its liveliness token `<p>/cloud/<name>`).
        #[arg(long, default_value = "cloud")]
        name: String,
        /// Publish what learn jobs learn at once (recorded as not validated).
        #[arg(long)]
        publish: bool,
    },
    /// One robot's agent: cache, sync, runs, outbox.
    Edge {
        #[command(flatten)]
        bus: BusArgs,
        #[arg(long)]
        robot: String,
        /// The robot's bridge is not a sim: do not ask its success predicate.
        #[arg(long)]
        no_success_query: bool,
        /// How long to wait for the robot bridge at start, seconds.
        #[arg(long, default_value_t = 60.0)]
        bridge_timeout_s: f64,
        /// How the edge runs a task.
        #[arg(long, value_enum, default_value_t = RunnerKind::Executor)]
        runner: RunnerKind,
    },
}

/// `serve edge --runner`.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunnerKind {
    /// The paper's run path (`edge/src/executor`): plan, three-step retrieval, grasp and
    /// trajectory candidates, feasibility, monitoring and up to 2 corrections.
    Executor,
    /// The adapter's open-loop plan of the best-matching skills, without feasibility or
    /// monitoring.
    OpenLoop,
}

#[derive(Args, Debug)]
pub struct RouterArgs {
    #[command(flatten)]
    bus: BusArgs,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    bus: BusArgs,
    #[arg(long)]
    robot: String,
    /// The instruction T_t.
    instruction: String,
    /// Reset the sim robot's scene to this task first.
    #[arg(long)]
    task: Option<String>,
    #[arg(long, default_value = "seen")]
    variant: String,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// How long the run may take, seconds.
    #[arg(long, default_value_t = 300.0)]
    timeout_s: f64,
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand, Debug)]
pub enum FleetCommand {
    /// Publish SKILL@VERSION in the bank (a candidate is recorded as not validated); a running
    /// cloud service sends the event to the fleet.
    Publish { skill: String },
    /// Speed figures of the fleet path (docs/BENCHMARKS.md).
    Bench {
        #[command(subcommand)]
        command: crate::fleet_bench::BenchCommand,
    },
    /// A running cloud service's status (JSON): members, report totals, per-skill statistics.
    Status {
        #[command(flatten)]
        bus: BusArgs,
        #[arg(long, default_value = "cloud")]
        name: String,
    },
}

/// Info-level log lines of the fleet crates on stderr.
struct StderrLog;
static STDERR: StderrLog = StderrLog;

impl log::Log for StderrLog {
    fn enabled(&self, metadata: &log::Metadata) -> bool {
        metadata.level() <= log::Level::Info && metadata.target().starts_with("fmimic")
    }
    fn log(&self, record: &log::Record) {
        if self.enabled(record.metadata()) {
            eprintln!(
                "{} {}: {}",
                record.level().as_str().to_lowercase(),
                record.target(),
                record.args()
            );
        }
    }
    fn flush(&self) {}
}

fn init_log() {
    if log::set_logger(&STDERR).is_ok() {
        log::set_max_level(log::LevelFilter::Info);
    }
}

/// Blocks until SIGTERM / SIGINT would end the process: the services run on their threads.
fn park_forever() -> ! {
    loop {
        std::thread::park();
    }
}

/// Learn jobs through the same path as `fmimic learn`, with the offline reasoner.
struct DemoLearner;

impl Learner for DemoLearner {
    fn learn(&self, demos: &[PathBuf], task_text: Option<&str>) -> Result<LearnedTask, String> {
        let reasoner = fmimic_cloud::reasoner::OfflineReasoner::default();
        crate::learn::learn_demos(demos, task_text, &reasoner)
            .map(|(learned, _)| learned)
            .map_err(|e| format!("{e:#}"))
    }
}

pub fn serve(data_dir: &Path, command: ServeCommand) -> Result<()> {
    init_log();
    match command {
        ServeCommand::Cloud { bus, name, publish } => {
            let keys = Keys::new(&bus.prefix)?;
            let bank_path = data_dir.join(BANK_FILE);
            let bank =
                Bank::open(&bank_path).with_context(|| format!("{}", bank_path.display()))?;
            let session = open_session(&bus, "cloud")?;
            let options = CloudOptions {
                keys,
                name,
                learner: Some(Arc::new(DemoLearner)),
                publish: if publish {
                    PublishPolicy::Publish
                } else {
                    PublishPolicy::Candidate
                },
                ..CloudOptions::default()
            };
            let _service = CloudService::start(session, bank, options)?;
            println!("ready cloud {}", bank_path.display());
            park_forever()
        }
        ServeCommand::Edge {
            bus,
            robot,
            no_success_query,
            bridge_timeout_s,
            runner,
        } => {
            let keys = Keys::new(&bus.prefix)?;
            let session = open_session(&bus, "edge")?;
            let mut zrobot = ZenohRobot::new(
                session.clone(),
                &keys,
                &robot,
                ZenohRobotTimeouts::default(),
            )?;
            zrobot
                .wait_for_bridge(Duration::from_secs_f64(bridge_timeout_s.max(0.0)))
                .with_context(|| format!("waiting for the bridge of robot {robot}"))?;
            let cache_path = data_dir.join("edge").join(format!("{robot}.sqlite"));
            let runner: Arc<dyn TaskRunner> = match runner {
                RunnerKind::Executor => Arc::new(
                    ExecutorRunner::new(
                        ExecutorParams::default(),
                        Box::new(OfflineReasoner::default()),
                        !no_success_query,
                    )
                    .with_log_dir(data_dir.join("edge").join(format!("{robot}-runs"))),
                ),
                RunnerKind::OpenLoop => Arc::new(OpenLoopRunner::new(OpenLoopOptions {
                    query_success: !no_success_query,
                    ..OpenLoopOptions::default()
                })),
            };
            let mut options = EdgeOptions::new(&robot);
            options.keys = keys;
            let _agent = EdgeAgent::start(session, Box::new(zrobot), &cache_path, runner, options)?;
            println!("ready edge {robot} {}", cache_path.display());
            park_forever()
        }
    }
}

pub fn router(args: RouterArgs) -> Result<()> {
    init_log();
    let mut bus = args.bus;
    bus.mode = Some(Mode::Router);
    let _session = open_session(&bus, "router")?;
    println!("ready router");
    park_forever()
}

pub fn run(args: RunArgs) -> Result<()> {
    let keys = Keys::new(&args.bus.prefix)?;
    let variant = match args.variant.as_str() {
        "seen" => Variant::Seen,
        "unseen" => Variant::Unseen,
        other => bail!("--variant {other:?}: expected seen or unseen"),
    };
    let request = RunRequest {
        schema_version: SCHEMA_VERSION,
        request_id: crate::now_unix_ms(),
        instruction: args.instruction.clone(),
        sim_scene: args.task.map(|task| SimScene {
            task,
            variant,
            seed: args.seed,
        }),
    };
    let mut bus = args.bus.clone();
    if bus.zenoh_config.is_none() && bus.mode.is_none() {
        bus.mode = Some(Mode::Peer);
    }
    let session = open_session(&bus, "edge")?;
    let reply = request_run(&session, &keys, &args.robot, &request, args.timeout_s)?;
    match reply.result {
        RunResult::Report(report) => {
            if args.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!(
                    "run {} on {}: {:?} in {:.1} s",
                    report.run_id, report.robot, report.outcome, report.duration_s
                );
                for s in &report.subtasks {
                    println!("  {}@{}  {}", s.skill_id, s.skill_version, s.subtask_text);
                }
            }
            Ok(())
        }
        RunResult::Refused { reason } => bail!("robot {} refused the run: {reason}", args.robot),
    }
}

/// Sends a run request to a robot's edge and waits for its reply; retries while no edge
/// answers at all (routes take a moment after a session opens).
pub fn request_run(
    session: &zenoh::Session,
    keys: &Keys,
    robot: &str,
    request: &RunRequest,
    timeout_s: f64,
) -> Result<RunReply> {
    let key = keys.edge_run(robot)?;
    let payload = encode(request)?;
    let deadline = std::time::Instant::now() + Duration::from_secs_f64(timeout_s.max(0.1));
    while std::time::Instant::now() < deadline {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        let replies = session
            .get(&key)
            .payload(payload.clone())
            .timeout(left)
            .wait()
            .map_err(|e| anyhow::anyhow!("querying {key}: {e}"))?;
        if let Ok(reply) = replies.recv() {
            return match reply.result() {
                Ok(sample) => Ok(decode::<RunReply>(&sample.payload().to_bytes())?),
                Err(e) => bail!(
                    "edge {robot} refused: {}",
                    String::from_utf8_lossy(&e.payload().to_bytes())
                ),
            };
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    bail!("no edge answered on {key} within {timeout_s} s")
}

pub fn fleet(data_dir: &Path, command: FleetCommand) -> Result<()> {
    match command {
        FleetCommand::Publish { skill } => {
            let (skill_id, version) = skill.split_once('@').context("expected SKILL@VERSION")?;
            let version: u32 = version
                .parse()
                .with_context(|| format!("version {version:?}"))?;
            let mut bank = Bank::open(&data_dir.join(BANK_FILE))?;
            let s = fmimic_cloud::service::publish_without_validation(
                &mut bank,
                skill_id,
                version,
                crate::now_unix_ms(),
            )?;
            println!("{}@{} published", s.skill_id, s.version);
            Ok(())
        }
        FleetCommand::Bench { command } => crate::fleet_bench::bench(command),
        FleetCommand::Status { bus, name } => {
            let keys = Keys::new(&bus.prefix)?;
            let session = open_session(&bus, "edge")?;
            let key = keys.cloud_status(&name)?;
            let mut answered = false;
            for _ in 0..50 {
                let replies = session
                    .get(&key)
                    .timeout(Duration::from_secs(5))
                    .wait()
                    .map_err(|e| anyhow::anyhow!("querying {key}: {e}"))?;
                if let Ok(reply) = replies.recv() {
                    let sample = reply
                        .result()
                        .map_err(|e| anyhow::anyhow!("{:?}", e.payload().to_bytes()))?;
                    println!("{}", String::from_utf8_lossy(&sample.payload().to_bytes()));
                    answered = true;
                    break;
                }
                std::thread::sleep(Duration::from_millis(100));
            }
            if !answered {
                bail!("no cloud {name} answered on {key}");
            }
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn the_default_config_files_parse_and_say_what_they_should() {
        for (role, mode) in [("cloud", "peer"), ("edge", "peer"), ("router", "router")] {
            let file = default_config_file(role);
            let config = zenoh::Config::from_file(&file)
                .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
            let json = format!("{config}");
            assert!(
                json.contains(&format!("\"mode\":\"{mode}\"")),
                "{role}: {json}"
            );
            assert!(
                config.get_json("scouting/multicast/enabled").unwrap() == "false",
                "{role}: multicast scouting must be off"
            );
        }
        let cloud = zenoh::Config::from_file(default_config_file("cloud")).unwrap();
        assert_eq!(
            cloud.get_json("listen/endpoints").unwrap(),
            r#"["tcp/127.0.0.1:7447"]"#
        );
    }

    #[test]
    fn unknown_fields_in_a_config_file_are_refused() {
        let dir = std::env::temp_dir().join(format!("fmimic-zcfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("bad.json5");
        std::fs::write(&file, "{ mode: \"peer\", lisen: { endpoints: [] } }").unwrap();
        assert!(zenoh::Config::from_file(&file).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn overrides_replace_the_file_settings() {
        let bus = BusArgs {
            mode: Some(Mode::Client),
            connect: vec!["tcp/127.0.0.1:7999".into()],
            ..BusArgs::default()
        };
        let c = zenoh_config(&bus, "cloud").unwrap();
        assert_eq!(c.get_json("mode").unwrap(), "\"client\"");
        assert_eq!(
            c.get_json("connect/endpoints").unwrap(),
            r#"["tcp/127.0.0.1:7999"]"#
        );
    }
}
