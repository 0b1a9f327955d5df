//! Which topic of a recording holds what (colour, depth, calibration, masks, poses, …), and how
//! messages group into frames. Built-in maps for the sim's recordings and for the common
//! RealSense / Orbbec ROS 2 drivers; a TOML file (`--channels FILE`) starts from one of them
//! and overrides topics. The built-in files in `channel_maps/` are the commented reference.

use std::path::Path;

use serde::Deserialize;

use super::error::IngestError;

/// How messages are grouped into frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameSync {
    /// All messages of a frame share one MCAP log time (the sim's recordings).
    LogTime,
    /// By the stamp each message carries (ROS 2 drivers; log time is the time of receipt).
    HeaderStamp,
}

/// Topic per role; an empty topic means the recording has no such channel.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelMap {
    pub color: String,
    pub depth: String,
    pub calibration: String,
    pub mask: String,
    pub camera_pose: String,
    pub gripper_pose: String,
    pub gripper_width: String,
    pub hand_keypoints: String,
    pub gt_objects: String,
    pub gt_gripper: String,
    /// The parent frame a camera-pose message must name; empty accepts any.
    pub camera_pose_frame: String,
    /// The parent frame a gripper-pose message must name; empty accepts any.
    pub gripper_pose_frame: String,
    pub sync: FrameSync,
    /// `HeaderStamp`: a message joins the pending frame of the nearest stamp within this.
    pub sync_tolerance_ns: u64,
    /// Frames held back waiting for late messages (1 = a new stamp closes the frame).
    pub sync_window: usize,
}

/// Built-in maps, by name.
pub const PRESETS: [(&str, &str); 3] = [
    ("sim", include_str!("channel_maps/sim.toml")),
    ("realsense", include_str!("channel_maps/realsense.toml")),
    ("orbbec", include_str!("channel_maps/orbbec.toml")),
];

/// Most frames a map may hold back.
const MAX_SYNC_WINDOW: usize = 64;
/// Widest pairing tolerance, ms.
const MAX_SYNC_TOLERANCE_MS: f64 = 1000.0;

/// A map file: every key optional over its preset.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct MapFile {
    preset: Option<String>,
    color: Option<String>,
    depth: Option<String>,
    calibration: Option<String>,
    mask: Option<String>,
    camera_pose: Option<String>,
    gripper_pose: Option<String>,
    gripper_width: Option<String>,
    hand_keypoints: Option<String>,
    gt_objects: Option<String>,
    gt_gripper: Option<String>,
    camera_pose_frame: Option<String>,
    gripper_pose_frame: Option<String>,
    sync: Option<FrameSync>,
    sync_tolerance_ms: Option<f64>,
    sync_window: Option<usize>,
}

impl Default for ChannelMap {
    /// The sim's channels (docs/FORMATS.md).
    fn default() -> Self {
        Self {
            color: "/camera/color".into(),
            depth: "/camera/depth".into(),
            calibration: "/camera/calibration".into(),
            mask: "/camera/mask".into(),
            camera_pose: "/camera/pose".into(),
            gripper_pose: "/gripper/pose".into(),
            gripper_width: "/gripper/width".into(),
            hand_keypoints: "/hand/keypoints".into(),
            gt_objects: "/gt/objects".into(),
            gt_gripper: "/gt/gripper".into(),
            camera_pose_frame: "world".into(),
            gripper_pose_frame: "camera".into(),
            sync: FrameSync::LogTime,
            sync_tolerance_ns: 0,
            sync_window: 1,
        }
    }
}

impl ChannelMap {
    /// A built-in map: `sim`, `realsense` or `orbbec`.
    pub fn preset(name: &str) -> Result<Self, String> {
        let text = PRESETS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, t)| *t)
            .ok_or_else(|| {
                let names: Vec<_> = PRESETS.iter().map(|(n, _)| *n).collect();
                format!(
                    "unknown channel map preset {name:?} (known: {})",
                    names.join(", ")
                )
            })?;
        let file: MapFile = toml::from_str(text).map_err(|e| format!("preset {name}: {e}"))?;
        file.over(Self::default())
    }

    /// Parses a map file (TOML).
    pub fn from_toml(text: &str) -> Result<Self, String> {
        let file: MapFile = toml::from_str(text).map_err(|e| e.to_string())?;
        let base = match &file.preset {
            Some(p) => Self::preset(p)?,
            None => Self::default(),
        };
        file.over(base)
    }

    /// Reads a map file, or names a preset (`realsense`) when `spec` is no file.
    pub fn load(spec: &Path) -> Result<Self, IngestError> {
        let bad = |reason: String| IngestError::ChannelMap {
            path: spec.to_owned(),
            reason,
        };
        if !spec.exists()
            && let Some(name) = spec.to_str()
            && PRESETS.iter().any(|(n, _)| *n == name)
        {
            return Self::preset(name).map_err(bad);
        }
        let text = std::fs::read_to_string(spec).map_err(|source| IngestError::Io {
            path: spec.to_owned(),
            source,
        })?;
        Self::from_toml(&text).map_err(bad)
    }

    /// The topics of every role, with the role's name.
    pub fn roles(&self) -> [(&'static str, &str); 10] {
        [
            ("color", &self.color),
            ("depth", &self.depth),
            ("calibration", &self.calibration),
            ("mask", &self.mask),
            ("camera_pose", &self.camera_pose),
            ("gripper_pose", &self.gripper_pose),
            ("gripper_width", &self.gripper_width),
            ("hand_keypoints", &self.hand_keypoints),
            ("gt_objects", &self.gt_objects),
            ("gt_gripper", &self.gt_gripper),
        ]
    }
}

impl MapFile {
    fn over(self, base: ChannelMap) -> Result<ChannelMap, String> {
        let pick = |v: Option<String>, b: String| v.unwrap_or(b);
        let map = ChannelMap {
            color: pick(self.color, base.color),
            depth: pick(self.depth, base.depth),
            calibration: pick(self.calibration, base.calibration),
            mask: pick(self.mask, base.mask),
            camera_pose: pick(self.camera_pose, base.camera_pose),
            gripper_pose: pick(self.gripper_pose, base.gripper_pose),
            gripper_width: pick(self.gripper_width, base.gripper_width),
            hand_keypoints: pick(self.hand_keypoints, base.hand_keypoints),
            gt_objects: pick(self.gt_objects, base.gt_objects),
            gt_gripper: pick(self.gt_gripper, base.gt_gripper),
            camera_pose_frame: pick(self.camera_pose_frame, base.camera_pose_frame),
            gripper_pose_frame: pick(self.gripper_pose_frame, base.gripper_pose_frame),
            sync: self.sync.unwrap_or(base.sync),
            sync_tolerance_ns: match self.sync_tolerance_ms {
                Some(ms) if !(0.0..=MAX_SYNC_TOLERANCE_MS).contains(&ms) => {
                    return Err(format!(
                        "sync_tolerance_ms {ms} outside 0..={MAX_SYNC_TOLERANCE_MS}"
                    ));
                }
                Some(ms) => (ms * 1e6).round() as u64,
                None => base.sync_tolerance_ns,
            },
            sync_window: self.sync_window.unwrap_or(base.sync_window),
        };
        if !(1..=MAX_SYNC_WINDOW).contains(&map.sync_window) {
            return Err(format!(
                "sync_window {} outside 1..={MAX_SYNC_WINDOW}",
                map.sync_window
            ));
        }
        if map.depth.is_empty() {
            return Err("no depth topic: every frame needs depth".into());
        }
        let roles = map.roles();
        for (i, (role, topic)) in roles.iter().enumerate() {
            if let Some((other, _)) = roles[i + 1..]
                .iter()
                .find(|(_, t)| !topic.is_empty() && t == topic)
            {
                return Err(format!(
                    "topic {topic:?} is mapped to both {role} and {other}"
                ));
            }
        }
        Ok(map)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_sim_preset_file_is_the_default_map() {
        assert_eq!(ChannelMap::preset("sim").unwrap(), ChannelMap::default());
    }

    #[test]
    fn driver_presets_parse_and_a_file_overrides_its_preset() {
        let rs = ChannelMap::preset("realsense").unwrap();
        assert_eq!(rs.depth, "/camera/camera/aligned_depth_to_color/image_raw");
        assert_eq!(rs.sync, FrameSync::HeaderStamp);
        assert_eq!(rs.sync_tolerance_ns, 15_000_000);
        assert!(rs.mask.is_empty());
        let orbbec = ChannelMap::preset("orbbec").unwrap();
        assert_eq!(orbbec.color, "/camera/color/image_raw");
        let m = ChannelMap::from_toml(
            "# my rig\npreset = \"realsense\"\ncolor = \"/rig/color/compressed\"\nsync_window = 8\n",
        )
        .unwrap();
        assert_eq!(m.color, "/rig/color/compressed");
        assert_eq!(m.depth, rs.depth);
        assert_eq!(m.sync_window, 8);
    }

    #[test]
    fn bad_map_files_name_what_is_wrong() {
        let cases = [
            ("colour = \"/x\"", "colour"),
            ("preset = \"kinect\"", "\"kinect\""),
            ("depth = \"\"", "no depth topic"),
            ("color = \"/camera/depth\"", "both color and depth"),
            ("sync = \"nearest\"", "nearest"),
            ("sync_window = 0", "sync_window 0"),
            ("sync_tolerance_ms = -1.0", "sync_tolerance_ms -1"),
        ];
        for (text, expected) in cases {
            let e = ChannelMap::from_toml(text).unwrap_err();
            assert!(e.contains(expected), "{text}: {e}");
        }
    }
}
