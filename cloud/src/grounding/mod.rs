//! Human-object interaction grounding (paper section of the same name), one file per step.
//! So far: interaction estimation — the gripper pose track (from hand keypoints or a gripper
//! channel) and object pose tracks against object models from the recording.

pub mod interaction_estimation;
pub mod object_model;
pub mod object_pose_tracking;

pub use interaction_estimation::{
    GripperSource, HandPoseError, gripper_in_camera, gripper_pose_from_hand,
};
pub use object_model::ObjectModel;
pub use object_pose_tracking::{ObjectTracker, PoseError, PoseEstimate, TrackerParams, pose_error};
