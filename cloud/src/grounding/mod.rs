//! Human-object interaction grounding (paper section of the same name), one file per step.
//! So far: video parsing (contact markers t_b / t_e and segments) and interaction estimation —
//! the gripper pose track (from hand keypoints or a gripper channel) and object pose tracks
//! against object models from the recording. With the `rerun` feature, a rerun recording of a
//! grounded demo (`rerun_recording`).

pub mod banded_cholesky;
pub mod evaluation;
pub mod ground;
pub mod interaction_estimation;
pub mod object_model;
pub mod object_pose_tracking;
pub mod object_symmetry;
pub mod pose_smoothing;
#[cfg(feature = "rerun")]
pub mod rerun_recording;
pub mod se3;
pub mod subtask_recognition;
pub mod task_recognition;
pub mod track_drawing;
pub mod true_geometry;
pub mod video_parsing;
pub mod view_consistency;

pub use evaluation::{GroundingEvaluation, SegmentReference, evaluate, evaluate_with};
pub use ground::{
    GroundingError, GroundingParams, GroundingTimings, demo_metadata, demonstrator_entity, ground,
};
pub use interaction_estimation::{
    GripperSource, HandPoseError, gripper_in_camera, gripper_pose_from_hand,
};
pub use object_model::ObjectModel;
pub use object_pose_tracking::{
    ObjectTracker, PoseError, PoseEstimate, TrackerParams, TrackerStats, pose_error,
};
pub use object_symmetry::{ObjectSymmetry, SymmetricPoseError};
pub use pose_smoothing::{
    PoseMeasurement, SmoothedTrack, SmoothingError, SmoothingParams, smooth_track,
};
#[cfg(feature = "rerun")]
pub use rerun_recording::{RerunParams, RerunRecordingError, RerunSummary, write_rerun_recording};
pub use subtask_recognition::{SubtaskLabel, recognize_subtasks, subtask_request};
pub use track_drawing::{
    Background, TrackDrawing, TrackDrawingError, draw_tracks, draw_tracks_with_channels,
};
pub use video_parsing::{
    ContactInterval, FrameMeasurement, VideoParser, VideoParsingError, VideoParsingParams,
    contact_markers, parse_video,
};
