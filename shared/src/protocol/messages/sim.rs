//! Messages of sim workers on `<p>/sim/<worker>/{reset,rollout}`: randomized scenes for a
//! validation job, then one batched rollout of a trajectory per scene.

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use super::robot::{Observation, Variant};
use crate::model::{PackedF64, pose};
use crate::protocol::codec::Message;
use crate::validate::{self as v, Validate, ValidationError};

/// Most scenes in one batch.
pub const MAX_BATCH: usize = 65_536;
/// Most waypoints of one rollout trajectory.
pub const MAX_TRAJECTORY_POINTS: usize = 20_000;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimResetRequest {
    pub schema_version: u32,
    pub job_id: String,
    pub task: String,
    pub variant: Variant,
    pub seeds: Vec<u64>,
    /// σ of the perception noise applied to the returned object poses.
    pub noise_translation_m: f64,
    pub noise_rotation_rad: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimResetReply {
    pub schema_version: u32,
    pub job_id: String,
    /// One perceived scene per seed, in request order.
    pub scenes: Vec<Observation>,
}

/// A gripper trajectory for one scene: poses and finger widths at a fixed period.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RolloutTrajectory {
    pub seed: u64,
    pub dt_s: f64,
    #[serde(with = "pose::vec")]
    pub world_from_gripper: Vec<Isometry3<f64>>,
    pub gripper_width_m: PackedF64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RolloutRequest {
    pub schema_version: u32,
    pub job_id: String,
    pub task: String,
    pub variant: Variant,
    pub trajectories: Vec<RolloutTrajectory>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RolloutReply {
    pub schema_version: u32,
    pub job_id: String,
    /// Success predicate per trajectory, in request order.
    pub successes: Vec<bool>,
    /// "mjx-gpu", "mjx-cpu" or "mujoco-cpu".
    pub backend: String,
    pub wall_s: f64,
}

impl Validate for SimResetRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("SimResetRequest", self.schema_version)?;
        v::name("job_id", &self.job_id)?;
        v::name("task", &self.task)?;
        v::items("seeds", self.seeds.len(), MAX_BATCH)?;
        v::in_range("noise_translation_m", self.noise_translation_m, 0.0, 1.0)?;
        v::in_range(
            "noise_rotation_rad",
            self.noise_rotation_rad,
            0.0,
            std::f64::consts::PI,
        )
    }
}

impl Validate for SimResetReply {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("SimResetReply", self.schema_version)?;
        v::name("job_id", &self.job_id)?;
        v::each("scenes", &self.scenes, MAX_BATCH)
    }
}

impl Validate for RolloutTrajectory {
    fn validate(&self) -> Result<(), ValidationError> {
        v::in_range("dt_s", self.dt_s, 1e-4, 10.0)?;
        let n = self.world_from_gripper.len();
        v::items("world_from_gripper", n, MAX_TRAJECTORY_POINTS)?;
        if self.gripper_width_m.0.len() != n {
            return Err(ValidationError::Invalid {
                field: "gripper_width_m".into(),
                reason: format!("{} widths for {n} poses", self.gripper_width_m.0.len()),
            });
        }
        for (i, p) in self.world_from_gripper.iter().enumerate() {
            v::pose(&format!("world_from_gripper[{i}]"), p)?;
        }
        for (i, w) in self.gripper_width_m.0.iter().enumerate() {
            v::in_range(&format!("gripper_width_m[{i}]"), *w, 0.0, 1.0)?;
        }
        Ok(())
    }
}

impl Validate for RolloutRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("RolloutRequest", self.schema_version)?;
        v::name("job_id", &self.job_id)?;
        v::name("task", &self.task)?;
        v::each("trajectories", &self.trajectories, MAX_BATCH)
    }
}

impl Validate for RolloutReply {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("RolloutReply", self.schema_version)?;
        v::name("job_id", &self.job_id)?;
        v::items("successes", self.successes.len(), MAX_BATCH)?;
        v::name("backend", &self.backend)?;
        v::in_range("wall_s", self.wall_s, 0.0, 1e7)
    }
}

impl Message for SimResetRequest {
    const NAME: &'static str = "SimResetRequest";
}
impl Message for SimResetReply {
    const NAME: &'static str = "SimResetReply";
}
impl Message for RolloutRequest {
    const NAME: &'static str = "RolloutRequest";
}
impl Message for RolloutReply {
    const NAME: &'static str = "RolloutReply";
}
