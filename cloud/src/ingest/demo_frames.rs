//! Frames of a demo, assembled from the camera channels as they stream past: one [`Frame`]
//! per timestamp with depth, calibration and, when recorded, the instance mask, camera pose,
//! gripper pose and width or hand keypoints, and the ground truth. Colour is not decoded here.
//! Memory stays one frame deep.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use fmimic_shared::geometry::{
    BackProjectionOptions, DepthImage, GeometryError, InstanceMask, PinholeIntrinsics,
    back_project_depth,
};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};

use super::error::IngestError;
use super::foxglove::{CameraCalibration, Fields, PoseInFrame, ProtobufDecoder, RawImage};
use super::mcap_stream::{ChannelInfo, McapEvent, McapStream};

/// Which topics hold what (the sim's names by default; a ROS bag maps its own).
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelMap {
    pub depth: String,
    pub calibration: String,
    pub mask: String,
    pub camera_pose: String,
    pub gripper_pose: String,
    pub gripper_width: String,
    pub hand_keypoints: String,
    pub gt_objects: String,
    pub gt_gripper: String,
}

impl Default for ChannelMap {
    fn default() -> Self {
        Self {
            depth: "/camera/depth".into(),
            calibration: "/camera/calibration".into(),
            mask: "/camera/mask".into(),
            camera_pose: "/camera/pose".into(),
            gripper_pose: "/gripper/pose".into(),
            gripper_width: "/gripper/width".into(),
            hand_keypoints: "/hand/keypoints".into(),
            gt_objects: "/gt/objects".into(),
            gt_gripper: "/gt/gripper".into(),
        }
    }
}

/// Depth of one frame.
#[derive(Debug, Clone, PartialEq)]
pub enum DepthBuffer {
    Millimetres(Vec<u16>),
    Metres(Vec<f32>),
}

impl DepthBuffer {
    /// The buffer as the geometry kernels take it.
    pub fn as_image(&self) -> DepthImage<'_> {
        match self {
            DepthBuffer::Millimetres(d) => DepthImage::Millimetres(d),
            DepthBuffer::Metres(d) => DepthImage::Metres(d),
        }
    }
}

impl Frame {
    /// The back-projected points (camera frame) of the pixels labelled `mask_id`; `None` when
    /// the frame has no instance mask.
    pub fn points_of(&self, mask_id: u16) -> Option<Result<Vec<Point3<f64>>, GeometryError>> {
        let labels = self.mask.as_deref()?;
        let options = BackProjectionOptions {
            stride: 1,
            mask: Some(InstanceMask {
                labels,
                label: mask_id,
            }),
        };
        Some(
            back_project_depth(&self.intrinsics, self.depth.as_image(), &options)
                .map(|p| p.points_in_camera),
        )
    }
}

/// Most negative finger opening read as closed (joint penetration), metres.
const MAX_NEGATIVE_WIDTH_M: f64 = 0.001;

/// Number of hand keypoints (MediaPipe order: 0 wrist, 4 thumb tip, 8 index tip).
pub const HAND_KEYPOINTS: usize = 21;

/// One frame: everything stamped with the same log time.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub index: u64,
    pub log_time_ns: u64,
    pub intrinsics: PinholeIntrinsics,
    pub depth: DepthBuffer,
    pub mask: Option<Vec<u16>>,
    /// The camera's pose; a static camera's single message carries over to every frame.
    pub world_from_camera: Option<Isometry3<f64>>,
    /// Robot demos: the grasp-centre (TCP) pose and finger opening.
    pub camera_from_gripper: Option<Isometry3<f64>>,
    pub gripper_width_m: Option<f64>,
    /// Hand demos: the 21 hand keypoints in the camera frame.
    pub hand_keypoints_in_camera: Option<Vec<Point3<f64>>>,
    /// Ground truth (evaluation only): object name → `camera_from_object`, and the TCP pose.
    pub gt_camera_from_object: BTreeMap<String, Isometry3<f64>>,
    pub gt_camera_from_gripper: Option<Isometry3<f64>>,
}

#[derive(Default)]
struct Partial {
    log_time_ns: u64,
    calibration: Option<CameraCalibration>,
    depth: Option<DepthBuffer>,
    mask: Option<Vec<u16>>,
    camera_pose: Option<Isometry3<f64>>,
    gripper_pose: Option<Isometry3<f64>>,
    gripper_width_m: Option<f64>,
    hand: Option<Vec<Point3<f64>>>,
    gt: BTreeMap<String, Isometry3<f64>>,
    gt_gripper: Option<Isometry3<f64>>,
}

/// Streams [`Frame`]s from a recording.
pub struct FrameReader {
    path: PathBuf,
    stream: McapStream<File>,
    map: ChannelMap,
    decoders: BTreeMap<u16, ProtobufDecoder>,
    partial: Option<Partial>,
    last_calibration: Option<CameraCalibration>,
    last_camera_pose: Option<Isometry3<f64>>,
    index: u64,
    read_gt: bool,
    done: bool,
}

impl std::fmt::Debug for FrameReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrameReader")
            .field("path", &self.path)
            .field("index", &self.index)
            .finish()
    }
}

fn le_u16(data: &[u8], width: usize, height: usize, step: usize) -> Vec<u16> {
    let mut out = Vec::with_capacity(width * height);
    for row in data.chunks_exact(step).take(height) {
        out.extend(
            row[..2 * width]
                .chunks_exact(2)
                .map(|b| u16::from_le_bytes([b[0], b[1]])),
        );
    }
    out
}

fn le_f32(data: &[u8], width: usize, height: usize, step: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(width * height);
    for row in data.chunks_exact(step).take(height) {
        out.extend(
            row[..4 * width]
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        );
    }
    out
}

/// A `{"position": [x, y, z], "orientation": [w, x, y, z]}` pose of the JSON channels.
fn json_pose(v: &serde_json::Value) -> Option<Isometry3<f64>> {
    let p = v.get("position")?.as_array()?;
    let q = v.get("orientation")?.as_array()?;
    let f = |a: &Vec<serde_json::Value>, i: usize| a.get(i).and_then(serde_json::Value::as_f64);
    let t = Translation3::new(f(p, 0)?, f(p, 1)?, f(p, 2)?);
    let q = Quaternion::new(f(q, 0)?, f(q, 1)?, f(q, 2)?, f(q, 3)?);
    (q.norm() > 1e-9 && q.norm().is_finite() && t.vector.iter().all(|x| x.is_finite()))
        .then(|| Isometry3::from_parts(t, UnitQuaternion::from_quaternion(q)))
}

/// What a topic carries, per the channel map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Depth,
    Calibration,
    Mask,
    CameraPose,
    GripperPose,
    GripperWidth,
    HandKeypoints,
    GtObjects,
    GtGripper,
}

impl FrameReader {
    /// Opens a recording. With `read_gt`, frames carry the `/gt/…` poses (evaluation only).
    pub fn open(path: &Path, map: ChannelMap, read_gt: bool) -> Result<Self, IngestError> {
        Ok(Self {
            path: path.to_owned(),
            stream: McapStream::open(path)?,
            map,
            decoders: BTreeMap::new(),
            partial: None,
            last_calibration: None,
            last_camera_pose: None,
            index: 0,
            read_gt,
            done: false,
        })
    }

    fn role(&self, topic: &str) -> Option<Role> {
        let m = &self.map;
        let role = [
            (&m.depth, Role::Depth),
            (&m.calibration, Role::Calibration),
            (&m.mask, Role::Mask),
            (&m.camera_pose, Role::CameraPose),
            (&m.gripper_pose, Role::GripperPose),
            (&m.gripper_width, Role::GripperWidth),
            (&m.hand_keypoints, Role::HandKeypoints),
            (&m.gt_objects, Role::GtObjects),
            (&m.gt_gripper, Role::GtGripper),
        ]
        .into_iter()
        .find(|(t, _)| t.as_str() == topic)
        .map(|(_, r)| r)?;
        let gt = matches!(role, Role::GtObjects | Role::GtGripper);
        (!gt || self.read_gt).then_some(role)
    }

    fn message_error(&self, topic: &str, log_time_ns: u64, reason: String) -> IngestError {
        IngestError::Message {
            path: self.path.clone(),
            topic: topic.to_owned(),
            index: self.index,
            log_time_ns,
            reason,
        }
    }

    fn finish_partial(&mut self, p: Partial) -> Option<Result<Frame, IngestError>> {
        if p.calibration.is_some() {
            self.last_calibration.clone_from(&p.calibration);
        }
        if p.camera_pose.is_some() {
            self.last_camera_pose = p.camera_pose;
        }
        let depth = p.depth?; // a timestamp without depth (e.g. a lone pose) is no frame
        let Some(calibration) = self.last_calibration.clone() else {
            let topic = self.map.calibration.clone();
            return Some(Err(self.message_error(
                &topic,
                p.log_time_ns,
                "no camera calibration before this frame".into(),
            )));
        };
        let k = calibration.k;
        let intrinsics = match PinholeIntrinsics::new(
            k[0],
            k[4],
            k[2],
            k[5],
            calibration.width as usize,
            calibration.height as usize,
        ) {
            Ok(i) => i,
            Err(e) => {
                let topic = self.map.calibration.clone();
                return Some(Err(self.message_error(
                    &topic,
                    p.log_time_ns,
                    e.to_string(),
                )));
            }
        };
        let frame = Frame {
            index: self.index,
            log_time_ns: p.log_time_ns,
            intrinsics,
            depth,
            mask: p.mask,
            world_from_camera: self.last_camera_pose,
            camera_from_gripper: p.gripper_pose,
            gripper_width_m: p.gripper_width_m,
            hand_keypoints_in_camera: p.hand,
            gt_camera_from_object: p.gt,
            gt_camera_from_gripper: p.gt_gripper,
        };
        self.index += 1;
        Some(Ok(frame))
    }

    fn fields(
        &mut self,
        channel: &ChannelInfo,
        t: u64,
        data: &[u8],
    ) -> Result<Fields, IngestError> {
        let topic = channel.topic.as_str();
        if !self.decoders.contains_key(&channel.channel_id) {
            let Some(schema) = &channel.schema else {
                return Err(self.message_error(
                    topic,
                    t,
                    "protobuf channel without a schema".into(),
                ));
            };
            let d = ProtobufDecoder::new(schema).map_err(|reason| IngestError::Schema {
                path: self.path.clone(),
                topic: topic.to_owned(),
                schema: schema.name.clone(),
                reason,
            })?;
            self.decoders.insert(channel.channel_id, d);
        }
        self.decoders[&channel.channel_id]
            .decode(data)
            .map_err(|r| self.message_error(topic, t, r))
    }

    fn json(&self, topic: &str, t: u64, data: &[u8]) -> Result<serde_json::Value, IngestError> {
        serde_json::from_slice(data)
            .map_err(|e| self.message_error(topic, t, format!("bad JSON: {e}")))
    }

    /// Takes one message into the frame being assembled.
    fn absorb(
        &mut self,
        role: Role,
        channel: &ChannelInfo,
        t: u64,
        data: &[u8],
    ) -> Result<(), IngestError> {
        let topic = channel.topic.as_str();
        let bad = |me: &Self, reason: String| me.message_error(topic, t, reason);
        match role {
            Role::Depth | Role::Mask => {
                let f = self.fields(channel, t, data)?;
                let img = RawImage::from_fields(&f).map_err(|r| bad(self, r))?;
                let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
                let encoding = img.encoding.as_str();
                let partial = self.partial.get_or_insert_with(Partial::default);
                match (role, encoding) {
                    (Role::Depth, "16UC1" | "mono16") => {
                        partial.depth =
                            Some(DepthBuffer::Millimetres(le_u16(&img.data, w, h, step)))
                    }
                    (Role::Depth, "32FC1") => {
                        partial.depth = Some(DepthBuffer::Metres(le_f32(&img.data, w, h, step)))
                    }
                    (Role::Mask, "16UC1" | "mono16") => {
                        partial.mask = Some(le_u16(&img.data, w, h, step))
                    }
                    (Role::Depth, other) => {
                        return Err(bad(
                            self,
                            format!("depth encoding {other:?} is neither 16UC1 nor 32FC1"),
                        ));
                    }
                    (_, other) => {
                        return Err(bad(self, format!("mask encoding {other:?} is not 16UC1")));
                    }
                }
            }
            Role::Calibration => {
                let f = self.fields(channel, t, data)?;
                let c = CameraCalibration::from_fields(&f).map_err(|r| bad(self, r))?;
                self.partial
                    .get_or_insert_with(Partial::default)
                    .calibration = Some(c);
            }
            Role::CameraPose | Role::GripperPose => {
                let f = self.fields(channel, t, data)?;
                let p = PoseInFrame::from_fields(&f).map_err(|r| bad(self, r))?;
                let (expected, slot) = match role {
                    Role::CameraPose => (
                        "world",
                        &mut self
                            .partial
                            .get_or_insert_with(Partial::default)
                            .camera_pose,
                    ),
                    _ => (
                        "camera",
                        &mut self
                            .partial
                            .get_or_insert_with(Partial::default)
                            .gripper_pose,
                    ),
                };
                if p.frame_id != expected {
                    return Err(bad(
                        self,
                        format!("pose in frame {:?}, expected {expected:?}", p.frame_id),
                    ));
                }
                *slot = Some(p.pose);
            }
            Role::GripperWidth => {
                let v = self.json(topic, t, data)?;
                let w = v
                    .get("width_m")
                    .and_then(serde_json::Value::as_f64)
                    .filter(|w| w.is_finite() && *w >= -MAX_NEGATIVE_WIDTH_M);
                // Finger joints settle a hair past closed: a width down to −1 mm reads as 0.
                let w = w
                    .ok_or_else(|| bad(self, "no finite width_m ≥ −1 mm".into()))?
                    .max(0.0);
                self.partial
                    .get_or_insert_with(Partial::default)
                    .gripper_width_m = Some(w);
            }
            Role::HandKeypoints => {
                let v = self.json(topic, t, data)?;
                let points: Option<Vec<Point3<f64>>> =
                    v.get("points").and_then(|p| p.as_array()).map(|rows| {
                        rows.iter()
                            .filter_map(|r| {
                                let a = r.as_array()?;
                                let c = |i: usize| {
                                    a.get(i)
                                        .and_then(serde_json::Value::as_f64)
                                        .filter(|x| x.is_finite())
                                };
                                Some(Point3::new(c(0)?, c(1)?, c(2)?))
                            })
                            .collect()
                    });
                match points {
                    Some(p) if p.len() == HAND_KEYPOINTS => {
                        self.partial.get_or_insert_with(Partial::default).hand = Some(p)
                    }
                    Some(p) => {
                        return Err(bad(
                            self,
                            format!(
                                "{} finite hand keypoints, expected {HAND_KEYPOINTS}",
                                p.len()
                            ),
                        ));
                    }
                    None => return Err(bad(self, "no points array".into())),
                }
            }
            Role::GtObjects => {
                let v = self.json(topic, t, data)?;
                let objects = v
                    .get("objects")
                    .and_then(|o| o.as_array())
                    .cloned()
                    .unwrap_or_default();
                for o in objects {
                    let name = o.get("name").and_then(|n| n.as_str());
                    let pose = o.get("camera_from_object").and_then(json_pose);
                    let (Some(name), Some(pose)) = (name, pose) else {
                        return Err(bad(
                            self,
                            "object without name or camera_from_object".into(),
                        ));
                    };
                    self.partial
                        .get_or_insert_with(Partial::default)
                        .gt
                        .insert(name.to_owned(), pose);
                }
            }
            Role::GtGripper => {
                let v = self.json(topic, t, data)?;
                let pose = v
                    .get("camera_from_tcp")
                    .and_then(json_pose)
                    .ok_or_else(|| bad(self, "no camera_from_tcp".into()))?;
                self.partial.get_or_insert_with(Partial::default).gt_gripper = Some(pose);
            }
        }
        Ok(())
    }

    /// The next frame; `None` at the end of the recording.
    pub fn next_frame(&mut self) -> Option<Result<Frame, IngestError>> {
        if self.done {
            return None;
        }
        loop {
            let Some(event) = self.stream.next_event() else {
                self.done = true;
                let p = self.partial.take()?;
                return self.finish_partial(p);
            };
            let (channel, log_time_ns, data) = match event {
                Ok(McapEvent::Message {
                    channel,
                    log_time_ns,
                    data,
                }) => (channel, log_time_ns, data),
                Ok(_) => continue,
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            };
            let Some(role) = self.role(&channel.topic) else {
                continue;
            };
            // A new timestamp closes the frame being assembled.
            let finished = match &self.partial {
                Some(p) if p.log_time_ns != log_time_ns => self.partial.take(),
                _ => None,
            };
            self.partial.get_or_insert_with(|| Partial {
                log_time_ns,
                ..Partial::default()
            });
            if let Err(e) = self.absorb(role, &channel, log_time_ns, &data) {
                self.done = true;
                return Some(Err(e));
            }
            if let Some(p) = finished
                && let Some(frame) = self.finish_partial(p)
            {
                return Some(frame);
            }
        }
    }
}

impl Iterator for FrameReader {
    type Item = Result<Frame, IngestError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_frame()
    }
}
