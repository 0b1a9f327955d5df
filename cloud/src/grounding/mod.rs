//! Human-object interaction grounding (paper section of the same name), one file per step.
//! So far: video parsing (contact intervals), object models from the recording and object pose
//! tracking (part of interaction estimation).

pub mod object_model;
pub mod object_pose_tracking;
pub mod video_parsing;

pub use object_model::ObjectModel;
pub use object_pose_tracking::{ObjectTracker, PoseError, PoseEstimate, TrackerParams, pose_error};
pub use video_parsing::{
    ContactInterval, VideoParser, VideoParsingError, VideoParsingParams, contact_markers,
    parse_video,
};
