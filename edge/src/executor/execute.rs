//! Execution and monitoring (paper "Fine-grained action correction": "the status of task
//! completion is evaluated through real-time object pose data analysis"): the chosen
//! candidate's steps go to the robot one by one; the object poses it reports are checked —
//! a grasp that encloses its object must hold it, and a held object must follow the gripper
//! (the object's point that was at the TCP when it was grasped stays at the TCP) until it is
//! released.

use nalgebra::Isometry3;
use serde::Serialize;

use fmimic_shared::model::{ObjectProperties, pose};

use super::ExecutorError;
use super::run_log::{RunLog, Topic};
use crate::adapter::RobotStep;
use crate::robot::{Observation, Robot, RobotError};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorParams {
    /// Fingers closer than this after closing hold nothing (m).
    pub hold_min_width_m: f64,
    /// A held object farther than this from where the gripper should carry it has not
    /// followed (m); above the bridge's perception noise (σ 5 mm per axis).
    pub follow_tolerance_m: f64,
    /// A grasp encloses its object when the TCP lies in the object's box grown by this (m);
    /// one that does not (closed fingers pushing a button) is not expected to hold.
    pub enclose_margin_m: f64,
}

impl Default for MonitorParams {
    fn default() -> Self {
        Self {
            hold_min_width_m: 0.003,
            follow_tolerance_m: 0.03,
            enclose_margin_m: 0.01,
        }
    }
}

#[derive(Debug, Serialize)]
struct CommandRecord<'a> {
    subtask: &'a str,
    step: &'a RobotStep,
}

#[derive(Debug, Serialize)]
struct MotionRecord<'a> {
    subtask: &'a str,
    reached: bool,
    in_contact: bool,
    observation: &'a Observation,
}

/// Sends `steps` to the robot; returns the last observation (a fresh one when there are no
/// steps). Every command and reply goes to the log.
pub fn execute_steps(
    robot: &mut dyn Robot,
    subtask: &str,
    steps: &[RobotStep],
    linear_speed_m_s: f64,
    angular_speed_rad_s: f64,
    log: &mut RunLog,
) -> Result<Observation, RobotError> {
    let mut last = None;
    for step in steps {
        log.put(Topic::Commands, &CommandRecord { subtask, step });
        let motion = match step {
            RobotStep::SetGripper {
                width_m,
                max_force_n,
            } => robot.set_gripper(*width_m, *max_force_n)?,
            RobotStep::MoveTo {
                world_from_gripper, ..
            } => robot.move_to(world_from_gripper, linear_speed_m_s, angular_speed_rad_s)?,
        };
        log.put(
            Topic::Observations,
            &MotionRecord {
                subtask,
                reached: motion.reached,
                in_contact: motion.in_contact,
                observation: &motion.observation,
            },
        );
        last = Some(motion.observation);
    }
    match last {
        Some(o) => Ok(o),
        None => robot.observe(),
    }
}

/// Whether the TCP of `object_from_gripper` lies inside the object's grown bounding box.
pub fn grasp_encloses(
    object: &ObjectProperties,
    object_from_gripper: &Isometry3<f64>,
    margin_m: f64,
) -> bool {
    let p = object
        .object_from_bbox
        .inverse_transform_point(&nalgebra::Point3::from(
            object_from_gripper.translation.vector,
        ));
    (0..3).all(|i| p[i].abs() <= object.bbox_size_m[i] / 2.0 + margin_m)
}

/// Whether the fingers stopped on something.
pub fn holding(observation: &Observation, params: &MonitorParams) -> bool {
    observation.gripper.width_m > params.hold_min_width_m
}

/// Where a held object is against where the gripper should carry it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FollowCheck {
    #[serde(with = "pose")]
    pub expected_world_from_object: Isometry3<f64>,
    #[serde(with = "pose")]
    pub observed_world_from_object: Isometry3<f64>,
    pub error_m: f64,
    pub following: bool,
}

/// Checks that `object`, held at `object_from_gripper`, followed the gripper.
pub fn follow_check(
    observation: &Observation,
    object: &str,
    object_from_gripper: &Isometry3<f64>,
    params: &MonitorParams,
) -> Result<FollowCheck, ExecutorError> {
    let observed = observed_pose(observation, object)?;
    let expected = observation.gripper.world_from_gripper * object_from_gripper.inverse();
    // Measured where the fingers hold it: the object's point that was at the TCP must still be
    // there. A hinged door's origin is on its hinge, 20 cm from the handle, so a few degrees of
    // twist of the handle between the pads (harmless) would move its origin by centimetres.
    let held_point = nalgebra::Point3::from(object_from_gripper.translation.vector);
    let error_m = (observed * held_point
        - observation.gripper.world_from_gripper.translation.vector)
        .coords
        .norm();
    Ok(FollowCheck {
        expected_world_from_object: expected,
        observed_world_from_object: observed,
        error_m,
        following: error_m <= params.follow_tolerance_m,
    })
}

/// The perceived pose of `object`, checked to be finite.
pub fn observed_pose(
    observation: &Observation,
    object: &str,
) -> Result<Isometry3<f64>, ExecutorError> {
    let o = observation
        .objects
        .iter()
        .find(|o| o.name == object)
        .ok_or_else(|| ExecutorError::ObjectLost {
            object: object.to_owned(),
        })?;
    if !pose::pose_is_finite(&o.world_from_object) {
        return Err(ExecutorError::BadPerceivedPose {
            name: o.name.clone(),
            pose: format!("{:?}", o.world_from_object),
        });
    }
    Ok(o.world_from_object)
}
