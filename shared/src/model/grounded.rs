//! The result of grounding one demo: its segments τ_i with ξ_G and ξ_O of master and slave.

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use super::{ContentHash, Segment, TaskObject, TimedPose, pose};
use crate::validate::{self as v, Validate, ValidationError};

/// One grounded demo recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundedDemo {
    pub schema_version: u32,
    /// BLAKE3 of the recording file.
    pub source: ContentHash,
    /// T_t, from the user, the recording's metadata, or task recognition.
    pub task_text: Option<String>,
    /// T_o: the task's objects and their relations on the first keyframe.
    pub objects: Vec<TaskObject>,
    pub fps: f64,
    pub frames: u64,
    /// The camera's pose in the world at the first frame, when the recording gives it; tracks
    /// are in the camera frame (`*_in_camera`), `world_from_camera` takes them to the world.
    #[serde(with = "pose::option")]
    pub world_from_camera: Option<Isometry3<f64>>,
    pub segments: Vec<Segment>,
    /// Whole-demo pose tracks in the camera frame: the gripper (named by the demonstrator
    /// entity) and every tracked object. Segments carry their own slices; the learner needs
    /// the motion before a contact too (the pre-contact direction z_s).
    #[serde(default)]
    pub tracks: Vec<EntityTrack>,
}

/// One entity's poses over the demo, frame by frame (frames where it was not found are absent).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EntityTrack {
    pub name: String,
    pub frames: Vec<u32>,
    pub poses_in_camera: Vec<TimedPose>,
}

impl EntityTrack {
    /// The pose at `frame`, if tracked there.
    pub fn at(&self, frame: u32) -> Option<&TimedPose> {
        self.frames
            .binary_search(&frame)
            .ok()
            .map(|i| &self.poses_in_camera[i])
    }

    /// The tracked frame nearest `frame` at or before it.
    pub fn at_or_before(&self, frame: u32) -> Option<(u32, &TimedPose)> {
        let i = self.frames.partition_point(|&f| f <= frame);
        (i > 0).then(|| (self.frames[i - 1], &self.poses_in_camera[i - 1]))
    }
}

impl GroundedDemo {
    pub fn track(&self, name: &str) -> Option<&EntityTrack> {
        self.tracks.iter().find(|t| t.name == name)
    }
}

impl Validate for EntityTrack {
    fn validate(&self) -> Result<(), ValidationError> {
        v::name("name", &self.name)?;
        if self.frames.len() != self.poses_in_camera.len() {
            return Err(ValidationError::Invalid {
                field: "frames".into(),
                reason: format!(
                    "{} frames for {} poses",
                    self.frames.len(),
                    self.poses_in_camera.len()
                ),
            });
        }
        if self.frames.windows(2).any(|w| w[1] <= w[0]) {
            return Err(ValidationError::Invalid {
                field: "frames".into(),
                reason: "frames must increase".into(),
            });
        }
        v::each("poses_in_camera", &self.poses_in_camera, v::MAX_ITEMS)
    }
}

impl Validate for GroundedDemo {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("GroundedDemo", self.schema_version)?;
        self.source.validate()?;
        if let Some(t) = &self.task_text {
            v::text("task_text", t, v::MAX_TEXT_BYTES)?;
        }
        v::items("objects", self.objects.len(), 1024)?;
        for (i, o) in self.objects.iter().enumerate() {
            v::name(&format!("objects[{i}].name"), &o.name)?;
        }
        v::in_range("fps", self.fps, 0.0, 10_000.0)?;
        if let Some(p) = &self.world_from_camera {
            v::pose("world_from_camera", p)?;
        }
        v::each("segments", &self.segments, 10_000)?;
        v::each("tracks", &self.tracks, 1024)?;
        if let Some(s) = self
            .segments
            .iter()
            .find(|s| u64::from(s.end_frame) >= self.frames.max(1))
        {
            return Err(ValidationError::Invalid {
                field: format!("segments[{}].end_frame", s.index),
                reason: format!("{} past the demo's {} frames", s.end_frame, self.frames),
            });
        }
        Ok(())
    }
}
