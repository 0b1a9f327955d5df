//! A [`Robot`] over a child process's pipes: the sim bridge's `--stdio` mode
//! (`python -m fmimic_sim.bridge --stdio`), frames of a u32 little-endian length then a CBOR
//! `RobotRequest` / `RobotReply`. For running the executor against the real simulator without
//! Zenoh. Every reply is awaited under a timeout; the child is killed when the robot is dropped.

use std::io::{Read, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::Duration;

use nalgebra::{Isometry3, Vector3};

use fmimic_shared::protocol::{
    self, MAX_MESSAGE_BYTES, RobotCommand, RobotReply, RobotRequest, RobotResponse,
};
use fmimic_shared::validate::SCHEMA_VERSION;

use super::{Motion, ObjectBox, Observation, Robot, RobotError, Variant};

/// A robot bridge running as a child process, spoken to over its stdin / stdout.
#[derive(Debug)]
pub struct StdioRobot {
    name: String,
    child: Child,
    stdin: Option<ChildStdin>,
    replies: Receiver<Result<Vec<u8>, String>>,
    next_request_id: u64,
    timeout: Duration,
}

impl StdioRobot {
    /// Starts `command` (which must speak the stdio bridge protocol on its pipes; its stderr is
    /// inherited) as robot `name`, waiting at most `timeout` for each reply.
    pub fn spawn(name: &str, mut command: Command, timeout: Duration) -> Result<Self, RobotError> {
        let mut child = command
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|e| RobotError::Unreachable {
                robot: name.to_owned(),
                command: "spawn",
                reason: format!("starting the bridge process: {e}"),
            })?;
        let (stdin, stdout) = match (child.stdin.take(), child.stdout.take()) {
            (Some(i), Some(o)) => (i, o),
            _ => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(RobotError::Unreachable {
                    robot: name.to_owned(),
                    command: "spawn",
                    reason: "the bridge process has no pipes".into(),
                });
            }
        };
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            let mut stdout = stdout;
            loop {
                let frame = read_frame(&mut stdout);
                let end = frame.is_err();
                if tx.send(frame).is_err() || end {
                    break;
                }
            }
        });
        Ok(Self {
            name: name.to_owned(),
            child,
            stdin: Some(stdin),
            replies: rx,
            next_request_id: 1,
            timeout,
        })
    }

    fn call(
        &mut self,
        command_name: &'static str,
        command: RobotCommand,
    ) -> Result<RobotResponse, RobotError> {
        let request_id = self.next_request_id;
        self.next_request_id += 1;
        let request = RobotRequest {
            schema_version: SCHEMA_VERSION,
            request_id,
            command,
        };
        let refused = |reason: String| RobotError::Refused {
            robot: self.name.clone(),
            command: command_name,
            code: protocol::ErrorCode::BadRequest,
            message: reason,
        };
        let bytes = protocol::encode(&request).map_err(|e| refused(e.to_string()))?;
        let unreachable = |reason: String| RobotError::Unreachable {
            robot: self.name.clone(),
            command: command_name,
            reason,
        };
        let stdin = self
            .stdin
            .as_mut()
            .ok_or_else(|| unreachable("the bridge's stdin is closed".into()))?;
        let len = u32::try_from(bytes.len()).map_err(|_| unreachable("request too long".into()))?;
        stdin
            .write_all(&len.to_le_bytes())
            .and_then(|()| stdin.write_all(&bytes))
            .and_then(|()| stdin.flush())
            .map_err(|e| unreachable(format!("writing the request: {e}")))?;
        let frame = match self.replies.recv_timeout(self.timeout) {
            Ok(Ok(frame)) => frame,
            Ok(Err(reason)) => return Err(unreachable(reason)),
            Err(RecvTimeoutError::Timeout) => {
                return Err(unreachable(format!(
                    "no reply within {:.1} s",
                    self.timeout.as_secs_f64()
                )));
            }
            Err(RecvTimeoutError::Disconnected) => {
                return Err(unreachable("the bridge process ended".into()));
            }
        };
        let bad = |reason: String| RobotError::BadReply {
            robot: self.name.clone(),
            command: command_name,
            reason,
        };
        let reply: RobotReply = protocol::decode(&frame).map_err(|e| bad(e.to_string()))?;
        if reply.request_id != request_id {
            return Err(bad(format!(
                "reply to request {} while waiting for {request_id}",
                reply.request_id
            )));
        }
        match reply.response {
            RobotResponse::Error(e) => Err(RobotError::Refused {
                robot: self.name.clone(),
                command: command_name,
                code: e.code,
                message: e.message,
            }),
            other => Ok(other),
        }
    }

    fn observation(
        &mut self,
        command_name: &'static str,
        command: RobotCommand,
    ) -> Result<Observation, RobotError> {
        let response = self.call(command_name, command)?;
        super::expect_observation(&self.name, command_name, response)
    }

    fn motion(
        &mut self,
        command_name: &'static str,
        command: RobotCommand,
    ) -> Result<Motion, RobotError> {
        let response = self.call(command_name, command)?;
        super::expect_motion(&self.name, command_name, response)
    }
}

/// One length-prefixed frame, bounded by the protocol's largest message.
fn read_frame(r: &mut impl Read) -> Result<Vec<u8>, String> {
    let mut header = [0u8; 4];
    r.read_exact(&mut header)
        .map_err(|e| format!("the bridge closed its output ({e})"))?;
    let n = u32::from_le_bytes(header) as usize;
    if n > MAX_MESSAGE_BYTES {
        return Err(format!(
            "reply frame of {n} bytes exceeds {MAX_MESSAGE_BYTES}"
        ));
    }
    let mut buf = vec![0u8; n];
    r.read_exact(&mut buf)
        .map_err(|e| format!("the bridge ended inside a {n}-byte frame ({e})"))?;
    Ok(buf)
}

impl Drop for StdioRobot {
    fn drop(&mut self) {
        // Closing stdin ends a well-behaved bridge; kill it in any case.
        self.stdin = None;
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Robot for StdioRobot {
    fn name(&self) -> &str {
        &self.name
    }

    fn reset(
        &mut self,
        task: &str,
        variant: Variant,
        seed: u64,
    ) -> Result<Observation, RobotError> {
        self.observation(
            "reset",
            RobotCommand::Reset {
                task: task.to_owned(),
                variant,
                seed,
            },
        )
    }

    fn observe(&mut self) -> Result<Observation, RobotError> {
        self.observation("observe", RobotCommand::Observe)
    }

    fn move_to(
        &mut self,
        world_from_gripper: &Isometry3<f64>,
        max_linear_speed_m_s: f64,
        max_angular_speed_rad_s: f64,
    ) -> Result<Motion, RobotError> {
        self.motion(
            "move_to",
            RobotCommand::MoveTo {
                world_from_gripper: *world_from_gripper,
                max_linear_speed_m_s,
                max_angular_speed_rad_s,
            },
        )
    }

    fn move_until_contact(
        &mut self,
        direction_in_world: &Vector3<f64>,
        max_distance_m: f64,
        speed_m_s: f64,
        force_threshold_n: f64,
    ) -> Result<Motion, RobotError> {
        self.motion(
            "move_until_contact",
            RobotCommand::MoveUntilContact {
                direction_in_world: [
                    direction_in_world.x,
                    direction_in_world.y,
                    direction_in_world.z,
                ],
                max_distance_m,
                speed_m_s,
                force_threshold_n,
            },
        )
    }

    fn set_gripper(&mut self, width_m: f64, max_force_n: f64) -> Result<Motion, RobotError> {
        self.motion(
            "set_gripper",
            RobotCommand::SetGripper {
                width_m,
                max_force_n,
            },
        )
    }

    fn query_success(&mut self) -> Result<bool, RobotError> {
        let response = self.call("query_success", RobotCommand::QuerySuccess)?;
        super::expect_success(&self.name, "query_success", response)
    }

    fn object_boxes(&mut self) -> Result<Vec<ObjectBox>, RobotError> {
        let response = self.call("object_boxes", RobotCommand::ObjectBoxes)?;
        super::expect_object_boxes(&self.name, "object_boxes", response)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn a_process_that_answers_nothing_times_out() {
        let mut cmd = Command::new("sleep");
        cmd.arg("30");
        let mut robot = StdioRobot::spawn("mute", cmd, Duration::from_millis(200)).unwrap();
        match robot.observe() {
            Err(RobotError::Unreachable { reason, .. }) => assert!(reason.contains("no reply")),
            other => panic!("expected a timeout, got {other:?}"),
        }
    }

    #[test]
    fn a_process_that_exits_is_unreachable() {
        let cmd = Command::new("true");
        let mut robot = StdioRobot::spawn("gone", cmd, Duration::from_secs(5)).unwrap();
        assert!(matches!(
            robot.observe(),
            Err(RobotError::Unreachable { .. })
        ));
    }

    #[test]
    fn garbage_replies_are_bad_replies() {
        // `printf` writes a well-framed reply of 3 garbage bytes.
        let mut cmd = Command::new("sh");
        cmd.args(["-c", "printf '\\003\\000\\000\\000abc'; sleep 5"]);
        let mut robot = StdioRobot::spawn("garbled", cmd, Duration::from_secs(5)).unwrap();
        assert!(matches!(robot.observe(), Err(RobotError::BadReply { .. })));
    }
}
