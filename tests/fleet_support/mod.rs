//! Shared pieces of the fleet tests: child processes (killed on drop, stdout "ready" awaited
//! under a timeout), free ports, a learned skill in a bank, polling under a deadline.

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

pub const START_TIMEOUT: Duration = Duration::from_secs(90);

/// A loopback port nobody listens on, never the same twice in this process: the tests of one
/// binary run in parallel, and the OS may hand a just-released port 0 to the next caller.
pub fn free_port() -> u16 {
    static GIVEN: std::sync::Mutex<Vec<u16>> = std::sync::Mutex::new(Vec::new());
    let mut given = GIVEN.lock().unwrap_or_else(|p| p.into_inner());
    loop {
        let port = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        if !given.contains(&port) {
            given.push(port);
            return port;
        }
    }
}

pub fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// A child process, killed on drop; its stderr goes to a log file.
pub struct Proc {
    pub name: String,
    child: Child,
    pub log: PathBuf,
}

impl Proc {
    /// Starts `cmd` and waits until it prints a line starting with "ready".
    pub fn start(name: &str, mut cmd: Command, dir: &Path) -> Self {
        let log = dir.join(format!("{name}.log"));
        let stderr = std::fs::File::create(&log).unwrap();
        let mut child = cmd
            .stdout(Stdio::piped())
            .stderr(stderr)
            .stdin(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name}: {e}"));
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut proc = Self {
            name: name.to_owned(),
            child,
            log,
        };
        let deadline = Instant::now() + START_TIMEOUT;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(line) if line.starts_with("ready") => return proc,
                Ok(_) => {}
                Err(_) => {
                    let status = proc.child.try_wait().ok().flatten();
                    let log = std::fs::read_to_string(&proc.log).unwrap_or_default();
                    proc.kill();
                    panic!("{name} did not become ready ({status:?}):\n{log}");
                }
            }
        }
    }

    pub fn alive(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    pub fn kill(&mut self) {
        self.child.kill().ok();
        self.child.wait().ok();
    }

    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

pub fn fmimic(data: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fmimic"));
    c.arg("--data").arg(data);
    c
}

pub fn router(dir: &Path, port: u16) -> Proc {
    let mut c = fmimic(dir);
    c.args(["router", "--listen", &endpoint(port)]);
    Proc::start("router", c, dir)
}

pub fn cloud(dir: &Path, data: &Path, router_port: u16, extra: &[&str]) -> Proc {
    let mut c = fmimic(data);
    c.args([
        "serve",
        "cloud",
        "--mode",
        "client",
        "--connect",
        &endpoint(router_port),
    ])
    .args(extra);
    Proc::start("cloud", c, dir)
}

pub fn bridge(dir: &Path, robot: &str, router_port: u16) -> Proc {
    let mut c = fmimic::env::python_module("fmimic_sim.bridge");
    c.args([
        "--robot",
        robot,
        "--mode",
        "client",
        "--connect",
        &endpoint(router_port),
        "--noise-mm",
        "0",
        "--noise-deg",
        "0",
    ]);
    Proc::start(&format!("bridge-{robot}"), c, dir)
}

pub fn edge(dir: &Path, data: &Path, robot: &str, router_port: u16) -> Proc {
    let mut c = fmimic(data);
    c.args([
        "serve",
        "edge",
        "--robot",
        robot,
        "--mode",
        "client",
        "--connect",
        &endpoint(router_port),
    ]);
    Proc::start(&format!("edge-{robot}"), c, dir)
}

pub fn client_session(router_port: u16) -> zenoh::Session {
    use zenoh::Wait;
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"client\"").unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    c.insert_json5(
        "connect/endpoints",
        &format!("[\"{}\"]", endpoint(router_port)),
    )
    .unwrap();
    zenoh::open(c).wait().unwrap()
}

/// Polls `f` until it returns `Some` or `timeout` passes.
pub fn wait_for<T>(what: &str, timeout: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "fmimic-{name}-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos()
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Records a pick-up-cup demo with the sim's demonstrator and learns its skills (the path of
/// `fmimic learn`); returns what was learned.
pub fn learn_pick_up_cup(dir: &Path) -> fmimic_cloud::learner::LearnedTask {
    let demo = dir.join("pick_up_cup.mcap");
    let out = fmimic::env::python_module("fmimic_sim")
        .args([
            "record",
            "--task",
            "pick_up_cup",
            "--variant",
            "seen",
            "--seed",
            "0",
        ])
        .arg("--out")
        .arg(&demo)
        .args(["--width", "320", "--height", "240", "--fps", "10"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "recording failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let reasoner = fmimic_cloud::reasoner::OfflineReasoner::default();
    fmimic::learn::learn_demos(&[demo], None, &reasoner)
        .unwrap()
        .0
}

/// Stores a learned task in the bank at `data` (plan and candidate skills); returns the
/// skills' (id, version).
pub fn store_learned(
    data: &Path,
    learned: &fmimic_cloud::learner::LearnedTask,
) -> Vec<(String, u32)> {
    let mut bank = fmimic_cloud::bank::Bank::open(&data.join("bank.sqlite")).unwrap();
    bank.insert_plan(&learned.plan).unwrap();
    learned
        .skills
        .iter()
        .map(|s| {
            let stored = bank
                .insert_skill(&s.skill_id, s.content.clone(), &s.meshes, 1)
                .unwrap();
            (stored.skill_id, stored.version)
        })
        .collect()
}

pub fn publish(data: &Path, skills: &[(String, u32)]) {
    let mut bank = fmimic_cloud::bank::Bank::open(&data.join("bank.sqlite")).unwrap();
    for (id, v) in skills {
        fmimic_cloud::service::publish_without_validation(&mut bank, id, *v, 2).unwrap();
    }
}

/// The edge cache of `robot` under `data`, opened read-side.
pub fn edge_cache(data: &Path, robot: &str) -> Option<fmimic_edge::agent::SkillCache> {
    let path = data.join("edge").join(format!("{robot}.sqlite"));
    path.exists()
        .then(|| fmimic_edge::agent::SkillCache::open(&path).ok())
        .flatten()
}
