//! The robot an edge agent drives: one trait over the robot bridge's commands
//! (`<p>/robot/<robot>/command`, messages in `fmimic_shared::protocol::messages::robot`), so
//! the executor does not care whether the bridge is reached over Zenoh or lives in-process.

mod object_boxes;
mod stdio_robot;

use nalgebra::{Isometry3, Vector3};
use thiserror::Error;

use fmimic_shared::protocol::messages::robot::RobotResponse;

pub use fmimic_shared::protocol::messages::robot::{
    ErrorCode, GripperState, ObjectBox, Observation, ObservedObject, RemoteError, Variant,
};
pub use object_boxes::{perceived_properties, properties_of_boxes};
pub use stdio_robot::StdioRobot;

/// What a motion command reports back.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    /// Whether the commanded pose (or contact) was reached within the bridge's tolerances.
    pub reached: bool,
    pub in_contact: bool,
    pub observation: Observation,
}

#[derive(Debug, Error)]
pub enum RobotError {
    /// The bridge refused the command (bad request, out of workspace, not reset, …).
    #[error("robot {robot} refused {command}: {code:?}: {message}")]
    Refused {
        robot: String,
        command: &'static str,
        code: ErrorCode,
        message: String,
    },
    /// No reply within the timeout, or the transport failed.
    #[error("robot {robot} unreachable during {command}: {reason}")]
    Unreachable {
        robot: String,
        command: &'static str,
        reason: String,
    },
    /// A reply that does not decode, fails validation, or answers another request.
    #[error("robot {robot} sent a bad reply to {command}: {reason}")]
    BadReply {
        robot: String,
        command: &'static str,
        reason: String,
    },
}

/// One robot, driven one command at a time.
pub trait Robot: Send {
    /// The robot's name (a key segment).
    fn name(&self) -> &str;
    /// Resets the simulated scene (a sim bridge only; a real robot refuses).
    fn reset(&mut self, task: &str, variant: Variant, seed: u64)
    -> Result<Observation, RobotError>;
    /// Perceived object poses (with the bridge's perception noise) and the gripper state.
    fn observe(&mut self) -> Result<Observation, RobotError>;
    /// Moves the gripper to a pose within speed limits.
    fn move_to(
        &mut self,
        world_from_gripper: &Isometry3<f64>,
        max_linear_speed_m_s: f64,
        max_angular_speed_rad_s: f64,
    ) -> Result<Motion, RobotError>;
    /// Moves along a direction until the wrist force exceeds a threshold or the distance is
    /// covered.
    fn move_until_contact(
        &mut self,
        direction_in_world: &Vector3<f64>,
        max_distance_m: f64,
        speed_m_s: f64,
        force_threshold_n: f64,
    ) -> Result<Motion, RobotError>;
    fn set_gripper(&mut self, width_m: f64, max_force_n: f64) -> Result<Motion, RobotError>;
    /// The task's success predicate (a sim bridge only: ground truth for evaluation).
    fn query_success(&mut self) -> Result<bool, RobotError>;
    /// The bounding box of each perceived object. A robot without that perception reports
    /// none; a bridge that predates the command refuses it (see [`perceived_properties`]).
    fn object_boxes(&mut self) -> Result<Vec<ObjectBox>, RobotError> {
        Ok(Vec::new())
    }
}

/// The reply to a command that answers with an observation (reset, observe).
pub(crate) fn expect_observation(
    robot: &str,
    command: &'static str,
    response: RobotResponse,
) -> Result<Observation, RobotError> {
    match response {
        RobotResponse::Observation(o) => Ok(o),
        other => Err(unexpected_reply(robot, command, &other)),
    }
}

/// The reply to a motion command (move_to, move_until_contact, set_gripper).
pub(crate) fn expect_motion(
    robot: &str,
    command: &'static str,
    response: RobotResponse,
) -> Result<Motion, RobotError> {
    match response {
        RobotResponse::Motion {
            reached,
            in_contact,
            observation,
        } => Ok(Motion {
            reached,
            in_contact,
            observation,
        }),
        other => Err(unexpected_reply(robot, command, &other)),
    }
}

/// The reply to query_success.
pub(crate) fn expect_success(
    robot: &str,
    command: &'static str,
    response: RobotResponse,
) -> Result<bool, RobotError> {
    match response {
        RobotResponse::Success { success } => Ok(success),
        other => Err(unexpected_reply(robot, command, &other)),
    }
}

/// The reply to object_boxes.
pub(crate) fn expect_object_boxes(
    robot: &str,
    command: &'static str,
    response: RobotResponse,
) -> Result<Vec<ObjectBox>, RobotError> {
    match response {
        RobotResponse::ObjectBoxes { objects } => Ok(objects),
        other => Err(unexpected_reply(robot, command, &other)),
    }
}

/// A well-formed reply of the wrong kind for its command.
fn unexpected_reply(robot: &str, command: &'static str, response: &RobotResponse) -> RobotError {
    let kind = match response {
        RobotResponse::Observation(_) => "an observation",
        RobotResponse::Motion { .. } => "a motion",
        RobotResponse::Success { .. } => "a success answer",
        RobotResponse::ObjectBoxes { .. } => "object boxes",
        RobotResponse::Error(_) => "an error",
    };
    RobotError::BadReply {
        robot: robot.to_owned(),
        command,
        reason: format!("{kind} does not answer {command}"),
    }
}

mod zenoh_robot;
pub use zenoh_robot::{ZenohRobot, ZenohRobotTimeouts};
