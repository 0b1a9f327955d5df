//! [`Robot`] over Zenoh: each command is one query to the bridge's `<p>/robot/<robot>/command`
//! queryable (docs/PROTOCOL.md "Robot bridge"), with its own request id and timeout; the reply
//! is decoded, validated and matched to the request before it is believed.

use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Vector3};
use zenoh::Wait;
use zenoh::query::{ConsolidationMode, QueryTarget};

use fmimic_shared::protocol::keys::robot_op;
use fmimic_shared::protocol::{
    Keys, RobotCommand, RobotReply, RobotRequest, RobotResponse, decode, encode,
};
use fmimic_shared::validate::SCHEMA_VERSION;

use super::{Motion, ObjectBox, Observation, Robot, RobotError, Variant};

/// Timeouts of a [`ZenohRobot`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZenohRobotTimeouts {
    /// Commands that return at once (observe, query_success).
    pub query: Duration,
    /// Commands that simulate or drive motion (reset, move_to, move_until_contact,
    /// set_gripper): the bridge simulates up to 30 s of motion per command.
    pub motion: Duration,
}

impl Default for ZenohRobotTimeouts {
    fn default() -> Self {
        Self {
            query: Duration::from_secs(10),
            motion: Duration::from_secs(120),
        }
    }
}

/// A robot bridge reached over a Zenoh session.
#[derive(Debug)]
pub struct ZenohRobot {
    session: zenoh::Session,
    robot: String,
    command_key: String,
    timeouts: ZenohRobotTimeouts,
    next_request_id: u64,
}

fn command_name(c: &RobotCommand) -> &'static str {
    match c {
        RobotCommand::Reset { .. } => "reset",
        RobotCommand::Observe => "observe",
        RobotCommand::MoveTo { .. } => "move_to",
        RobotCommand::MoveUntilContact { .. } => "move_until_contact",
        RobotCommand::SetGripper { .. } => "set_gripper",
        RobotCommand::QuerySuccess => "query_success",
        RobotCommand::ObjectBoxes => "object_boxes",
    }
}

impl ZenohRobot {
    /// A client of robot `robot`'s bridge on `session`. Sends nothing yet: see
    /// [`ZenohRobot::wait_for_bridge`].
    pub fn new(
        session: zenoh::Session,
        keys: &Keys,
        robot: &str,
        timeouts: ZenohRobotTimeouts,
    ) -> Result<Self, RobotError> {
        let command_key =
            keys.robot(robot, robot_op::COMMAND)
                .map_err(|e| RobotError::Unreachable {
                    robot: robot.to_owned(),
                    command: "connect",
                    reason: e.to_string(),
                })?;
        // Request ids start at a time-derived value, so replies to an earlier client of the
        // same bridge (a restarted agent) are not mistaken for ours.
        let next_request_id = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(1, |d| d.as_nanos() as u64 | 1);
        Ok(Self {
            session,
            robot: robot.to_owned(),
            command_key,
            timeouts,
            next_request_id,
        })
    }

    /// Waits until the bridge answers (any reply, an error one included: it proves the route),
    /// probing with `observe` until `timeout` has passed.
    pub fn wait_for_bridge(&mut self, timeout: Duration) -> Result<(), RobotError> {
        let deadline = Instant::now() + timeout;
        loop {
            let probe = self.timeouts.query.min(Duration::from_millis(500));
            match self.call_with_timeout(RobotCommand::Observe, probe) {
                Ok(_) | Err(RobotError::Refused { .. }) => return Ok(()),
                Err(e @ RobotError::BadReply { .. }) => return Err(e),
                Err(e @ RobotError::Unreachable { .. }) => {
                    if Instant::now() >= deadline {
                        return Err(e);
                    }
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
        }
    }

    fn call(&mut self, command: RobotCommand) -> Result<RobotResponse, RobotError> {
        let timeout = match command {
            RobotCommand::Observe | RobotCommand::QuerySuccess | RobotCommand::ObjectBoxes => {
                self.timeouts.query
            }
            _ => self.timeouts.motion,
        };
        self.call_with_timeout(command, timeout)
    }

    fn call_with_timeout(
        &mut self,
        command: RobotCommand,
        timeout: Duration,
    ) -> Result<RobotResponse, RobotError> {
        let name = command_name(&command);
        let request_id = self.next_request_id;
        self.next_request_id = self.next_request_id.wrapping_add(1);
        let unreachable = |reason: String| RobotError::Unreachable {
            robot: self.robot.clone(),
            command: name,
            reason,
        };
        let bad = |reason: String| RobotError::BadReply {
            robot: self.robot.clone(),
            command: name,
            reason,
        };
        let request = RobotRequest {
            schema_version: SCHEMA_VERSION,
            request_id,
            command,
        };
        let payload = encode(&request).map_err(|e| RobotError::Refused {
            robot: self.robot.clone(),
            command: name,
            code: super::ErrorCode::BadRequest,
            message: format!("not sent: {e}"),
        })?;
        let replies = self
            .session
            .get(&self.command_key)
            .payload(payload)
            .target(QueryTarget::BestMatching)
            .consolidation(ConsolidationMode::None)
            .timeout(timeout)
            .wait()
            .map_err(|e| unreachable(format!("query failed: {e}")))?;
        // One bridge serves a robot; take the first reply that answers this request.
        let deadline = Instant::now() + timeout + Duration::from_millis(200);
        let mut last_problem = None;
        loop {
            let reply = match replies.recv_deadline(deadline) {
                Ok(Some(reply)) => reply,
                // The channel closes when the query times out or every replier has answered.
                Ok(None) | Err(_) => break,
            };
            let sample = match reply.result() {
                Ok(sample) => sample,
                Err(e) => {
                    let text = e.payload().to_bytes();
                    last_problem = Some(bad(format!(
                        "Zenoh error reply: {}",
                        String::from_utf8_lossy(&text)
                    )));
                    continue;
                }
            };
            let bytes = sample.payload().to_bytes();
            let reply: RobotReply = match decode(&bytes) {
                Ok(r) => r,
                Err(e) => {
                    last_problem = Some(bad(e.to_string()));
                    continue;
                }
            };
            if reply.request_id != request_id {
                // A bridge that could not read the request id answers with 0.
                if let (0, RobotResponse::Error(e)) = (reply.request_id, &reply.response) {
                    return Err(RobotError::Refused {
                        robot: self.robot.clone(),
                        command: name,
                        code: e.code,
                        message: e.message.clone(),
                    });
                }
                last_problem = Some(bad(format!(
                    "reply to request {} while waiting for {request_id}",
                    reply.request_id
                )));
                continue;
            }
            return match reply.response {
                RobotResponse::Error(e) => Err(RobotError::Refused {
                    robot: self.robot.clone(),
                    command: name,
                    code: e.code,
                    message: e.message,
                }),
                response => Ok(response),
            };
        }
        Err(last_problem.unwrap_or_else(|| {
            unreachable(format!(
                "no reply on {} within {:.1} s",
                self.command_key,
                timeout.as_secs_f64()
            ))
        }))
    }
}

impl Robot for ZenohRobot {
    fn name(&self) -> &str {
        &self.robot
    }

    fn reset(
        &mut self,
        task: &str,
        variant: Variant,
        seed: u64,
    ) -> Result<Observation, RobotError> {
        let r = self.call(RobotCommand::Reset {
            task: task.to_owned(),
            variant,
            seed,
        })?;
        super::expect_observation(&self.robot, "reset", r)
    }

    fn observe(&mut self) -> Result<Observation, RobotError> {
        let r = self.call(RobotCommand::Observe)?;
        super::expect_observation(&self.robot, "observe", r)
    }

    fn move_to(
        &mut self,
        world_from_gripper: &Isometry3<f64>,
        max_linear_speed_m_s: f64,
        max_angular_speed_rad_s: f64,
    ) -> Result<Motion, RobotError> {
        let r = self.call(RobotCommand::MoveTo {
            world_from_gripper: *world_from_gripper,
            max_linear_speed_m_s,
            max_angular_speed_rad_s,
        })?;
        super::expect_motion(&self.robot, "move_to", r)
    }

    fn move_until_contact(
        &mut self,
        direction_in_world: &Vector3<f64>,
        max_distance_m: f64,
        speed_m_s: f64,
        force_threshold_n: f64,
    ) -> Result<Motion, RobotError> {
        let r = self.call(RobotCommand::MoveUntilContact {
            direction_in_world: [
                direction_in_world.x,
                direction_in_world.y,
                direction_in_world.z,
            ],
            max_distance_m,
            speed_m_s,
            force_threshold_n,
        })?;
        super::expect_motion(&self.robot, "move_until_contact", r)
    }

    fn set_gripper(&mut self, width_m: f64, max_force_n: f64) -> Result<Motion, RobotError> {
        let r = self.call(RobotCommand::SetGripper {
            width_m,
            max_force_n,
        })?;
        super::expect_motion(&self.robot, "set_gripper", r)
    }

    fn query_success(&mut self) -> Result<bool, RobotError> {
        let r = self.call(RobotCommand::QuerySuccess)?;
        super::expect_success(&self.robot, "query_success", r)
    }

    fn object_boxes(&mut self) -> Result<Vec<ObjectBox>, RobotError> {
        let r = self.call(RobotCommand::ObjectBoxes)?;
        super::expect_object_boxes(&self.robot, "object_boxes", r)
    }
}
