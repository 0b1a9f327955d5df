//! Messages of a robot bridge: `<p>/robot/<robot>/command` (request → reply) and
//! `<p>/robot/<robot>/state` (publication).

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use crate::model::pose;
use crate::protocol::codec::Message;
use crate::validate::{self as v, Validate, ValidationError};

/// Seen or unseen variant of a sim task (the paper's SE / UE split).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    Seen,
    Unseen,
}

/// A command to a robot; the reply echoes `request_id`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotRequest {
    pub schema_version: u32,
    pub request_id: u64,
    pub command: RobotCommand,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotCommand {
    /// Reset a simulated robot's scene to `task` / `variant` with `seed`.
    Reset {
        task: String,
        variant: Variant,
        seed: u64,
    },
    /// Perceived object poses (with the bridge's perception noise), gripper state, forces.
    Observe,
    /// Move the gripper to a pose, within speed limits.
    MoveTo {
        #[serde(with = "pose")]
        world_from_gripper: Isometry3<f64>,
        max_linear_speed_m_s: f64,
        max_angular_speed_rad_s: f64,
    },
    /// Move along a direction until the wrist force exceeds a threshold or the distance runs out.
    MoveUntilContact {
        direction_in_world: [f64; 3],
        max_distance_m: f64,
        speed_m_s: f64,
        force_threshold_n: f64,
    },
    /// Drive the fingers to an opening width, with a grip force limit.
    SetGripper { width_m: f64, max_force_n: f64 },
    /// Whether the task's success predicate holds now.
    QuerySuccess,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotReply {
    pub schema_version: u32,
    pub request_id: u64,
    pub response: RobotResponse,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotResponse {
    Observation(Observation),
    Motion {
        reached: bool,
        in_contact: bool,
        observation: Observation,
    },
    Success {
        success: bool,
    },
    Error(RemoteError),
}

/// An error as a value in a reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RemoteError {
    pub code: ErrorCode,
    pub message: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// Undecodable, wrong version, or invalid values.
    BadRequest,
    UnknownTask,
    OutOfWorkspace,
    /// A command that needs a scene before any `reset`.
    NotReset,
    Internal,
}

/// An object as perceived by the robot: name and pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObservedObject {
    pub name: String,
    #[serde(with = "pose")]
    pub world_from_object: Isometry3<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperState {
    #[serde(with = "pose")]
    pub world_from_gripper: Isometry3<f64>,
    pub width_m: f64,
    pub finger_force_n: [f64; 2],
    pub wrist_force_n: [f64; 3],
    pub wrist_torque_nm: [f64; 3],
    pub in_contact: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Observation {
    pub time_s: f64,
    pub objects: Vec<ObservedObject>,
    pub gripper: GripperState,
}

/// The state a bridge publishes on `<p>/robot/<robot>/state`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotState {
    pub schema_version: u32,
    pub robot: String,
    pub observation: Observation,
}

impl Validate for RobotCommand {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            RobotCommand::Reset { task, .. } => v::name("task", task),
            RobotCommand::Observe | RobotCommand::QuerySuccess => Ok(()),
            RobotCommand::MoveTo {
                world_from_gripper,
                max_linear_speed_m_s,
                max_angular_speed_rad_s,
            } => {
                v::pose("world_from_gripper", world_from_gripper)?;
                v::in_range("max_linear_speed_m_s", *max_linear_speed_m_s, 1e-6, 10.0)?;
                v::in_range(
                    "max_angular_speed_rad_s",
                    *max_angular_speed_rad_s,
                    1e-6,
                    100.0,
                )
            }
            RobotCommand::MoveUntilContact {
                direction_in_world,
                max_distance_m,
                speed_m_s,
                force_threshold_n,
            } => {
                v::finite_all("direction_in_world", direction_in_world)?;
                let norm = direction_in_world.iter().map(|x| x * x).sum::<f64>().sqrt();
                if norm < 1e-9 {
                    return Err(ValidationError::Invalid {
                        field: "direction_in_world".into(),
                        reason: "zero direction".into(),
                    });
                }
                v::in_range("max_distance_m", *max_distance_m, 0.0, 10.0)?;
                v::in_range("speed_m_s", *speed_m_s, 1e-6, 10.0)?;
                v::in_range("force_threshold_n", *force_threshold_n, 0.0, 1e4)
            }
            RobotCommand::SetGripper {
                width_m,
                max_force_n,
            } => {
                v::in_range("width_m", *width_m, 0.0, 1.0)?;
                v::in_range("max_force_n", *max_force_n, 0.0, 1e4)
            }
        }
    }
}

impl Validate for RobotRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("RobotRequest", self.schema_version)?;
        self.command.validate().map_err(|e| v::prefix("command", e))
    }
}

impl Validate for ObservedObject {
    fn validate(&self) -> Result<(), ValidationError> {
        v::name("name", &self.name)?;
        v::pose("world_from_object", &self.world_from_object)
    }
}

impl Validate for GripperState {
    fn validate(&self) -> Result<(), ValidationError> {
        v::pose("world_from_gripper", &self.world_from_gripper)?;
        v::in_range("width_m", self.width_m, 0.0, 1.0)?;
        v::finite_all("finger_force_n", &self.finger_force_n)?;
        v::finite_all("wrist_force_n", &self.wrist_force_n)?;
        v::finite_all("wrist_torque_nm", &self.wrist_torque_nm)
    }
}

impl Validate for Observation {
    fn validate(&self) -> Result<(), ValidationError> {
        v::finite("time_s", self.time_s)?;
        v::each("objects", &self.objects, 1024)?;
        self.gripper.validate().map_err(|e| v::prefix("gripper", e))
    }
}

impl Validate for RobotResponse {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            RobotResponse::Observation(o) | RobotResponse::Motion { observation: o, .. } => {
                o.validate().map_err(|e| v::prefix("observation", e))
            }
            RobotResponse::Success { .. } => Ok(()),
            RobotResponse::Error(e) => v::text("error.message", &e.message, v::MAX_TEXT_BYTES),
        }
    }
}

impl Validate for RobotReply {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("RobotReply", self.schema_version)?;
        self.response
            .validate()
            .map_err(|e| v::prefix("response", e))
    }
}

impl Validate for RobotState {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("RobotState", self.schema_version)?;
        v::name("robot", &self.robot)?;
        self.observation
            .validate()
            .map_err(|e| v::prefix("observation", e))
    }
}

impl Message for RobotRequest {
    const NAME: &'static str = "RobotRequest";
}
impl Message for RobotReply {
    const NAME: &'static str = "RobotReply";
}
impl Message for RobotState {
    const NAME: &'static str = "RobotState";
}
