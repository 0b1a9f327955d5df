//! Frames of a demo, assembled from the camera channels as they stream past: one [`Frame`]
//! per timestamp with depth, calibration and, when recorded, the colour image, instance mask,
//! camera pose, gripper pose and width or hand keypoints, and the ground truth. Memory stays
//! `sync_window` frames deep (one for the sim's recordings).
//!
//! Bad input is an [`IngestError`] naming the channel and the frame (index and time): a
//! missing calibration, an unknown encoding, a depth or mask whose size is not the
//! calibration's, a non-finite pose, an image over the [`IngestLimits`], a recording without
//! a single depth frame. A mask with no labelled pixel is a valid frame whose object set is
//! empty (everything may leave the view); steps that need an object then say so.

use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::path::{Path, PathBuf};

use fmimic_shared::geometry::{
    BackProjectionOptions, DepthImage, GeometryError, InstanceMask, PinholeIntrinsics,
    back_project_depth,
};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};

use super::channel_map::{ChannelMap, FrameSync};
use super::error::IngestError;
use super::foxglove::CameraCalibration;
use super::image_decode::{ColorImage, color_from_compressed, depth_mm_from_compressed};
use super::limits::IngestLimits;
use super::mcap_stream::{ChannelInfo, McapEvent, McapStream};
use super::message_decode::{ChannelDecoder, Decoded};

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

/// Most topics listed in a "no frames" error.
const LISTED_TOPICS: usize = 12;

/// One frame: everything stamped with the same time.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub index: u64,
    pub log_time_ns: u64,
    pub intrinsics: PinholeIntrinsics,
    pub depth: DepthBuffer,
    /// The colour image as rgb8, when the recording has one (and the reader decodes colour).
    /// The sim's colour shares the depth camera; a driver's may have its own size.
    pub color: Option<ColorImage>,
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

/// An image of the frame being assembled, with the topic it came from (for size errors).
#[derive(Debug)]
struct Sized<T> {
    /// The stamp of the message itself (a frame's time is its depth's).
    stamp_ns: u64,
    width: u32,
    height: u32,
    topic: String,
    value: T,
}

#[derive(Default)]
struct Partial {
    calibration: Option<CameraCalibration>,
    depth: Option<Sized<DepthBuffer>>,
    color: Option<ColorImage>,
    mask: Option<Sized<Vec<u16>>>,
    camera_pose: Option<Isometry3<f64>>,
    gripper_pose: Option<Isometry3<f64>>,
    gripper_width_m: Option<f64>,
    hand: Option<Vec<Point3<f64>>>,
    gt: BTreeMap<String, Isometry3<f64>>,
    gt_gripper: Option<Isometry3<f64>>,
}

/// What a topic carries, per the channel map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Color,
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

/// Streams [`Frame`]s from a recording.
pub struct FrameReader {
    path: PathBuf,
    stream: McapStream<File>,
    map: ChannelMap,
    limits: IngestLimits,
    decoders: BTreeMap<u16, ChannelDecoder>,
    /// Frames being assembled, by stamp (at most `map.sync_window`).
    pending: BTreeMap<u64, Partial>,
    ready: VecDeque<Result<Frame, IngestError>>,
    /// Stamp of the last frame closed: later messages must be newer.
    closed_through: Option<u64>,
    last_calibration: Option<CameraCalibration>,
    last_camera_pose: Option<Isometry3<f64>>,
    index: u64,
    late_messages: u64,
    read_gt: bool,
    decode_color: bool,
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

/// A message's content, decoded but not yet placed in a frame.
enum Content {
    Decoded(Decoded),
    Json(serde_json::Value),
}

impl FrameReader {
    /// Opens a recording. With `read_gt`, frames carry the `/gt/…` poses (evaluation only).
    pub fn open(path: &Path, map: ChannelMap, read_gt: bool) -> Result<Self, IngestError> {
        Self::open_with_limits(path, map, read_gt, IngestLimits::default())
    }

    /// [`FrameReader::open`] under other bounds.
    pub fn open_with_limits(
        path: &Path,
        map: ChannelMap,
        read_gt: bool,
        limits: IngestLimits,
    ) -> Result<Self, IngestError> {
        Ok(Self {
            path: path.to_owned(),
            stream: McapStream::open_with_limits(path, limits)?,
            map,
            limits,
            decoders: BTreeMap::new(),
            pending: BTreeMap::new(),
            ready: VecDeque::new(),
            closed_through: None,
            last_calibration: None,
            last_camera_pose: None,
            index: 0,
            late_messages: 0,
            read_gt,
            decode_color: true,
            done: false,
        })
    }

    /// Frames without colour (`Frame::color` stays `None`; nothing is decoded for it).
    pub fn without_color(mut self) -> Self {
        self.decode_color = false;
        self.stream.skip_topic(&self.map.color);
        self
    }

    /// Messages dropped because they came after their frame was closed (`header_stamp` sync).
    pub fn late_messages(&self) -> u64 {
        self.late_messages
    }

    fn role(&self, topic: &str) -> Option<Role> {
        if topic.is_empty() {
            return None;
        }
        let m = &self.map;
        let role = [
            (&m.color, Role::Color),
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
        match role {
            Role::GtObjects | Role::GtGripper if !self.read_gt => None,
            Role::Color if !self.decode_color => None,
            _ => Some(role),
        }
    }

    fn message_error(&self, topic: &str, stamp_ns: u64, reason: String) -> IngestError {
        IngestError::Message {
            path: self.path.clone(),
            topic: topic.to_owned(),
            index: self.index,
            log_time_ns: stamp_ns,
            reason,
        }
    }

    /// Closes the frame of `stamp`: a frame if it has depth (checked against the calibration).
    fn finish_partial(&mut self, stamp: u64, p: Partial) -> Option<Result<Frame, IngestError>> {
        self.closed_through = Some(stamp);
        if p.calibration.is_some() {
            self.last_calibration.clone_from(&p.calibration);
        }
        if p.camera_pose.is_some() {
            self.last_camera_pose = p.camera_pose;
        }
        let depth = p.depth?; // a stamp without depth (e.g. a lone pose) is no frame
        let calibration_topic = self.map.calibration.clone();
        let Some(calibration) = self.last_calibration.clone() else {
            return Some(Err(self.message_error(
                &calibration_topic,
                stamp,
                format!(
                    "no camera calibration before this frame (depth on {})",
                    depth.topic
                ),
            )));
        };
        if (depth.width, depth.height) != (calibration.width, calibration.height) {
            return Some(Err(self.message_error(
                &depth.topic,
                stamp,
                format!(
                    "depth image {}x{} but calibration {}x{}",
                    depth.width, depth.height, calibration.width, calibration.height
                ),
            )));
        }
        if let Some(mask) = &p.mask
            && (mask.width, mask.height) != (depth.width, depth.height)
        {
            return Some(Err(self.message_error(
                &mask.topic,
                stamp,
                format!(
                    "mask {}x{} but depth {}x{}",
                    mask.width, mask.height, depth.width, depth.height
                ),
            )));
        }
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
                return Some(Err(self.message_error(
                    &calibration_topic,
                    stamp,
                    e.to_string(),
                )));
            }
        };
        let frame = Frame {
            index: self.index,
            log_time_ns: depth.stamp_ns,
            intrinsics,
            depth: depth.value,
            color: p.color,
            mask: p.mask.map(|m| m.value),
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

    /// Decodes a message of a role (the decoder of its channel is built on first use).
    fn decode(
        &mut self,
        role: Role,
        channel: &ChannelInfo,
        log_time_ns: u64,
        data: &[u8],
    ) -> Result<Content, IngestError> {
        let topic = channel.topic.as_str();
        if matches!(
            role,
            Role::GripperWidth | Role::HandKeypoints | Role::GtObjects | Role::GtGripper
        ) {
            if channel.message_encoding != "json" {
                return Err(self.message_error(
                    topic,
                    log_time_ns,
                    format!(
                        "message encoding {:?}, expected json",
                        channel.message_encoding
                    ),
                ));
            }
            return serde_json::from_slice(data)
                .map(Content::Json)
                .map_err(|e| self.message_error(topic, log_time_ns, format!("bad JSON: {e}")));
        }
        if !self.decoders.contains_key(&channel.channel_id) {
            let d = ChannelDecoder::new(channel).map_err(|reason| IngestError::Schema {
                path: self.path.clone(),
                topic: topic.to_owned(),
                schema: channel
                    .schema
                    .as_ref()
                    .map_or_else(|| "(none)".to_owned(), |s| s.name.clone()),
                reason,
            })?;
            self.decoders.insert(channel.channel_id, d);
        }
        self.decoders[&channel.channel_id]
            .decode(data)
            .map(Content::Decoded)
            .map_err(|r| self.message_error(topic, log_time_ns, r))
    }

    /// The stamp that places a message in its frame.
    fn stamp(&self, content: &Content, log_time_ns: u64) -> u64 {
        match (self.map.sync, content) {
            (FrameSync::LogTime, _) => log_time_ns,
            (FrameSync::HeaderStamp, Content::Decoded(d)) => d.stamp_ns(),
            (FrameSync::HeaderStamp, Content::Json(v)) => v
                .get("timestamp_ns")
                .and_then(serde_json::Value::as_u64)
                .unwrap_or(log_time_ns),
        }
    }

    /// The pending frame a message of `stamp` joins (created if need be); `None` if it is late.
    fn slot(&mut self, topic: &str, stamp: u64) -> Result<Option<u64>, IngestError> {
        if self.closed_through.is_some_and(|c| stamp <= c) {
            if self.map.sync == FrameSync::LogTime {
                let reason = format!(
                    "log time goes back to {stamp} ns after frames up to {} ns",
                    self.closed_through.unwrap_or(0)
                );
                return Err(self.message_error(topic, stamp, reason));
            }
            self.late_messages += 1;
            return Ok(None);
        }
        if self.pending.contains_key(&stamp) {
            return Ok(Some(stamp));
        }
        let tolerance = self.map.sync_tolerance_ns;
        let nearest = self
            .pending
            .keys()
            .map(|&k| (k.abs_diff(stamp), k))
            .filter(|&(d, _)| d <= tolerance)
            .min()
            .map(|(_, k)| k);
        if let Some(k) = nearest {
            return Ok(Some(k));
        }
        if self.pending.len() >= self.map.sync_window
            && self
                .pending
                .keys()
                .next()
                .is_some_and(|&first| stamp < first)
        {
            self.late_messages += 1;
            return Ok(None);
        }
        self.pending.insert(stamp, Partial::default());
        // Close the oldest frames beyond the window (before filling the new one, so errors
        // name the right frame).
        while self.pending.len() > self.map.sync_window {
            let Some((k, p)) = self.pending.pop_first() else {
                break;
            };
            if let Some(frame) = self.finish_partial(k, p) {
                self.ready.push_back(Ok(frame?));
            }
        }
        Ok(Some(stamp))
    }

    /// Takes one decoded message into the frame being assembled.
    fn absorb(
        &mut self,
        role: Role,
        topic: &str,
        key: u64,
        stamp: u64,
        content: Content,
    ) -> Result<(), IngestError> {
        let (path, index) = (self.path.clone(), self.index);
        let bad = |reason: String| IngestError::Message {
            path: path.clone(),
            topic: topic.to_owned(),
            index,
            log_time_ns: stamp,
            reason,
        };
        let limits = self.limits;
        let Some(p) = self.pending.get_mut(&key) else {
            return Ok(());
        };
        match (role, content) {
            (Role::Color, Content::Decoded(Decoded::Raw(img))) => {
                let color = img.pixels().to_rgb8(&limits);
                p.color = Some(color.map_err(&bad)?);
            }
            (Role::Color, Content::Decoded(Decoded::Compressed(img))) => {
                let color = color_from_compressed(&img.format, &img.data, &limits);
                p.color = Some(color.map_err(&bad)?);
            }
            (Role::Depth, Content::Decoded(Decoded::Raw(img))) => {
                let pixels = img.pixels();
                let value = match img.encoding.as_str() {
                    "16UC1" | "mono16" => pixels.to_u16(&limits).map(DepthBuffer::Millimetres),
                    "32FC1" => pixels.to_f32(&limits).map(DepthBuffer::Metres),
                    other => Err(format!(
                        "depth encoding {other:?} is neither 16UC1 nor 32FC1"
                    )),
                };
                p.depth = Some(Sized {
                    stamp_ns: stamp,
                    width: img.width,
                    height: img.height,
                    topic: topic.to_owned(),
                    value: value.map_err(&bad)?,
                });
            }
            (Role::Depth, Content::Decoded(Decoded::Compressed(img))) => {
                let (width, height, mm) = depth_mm_from_compressed(&img.format, &img.data, &limits)
                    .map_err(|r| bad(format!("depth: {r}")))?;
                p.depth = Some(Sized {
                    stamp_ns: stamp,
                    width,
                    height,
                    topic: topic.to_owned(),
                    value: DepthBuffer::Millimetres(mm),
                });
            }
            (Role::Mask, Content::Decoded(Decoded::Raw(img))) => {
                if !matches!(img.encoding.as_str(), "16UC1" | "mono16") {
                    return Err(bad(format!(
                        "mask encoding {:?} is not 16UC1",
                        img.encoding
                    )));
                }
                let ids = img.pixels().to_u16(&limits).map_err(&bad)?;
                p.mask = Some(Sized {
                    stamp_ns: stamp,
                    width: img.width,
                    height: img.height,
                    topic: topic.to_owned(),
                    value: ids,
                });
            }
            (Role::Mask, Content::Decoded(Decoded::Compressed(img))) => {
                let (width, height, ids) =
                    depth_mm_from_compressed(&img.format, &img.data, &limits)
                        .map_err(|r| bad(format!("mask: {r}")))?;
                p.mask = Some(Sized {
                    stamp_ns: stamp,
                    width,
                    height,
                    topic: topic.to_owned(),
                    value: ids,
                });
            }
            (Role::Calibration, Content::Decoded(Decoded::Calibration(c))) => {
                p.calibration = Some(c);
            }
            (Role::CameraPose | Role::GripperPose, Content::Decoded(Decoded::Pose(pose))) => {
                let (expected, slot) = match role {
                    Role::CameraPose => (&self.map.camera_pose_frame, &mut p.camera_pose),
                    _ => (&self.map.gripper_pose_frame, &mut p.gripper_pose),
                };
                if !expected.is_empty() && pose.frame_id != *expected {
                    let reason =
                        format!("pose in frame {:?}, expected {expected:?}", pose.frame_id);
                    return Err(bad(reason));
                }
                *slot = Some(pose.pose);
            }
            (Role::GripperWidth, Content::Json(v)) => {
                let w = v
                    .get("width_m")
                    .and_then(serde_json::Value::as_f64)
                    .filter(|w| w.is_finite() && *w >= -MAX_NEGATIVE_WIDTH_M);
                // Finger joints settle a hair past closed: a width down to −1 mm reads as 0.
                let Some(w) = w else {
                    return Err(bad("no finite width_m ≥ −1 mm".into()));
                };
                p.gripper_width_m = Some(w.max(0.0));
            }
            (Role::HandKeypoints, Content::Json(v)) => {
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
                    Some(points) if points.len() == HAND_KEYPOINTS => p.hand = Some(points),
                    Some(points) => {
                        let reason = format!(
                            "{} finite hand keypoints, expected {HAND_KEYPOINTS}",
                            points.len()
                        );
                        return Err(bad(reason));
                    }
                    None => return Err(bad("no points array".into())),
                }
            }
            (Role::GtObjects, Content::Json(v)) => {
                let objects = v.get("objects").and_then(|o| o.as_array());
                for o in objects.into_iter().flatten() {
                    let name = o.get("name").and_then(|n| n.as_str());
                    let pose = o.get("camera_from_object").and_then(json_pose);
                    let (Some(name), Some(pose)) = (name, pose) else {
                        let reason = "object without name or camera_from_object".into();
                        return Err(bad(reason));
                    };
                    p.gt.insert(name.to_owned(), pose);
                }
            }
            (Role::GtGripper, Content::Json(v)) => {
                let Some(pose) = v.get("camera_from_tcp").and_then(json_pose) else {
                    return Err(bad("no camera_from_tcp".into()));
                };
                p.gt_gripper = Some(pose);
            }
            (role, Content::Decoded(d)) => {
                let what = match d {
                    Decoded::Raw(_) => "a raw image",
                    Decoded::Compressed(_) => "a compressed image",
                    Decoded::Calibration(_) => "a camera calibration",
                    Decoded::Pose(_) => "a pose",
                };
                return Err(bad(format!("the {role:?} channel holds {what}")));
            }
            (role, Content::Json(_)) => {
                return Err(bad(format!("the {role:?} channel holds JSON")));
            }
        }
        Ok(())
    }

    /// Reads one message into the pending frames.
    fn take_message(
        &mut self,
        channel: &ChannelInfo,
        log_time_ns: u64,
        data: &[u8],
    ) -> Result<(), IngestError> {
        let Some(role) = self.role(&channel.topic) else {
            return Ok(());
        };
        let content = self.decode(role, channel, log_time_ns, data)?;
        let stamp = self.stamp(&content, log_time_ns);
        let Some(key) = self.slot(&channel.topic, stamp)? else {
            return Ok(());
        };
        self.absorb(role, &channel.topic, key, stamp, content)
    }

    /// The error of a recording that ended without a single frame.
    fn no_frames(&self) -> IngestError {
        let mut topics: Vec<String> = self.stream.channels().map(|c| c.topic.clone()).collect();
        let more = topics.len().saturating_sub(LISTED_TOPICS);
        topics.truncate(LISTED_TOPICS);
        if more > 0 {
            topics.push(format!("… {more} more"));
        }
        IngestError::NoFrames {
            path: self.path.clone(),
            topic: self.map.depth.clone(),
            topics,
        }
    }

    fn fail(&mut self, e: IngestError) {
        self.done = true;
        self.ready.push_back(Err(e));
    }

    /// The next frame; `None` at the end of the recording.
    pub fn next_frame(&mut self) -> Option<Result<Frame, IngestError>> {
        loop {
            if let Some(frame) = self.ready.pop_front() {
                if frame.is_err() {
                    self.done = true;
                    self.ready.clear();
                }
                return Some(frame);
            }
            if self.done {
                return None;
            }
            match self.stream.next_event() {
                None => {
                    self.done = true;
                    while let Some((k, p)) = self.pending.pop_first() {
                        if let Some(frame) = self.finish_partial(k, p) {
                            let failed = frame.is_err();
                            self.ready.push_back(frame);
                            if failed {
                                break;
                            }
                        }
                    }
                    if self.index == 0 && self.ready.is_empty() {
                        self.ready.push_back(Err(self.no_frames()));
                    }
                }
                Some(Err(e)) => self.fail(e),
                Some(Ok(McapEvent::Message {
                    channel,
                    log_time_ns,
                    data,
                })) => {
                    if let Err(e) = self.take_message(&channel, log_time_ns, &data) {
                        self.fail(e);
                    }
                }
                Some(Ok(_)) => {}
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
