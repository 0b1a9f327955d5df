//! Keypoint frames ℱ, waypoints χ and the interaction I = {ℱ, χ} (paper: "Skill Learner",
//! keypoint-waypoint extraction).

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use super::pose;
use crate::validate::{self as v, Validate, ValidationError};

/// A keypoint frame rigidly attached to an object: origin c and axes x, y, z are the columns
/// of `object_from_keypoint` (paper eqs. for c_s, z_s, x_s, y_s = z_s × x_s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeypointFrame {
    /// The index note T_n drawn next to the frame in I_V.
    pub index: u32,
    /// Name of the object the frame is attached to.
    pub object: String,
    #[serde(with = "pose")]
    pub object_from_keypoint: Isometry3<f64>,
}

/// One waypoint of χ: the slave keypoint pose in the master keypoint frame at time `t_s`
/// (seconds from the segment start).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    pub t_s: f64,
    #[serde(with = "pose")]
    pub master_keypoint_from_slave_keypoint: Isometry3<f64>,
}

/// A timestamped pose of some track (ξ_G, ξ_O); the frame is named by the field holding it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimedPose {
    pub t_s: f64,
    #[serde(with = "pose")]
    pub pose: Isometry3<f64>,
}

/// The interaction I = {ℱ, χ} of one segment.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Interaction {
    pub keypoint_frames: Vec<KeypointFrame>,
    pub waypoints: Vec<Waypoint>,
}

impl Validate for KeypointFrame {
    fn validate(&self) -> Result<(), ValidationError> {
        v::name("object", &self.object)?;
        v::pose("object_from_keypoint", &self.object_from_keypoint)
    }
}

impl Validate for Waypoint {
    fn validate(&self) -> Result<(), ValidationError> {
        v::finite("t_s", self.t_s)?;
        v::pose(
            "master_keypoint_from_slave_keypoint",
            &self.master_keypoint_from_slave_keypoint,
        )
    }
}

impl Validate for TimedPose {
    fn validate(&self) -> Result<(), ValidationError> {
        v::finite("t_s", self.t_s)?;
        v::pose("pose", &self.pose)
    }
}

impl Validate for Interaction {
    fn validate(&self) -> Result<(), ValidationError> {
        v::each("keypoint_frames", &self.keypoint_frames, v::MAX_ITEMS)?;
        v::each("waypoints", &self.waypoints, v::MAX_ITEMS)?;
        if self.waypoints.windows(2).any(|w| w[1].t_s < w[0].t_s) {
            return Err(ValidationError::Invalid {
                field: "waypoints".into(),
                reason: "times decrease".into(),
            });
        }
        Ok(())
    }
}
