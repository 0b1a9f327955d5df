//! Messages of a robot bridge: `<p>/robot/<robot>/command` (request → reply) and
//! `<p>/robot/<robot>/state` (publication).

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use crate::model::{ObjectMesh, pose};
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
    /// The bounding box of each object the robot perceives (answered by `object_boxes`). A
    /// bridge that predates it refuses it as an unknown command; the edge then runs without.
    ObjectBoxes,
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
    ObjectBoxes {
        objects: Vec<ObjectBox>,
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

/// An object's bounding box as the robot perceives it, in the frame of the pose it reports
/// for the object (as `ObjectProperties` holds it): the box's edge lengths and its centre and
/// axes in the object frame. A sim bridge computes it from the object's geometry; a real robot
/// would fit it to the object's segmented point cloud.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectBox {
    pub name: String,
    pub bbox_size_m: [f64; 3],
    #[serde(with = "pose")]
    pub object_from_bbox: Isometry3<f64>,
    /// The model the robot perceives the object with (a pose tracker's mesh, in the frame of
    /// the pose it reports), when it has one: the edge tells from it which of a skill's
    /// symmetry turns this object keeps. A sim bridge sends the object's colliding geometry.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<ObjectMesh>,
}

/// Most vertices of a perceived object model.
pub const MAX_MODEL_VERTICES: usize = 200_000;

/// Longest edge of a perceived bounding box (m).
pub const MAX_BBOX_EDGE_M: f64 = 10.0;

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
            RobotCommand::Observe | RobotCommand::QuerySuccess | RobotCommand::ObjectBoxes => {
                Ok(())
            }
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

impl Validate for ObjectBox {
    fn validate(&self) -> Result<(), ValidationError> {
        v::name("name", &self.name)?;
        for (i, s) in self.bbox_size_m.iter().enumerate() {
            let field = format!("bbox_size_m[{i}]");
            v::finite(&field, *s)?;
            if !(0.0..=MAX_BBOX_EDGE_M).contains(s) {
                return Err(ValidationError::Invalid {
                    field,
                    reason: format!("edge length {s} m is not in [0, {MAX_BBOX_EDGE_M}] m"),
                });
            }
        }
        v::pose("object_from_bbox", &self.object_from_bbox)?;
        if let Some(model) = &self.model {
            v::items("model.vertices", model.vertices.len(), MAX_MODEL_VERTICES)?;
            model.validate().map_err(|e| v::prefix("model", e))?;
        }
        Ok(())
    }
}

/// Validates perceived boxes, naming the object of a bad one (`object_boxes[1] (saucepan)`).
fn validate_boxes(objects: &[ObjectBox]) -> Result<(), ValidationError> {
    v::items("object_boxes", objects.len(), 1024)?;
    for (i, o) in objects.iter().enumerate() {
        o.validate().map_err(|e| {
            let name = if v::name("name", &o.name).is_ok() {
                format!(" ({})", o.name)
            } else {
                String::new()
            };
            v::prefix(&format!("object_boxes[{i}]{name}"), e)
        })?;
    }
    Ok(())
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
            RobotResponse::ObjectBoxes { objects } => validate_boxes(objects),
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::protocol::{decode, encode};
    use crate::validate::SCHEMA_VERSION;

    fn reply(objects: Vec<ObjectBox>) -> RobotReply {
        RobotReply {
            schema_version: SCHEMA_VERSION,
            request_id: 3,
            response: RobotResponse::ObjectBoxes { objects },
        }
    }

    fn saucepan() -> ObjectBox {
        ObjectBox {
            name: "saucepan".into(),
            bbox_size_m: [0.29, 0.17, 0.07],
            object_from_bbox: Isometry3::translation(0.06, 0.0, 0.035),
            model: None,
        }
    }

    /// CBOR of a reply written by a foreign sender, without encode's own check.
    fn foreign(r: &RobotReply) -> Vec<u8> {
        let mut bytes = Vec::new();
        ciborium::into_writer(r, &mut bytes).unwrap();
        bytes
    }

    #[test]
    fn object_boxes_round_trip() {
        let r = reply(vec![saucepan()]);
        let back: RobotReply = decode(&encode(&r).unwrap()).unwrap();
        assert_eq!(back, r);
        let request = RobotRequest {
            schema_version: SCHEMA_VERSION,
            request_id: 3,
            command: RobotCommand::ObjectBoxes,
        };
        let back: RobotRequest = decode(&encode(&request).unwrap()).unwrap();
        assert_eq!(back, request);
    }

    #[test]
    fn a_nan_or_negative_box_is_refused_naming_the_object() {
        let lid = ObjectBox {
            name: "lid".into(),
            ..saucepan()
        };
        for bad in [f64::NAN, -0.01, f64::INFINITY, 11.0] {
            let mut b = saucepan();
            b.bbox_size_m[1] = bad;
            let e = decode::<RobotReply>(&foreign(&reply(vec![lid.clone(), b])))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("object_boxes[1] (saucepan).bbox_size_m[1]"),
                "{bad}: {e}"
            );
        }
        let mut b = saucepan();
        b.object_from_bbox.translation.vector.z = f64::NAN;
        let e = decode::<RobotReply>(&foreign(&reply(vec![b])))
            .unwrap_err()
            .to_string();
        assert!(e.contains("(saucepan).object_from_bbox"), "{e}");
        // A perceived model with a NaN vertex or a triangle past its vertices.
        let model = crate::model::ObjectMesh {
            schema_version: SCHEMA_VERSION,
            vertices: vec![[0.0; 3], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]],
            triangles: vec![[0, 1, 2]],
        };
        let mut b = saucepan();
        b.model = Some(model.clone());
        assert!(reply(vec![b.clone()]).validate().is_ok());
        let back: RobotReply = decode(&encode(&reply(vec![b])).unwrap()).unwrap();
        assert_eq!(
            back.response,
            reply(vec![ObjectBox {
                model: Some(model.clone()),
                ..saucepan()
            }])
            .response
        );
        let mut nan = model.clone();
        nan.vertices[1][2] = f64::NAN;
        let mut past = model;
        past.triangles[0][2] = 3;
        for (bad, field) in [(nan, "model.vertices[1]"), (past, "model.triangles[0]")] {
            let b = ObjectBox {
                model: Some(bad),
                ..saucepan()
            };
            let e = decode::<RobotReply>(&foreign(&reply(vec![b])))
                .unwrap_err()
                .to_string();
            assert!(e.contains(&format!("(saucepan).{field}")), "{e}");
        }
        // A flat object (a mark on the table) has a zero edge.
        let mut flat = saucepan();
        flat.bbox_size_m[2] = 0.0;
        assert!(reply(vec![flat]).validate().is_ok());
    }
}
