//! `ZenohRobot` against a real `python -m fmimic_sim.bridge` child process on loopback, and
//! against a misbehaving in-process bridge (garbage, foreign and mismatched replies). Every wait
//! has a timeout; the child is killed on drop.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use fmimic_edge::robot::{ErrorCode, Robot, RobotError, Variant, ZenohRobot, ZenohRobotTimeouts};
use fmimic_shared::protocol::{Keys, RobotReply, RobotRequest, RobotResponse, decode, encode};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use zenoh::Wait;

const TIMEOUT: Duration = Duration::from_secs(30);

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("FMIMIC_PYTHON").filter(|v| !v.is_empty()) {
        return p.into();
    }
    let cache = std::env::var_os("FMIMIC_CACHE")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(std::env::var_os("HOME").unwrap()).join(".cache/fmimic"));
    cache.join("venv/bin/python")
}

/// A bridge child process, killed on drop.
struct Bridge {
    child: Child,
    endpoint: String,
}

impl Bridge {
    fn start(robot: &str) -> Self {
        let port = free_port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let sim = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../sim");
        let mut child = Command::new(python())
            .args([
                "-m",
                "fmimic_sim.bridge",
                "--robot",
                robot,
                "--listen",
                &endpoint,
            ])
            .env("PYTHONPATH", sim)
            .env("MUJOCO_GL", "osmesa")
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start the bridge (run infra/setup.sh for the venv)");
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
        let bridge = Self { child, endpoint };
        let deadline = Instant::now() + TIMEOUT;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(line) if line.starts_with("ready") => return bridge,
                Ok(_) => {}
                Err(e) => panic!("bridge did not become ready: {e}"),
            }
        }
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        self.child.kill().ok();
        self.child.wait().ok();
    }
}

fn session(connect: &[String], listen: &[String]) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    c.insert_json5(
        "connect/endpoints",
        &serde_json::to_string(connect).unwrap(),
    )
    .unwrap();
    c.insert_json5("listen/endpoints", &serde_json::to_string(listen).unwrap())
        .unwrap();
    zenoh::open(c).wait().unwrap()
}

fn fingers_down(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

#[test]
fn drives_the_sim_bridge_and_maps_its_errors() {
    let bridge = Bridge::start("zr1");
    let s = session(std::slice::from_ref(&bridge.endpoint), &[]);
    let mut robot =
        ZenohRobot::new(s, &Keys::default(), "zr1", ZenohRobotTimeouts::default()).unwrap();
    robot.wait_for_bridge(TIMEOUT).unwrap();
    assert_eq!(robot.name(), "zr1");

    // Before any reset the bridge refuses with not_reset: an error value, not a hang.
    match robot.observe() {
        Err(RobotError::Refused { code, command, .. }) => {
            assert_eq!(code, ErrorCode::NotReset);
            assert_eq!(command, "observe");
        }
        other => panic!("expected not_reset, got {other:?}"),
    }
    match robot.reset("no_such_task", Variant::Seen, 1) {
        Err(RobotError::Refused { code, .. }) => assert_eq!(code, ErrorCode::UnknownTask),
        other => panic!("expected unknown_task, got {other:?}"),
    }

    let obs = robot.reset("pick_up_cup", Variant::Seen, 3).unwrap();
    assert!(obs.objects.iter().any(|o| o.name == "cup"), "{obs:?}");

    // A reachable pose is reached within the bridge's 5 mm.
    let goal = fingers_down(0.05, -0.05, 0.25);
    let m = robot.move_to(&goal, 0.3, 2.0).unwrap();
    assert!(m.reached);
    let err = (m.observation.gripper.world_from_gripper.translation.vector
        - goal.translation.vector)
        .norm();
    assert!(err < 0.005, "{err} m from the goal");

    let m = robot.set_gripper(0.02, 20.0).unwrap();
    assert!((m.observation.gripper.width_m - 0.02).abs() < 0.003);

    let m = robot
        .move_until_contact(&Vector3::new(0.0, 0.0, -1.0), 0.24, 0.1, 3.0)
        .unwrap();
    assert!(m.reached && m.in_contact, "{m:?}");
    assert!(m.observation.gripper.world_from_gripper.translation.z < 0.05);

    assert!(!robot.query_success().unwrap());

    // Out of the workspace: refused with its code, and the bridge keeps serving.
    match robot.move_to(&fingers_down(3.0, 0.0, 0.2), 0.2, 1.0) {
        Err(RobotError::Refused { code, .. }) => assert_eq!(code, ErrorCode::OutOfWorkspace),
        other => panic!("expected out_of_workspace, got {other:?}"),
    }
    assert!(robot.observe().is_ok());
}

#[test]
fn a_missing_bridge_times_out_as_unreachable() {
    let s = session(&[], &[]);
    let timeouts = ZenohRobotTimeouts {
        query: Duration::from_millis(300),
        motion: Duration::from_millis(300),
    };
    let mut robot = ZenohRobot::new(s, &Keys::default(), "nobody", timeouts).unwrap();
    let started = Instant::now();
    match robot.observe() {
        Err(RobotError::Unreachable { robot, .. }) => assert_eq!(robot, "nobody"),
        other => panic!("expected unreachable, got {other:?}"),
    }
    assert!(started.elapsed() < TIMEOUT);
    assert!(matches!(
        robot.wait_for_bridge(Duration::from_millis(800)),
        Err(RobotError::Unreachable { .. })
    ));
    assert!(ZenohRobot::new(session(&[], &[]), &Keys::default(), "a/*", timeouts).is_err());
}

/// An in-process "bridge" that answers each request in a scripted wrong way.
#[test]
fn bad_foreign_and_mismatched_replies_are_refused() {
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let server = session(&[], std::slice::from_ref(&endpoint));
    let key = Keys::default().robot("liar", "command").unwrap();
    let queryable = server.declare_queryable(&key).wait().unwrap();
    let handle = std::thread::spawn(move || {
        for round in 0..3 {
            let query = queryable.recv_timeout(TIMEOUT).unwrap().expect("a query");
            let request: RobotRequest =
                decode(&query.payload().unwrap().to_bytes()).expect("a valid request");
            let reply = match round {
                0 => b"\xff\x00 not cbor".to_vec(),
                1 => encode(&RobotReply {
                    schema_version: 1,
                    request_id: request.request_id.wrapping_add(7),
                    response: RobotResponse::Success { success: true },
                })
                .unwrap(),
                _ => encode(&RobotReply {
                    schema_version: 1,
                    request_id: request.request_id,
                    response: RobotResponse::Success { success: true },
                })
                .unwrap(),
            };
            query.reply(query.key_expr().clone(), reply).wait().unwrap();
        }
    });
    let client = session(std::slice::from_ref(&endpoint), &[]);
    let timeouts = ZenohRobotTimeouts {
        query: Duration::from_secs(5),
        motion: Duration::from_secs(5),
    };
    let mut robot = ZenohRobot::new(client, &Keys::default(), "liar", timeouts).unwrap();
    // The route may take a moment to appear: retry only while nothing answers at all.
    let deadline = Instant::now() + TIMEOUT;
    let first = loop {
        match robot.observe() {
            Err(RobotError::Unreachable { .. }) if Instant::now() < deadline => continue,
            other => break other,
        }
    };
    match first {
        Err(RobotError::BadReply { reason, .. }) => assert!(reason.contains("CBOR"), "{reason}"),
        other => panic!("expected a bad reply, got {other:?}"),
    }
    match robot.observe() {
        Err(RobotError::BadReply { reason, .. }) => {
            assert!(reason.contains("while waiting for"), "{reason}")
        }
        other => panic!("expected a mismatched reply, got {other:?}"),
    }
    // The right id, but an answer to another command.
    match robot.observe() {
        Err(RobotError::BadReply { reason, .. }) => {
            assert!(reason.contains("does not answer observe"), "{reason}")
        }
        other => panic!("expected a wrong response kind, got {other:?}"),
    }
    handle.join().unwrap();
}
