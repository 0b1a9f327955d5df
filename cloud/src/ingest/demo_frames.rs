//! Frames of a demo, assembled from the camera channels as they stream past: one [`Frame`]
//! per timestamp with depth, calibration and (when recorded) the instance mask and the
//! ground-truth object poses. Colour is not decoded here. Memory stays one frame deep.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use fmimic_shared::geometry::PinholeIntrinsics;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use super::error::IngestError;
use super::foxglove::{CameraCalibration, ProtobufDecoder, RawImage};
use super::mcap_stream::{McapEvent, McapStream};

/// Which topics hold what (the sim's names by default; a ROS bag maps its own).
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelMap {
    pub depth: String,
    pub calibration: String,
    pub mask: String,
    pub gt_objects: String,
}

impl Default for ChannelMap {
    fn default() -> Self {
        Self {
            depth: "/camera/depth".into(),
            calibration: "/camera/calibration".into(),
            mask: "/camera/mask".into(),
            gt_objects: "/gt/objects".into(),
        }
    }
}

/// Depth of one frame.
#[derive(Debug, Clone, PartialEq)]
pub enum DepthBuffer {
    Millimetres(Vec<u16>),
    Metres(Vec<f32>),
}

/// One frame: everything stamped with the same log time.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub index: u64,
    pub log_time_ns: u64,
    pub intrinsics: PinholeIntrinsics,
    pub depth: DepthBuffer,
    pub mask: Option<Vec<u16>>,
    /// Ground truth (evaluation only): object name → `camera_from_object`.
    pub gt_camera_from_object: BTreeMap<String, Isometry3<f64>>,
}

#[derive(Default)]
struct Partial {
    log_time_ns: u64,
    calibration: Option<CameraCalibration>,
    depth: Option<DepthBuffer>,
    mask: Option<Vec<u16>>,
    gt: BTreeMap<String, Isometry3<f64>>,
}

/// Streams [`Frame`]s from a recording.
pub struct FrameReader {
    path: PathBuf,
    stream: McapStream<File>,
    map: ChannelMap,
    decoders: BTreeMap<u16, ProtobufDecoder>,
    partial: Option<Partial>,
    last_calibration: Option<CameraCalibration>,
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

fn json_pose(v: &serde_json::Value) -> Option<Isometry3<f64>> {
    let p = v.get("position")?.as_array()?;
    let q = v.get("orientation")?.as_array()?;
    let f = |a: &Vec<serde_json::Value>, i: usize| a.get(i).and_then(serde_json::Value::as_f64);
    let t = Translation3::new(f(p, 0)?, f(p, 1)?, f(p, 2)?);
    // Quaternions in the JSON channels are [w, x, y, z] (docs/FORMATS.md).
    let q = Quaternion::new(f(q, 0)?, f(q, 1)?, f(q, 2)?, f(q, 3)?);
    (q.norm() > 1e-9 && t.vector.iter().all(|x| x.is_finite()))
        .then(|| Isometry3::from_parts(t, UnitQuaternion::from_quaternion(q)))
}

impl FrameReader {
    /// Opens a recording. With `read_gt`, frames carry the `/gt/objects` poses (evaluation).
    pub fn open(path: &Path, map: ChannelMap, read_gt: bool) -> Result<Self, IngestError> {
        Ok(Self {
            path: path.to_owned(),
            stream: McapStream::open(path)?,
            map,
            decoders: BTreeMap::new(),
            partial: None,
            last_calibration: None,
            index: 0,
            read_gt,
            done: false,
        })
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
        let calibration = match p.calibration.or_else(|| self.last_calibration.clone()) {
            Some(c) => c,
            None => {
                return Some(Err(self.message_error(
                    &self.map.calibration.clone(),
                    p.log_time_ns,
                    "no camera calibration before this frame".into(),
                )));
            }
        };
        self.last_calibration = Some(calibration.clone());
        let depth = p.depth?; // a timestamp without depth (e.g. a lone pose) is no frame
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
                    &self.map.calibration.clone(),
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
            gt_camera_from_object: p.gt,
        };
        self.index += 1;
        Some(Ok(frame))
    }

    fn decode_image(
        &mut self,
        channel_id: u16,
        schema: &std::sync::Arc<super::SchemaInfo>,
        topic: &str,
        t: u64,
        data: &[u8],
    ) -> Result<RawImage, IngestError> {
        if !self.decoders.contains_key(&channel_id) {
            let d = ProtobufDecoder::new(schema).map_err(|reason| IngestError::Schema {
                path: self.path.clone(),
                topic: topic.to_owned(),
                schema: schema.name.clone(),
                reason,
            })?;
            self.decoders.insert(channel_id, d);
        }
        let fields = self.decoders[&channel_id]
            .decode(data)
            .map_err(|r| self.message_error(topic, t, r))?;
        if schema.name == "foxglove.CameraCalibration" {
            return Err(self.message_error(topic, t, "calibration decoded as an image".into()));
        }
        RawImage::from_fields(&fields).map_err(|r| self.message_error(topic, t, r))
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
            let topic = channel.topic.as_str();
            let is_camera =
                topic == self.map.depth || topic == self.map.calibration || topic == self.map.mask;
            let is_gt = self.read_gt && topic == self.map.gt_objects;
            if !(is_camera || is_gt) {
                continue;
            }
            // A new timestamp closes the frame being assembled.
            let mut finished = None;
            if self
                .partial
                .as_ref()
                .is_some_and(|p| p.log_time_ns != log_time_ns)
            {
                finished = self.partial.take();
            }
            let partial = self.partial.get_or_insert_with(|| Partial {
                log_time_ns,
                ..Partial::default()
            });
            let _ = partial;
            let result: Result<(), IngestError> = (|| {
                if is_gt {
                    let v: serde_json::Value = serde_json::from_slice(&data)
                        .map_err(|e| self.message_error(topic, log_time_ns, e.to_string()))?;
                    let objects = v
                        .get("objects")
                        .and_then(|o| o.as_array())
                        .cloned()
                        .unwrap_or_default();
                    for o in objects {
                        let (Some(name), Some(pose)) = (
                            o.get("name").and_then(|n| n.as_str()),
                            o.get("camera_from_object").and_then(json_pose),
                        ) else {
                            return Err(self.message_error(
                                topic,
                                log_time_ns,
                                "object without name or camera_from_object".into(),
                            ));
                        };
                        if let Some(p) = self.partial.as_mut() {
                            p.gt.insert(name.to_owned(), pose);
                        }
                    }
                    return Ok(());
                }
                let Some(schema) = channel.schema.clone() else {
                    return Err(self.message_error(
                        topic,
                        log_time_ns,
                        "camera channel without a schema".into(),
                    ));
                };
                if topic == self.map.calibration {
                    if !self.decoders.contains_key(&channel.channel_id) {
                        let d = ProtobufDecoder::new(&schema).map_err(|reason| {
                            IngestError::Schema {
                                path: self.path.clone(),
                                topic: topic.to_owned(),
                                schema: schema.name.clone(),
                                reason,
                            }
                        })?;
                        self.decoders.insert(channel.channel_id, d);
                    }
                    let f = self.decoders[&channel.channel_id]
                        .decode(&data)
                        .map_err(|r| self.message_error(topic, log_time_ns, r))?;
                    let c = CameraCalibration::from_fields(&f)
                        .map_err(|r| self.message_error(topic, log_time_ns, r))?;
                    if let Some(p) = self.partial.as_mut() {
                        p.calibration = Some(c);
                    }
                    return Ok(());
                }
                let img =
                    self.decode_image(channel.channel_id, &schema, topic, log_time_ns, &data)?;
                let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
                if topic == self.map.depth {
                    let depth = match img.encoding.as_str() {
                        "16UC1" | "mono16" => {
                            DepthBuffer::Millimetres(le_u16(&img.data, w, h, step))
                        }
                        "32FC1" => DepthBuffer::Metres(le_f32(&img.data, w, h, step)),
                        other => {
                            return Err(self.message_error(
                                topic,
                                log_time_ns,
                                format!("depth encoding {other:?} is neither 16UC1 nor 32FC1"),
                            ));
                        }
                    };
                    if let Some(p) = self.partial.as_mut() {
                        p.depth = Some(depth);
                    }
                } else {
                    if !matches!(img.encoding.as_str(), "16UC1" | "mono16") {
                        return Err(self.message_error(
                            topic,
                            log_time_ns,
                            format!("mask encoding {:?} is not 16UC1", img.encoding),
                        ));
                    }
                    if let Some(p) = self.partial.as_mut() {
                        p.mask = Some(le_u16(&img.data, w, h, step));
                    }
                }
                Ok(())
            })();
            if let Err(e) = result {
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
