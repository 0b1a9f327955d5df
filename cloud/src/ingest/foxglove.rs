//! Foxglove well-known schemas (RawImage, CompressedImage, CameraCalibration, PoseInFrame)
//! decoded from protobuf messages with the descriptor the recording itself carries, so any
//! writer's field numbering works. Field names follow the Foxglove schema definitions.

use std::sync::Arc;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use prost_reflect::{DescriptorPool, DynamicMessage, MessageDescriptor, ReflectMessage, Value};

pub use super::image_decode::bytes_per_pixel;
use super::image_decode::{CompressedFormat, RawPixels};
use super::limits::IngestLimits;
use super::mcap_stream::SchemaInfo;

/// A decoder for one protobuf schema of a recording.
#[derive(Debug, Clone)]
pub struct ProtobufDecoder {
    descriptor: MessageDescriptor,
}

impl ProtobufDecoder {
    /// Builds the decoder of `schema` (encoding `protobuf`, data a `FileDescriptorSet`).
    pub fn new(schema: &Arc<SchemaInfo>) -> Result<Self, String> {
        if schema.encoding != "protobuf" {
            return Err(format!(
                "schema encoding {:?} is not protobuf",
                schema.encoding
            ));
        }
        let pool = DescriptorPool::decode(schema.data.as_slice())
            .map_err(|e| format!("bad FileDescriptorSet: {e}"))?;
        let descriptor = pool
            .get_message_by_name(&schema.name)
            .ok_or_else(|| format!("descriptor set has no message {}", schema.name))?;
        Ok(Self { descriptor })
    }

    pub fn decode(&self, data: &[u8]) -> Result<Fields, String> {
        DynamicMessage::decode(self.descriptor.clone(), data)
            .map(Fields)
            .map_err(|e| format!("bad protobuf: {e}"))
    }
}

/// A decoded message, read by field name.
#[derive(Debug, Clone)]
pub struct Fields(DynamicMessage);

impl Fields {
    fn get(&self, name: &str) -> Result<Value, String> {
        if self.0.descriptor().get_field_by_name(name).is_none() {
            return Err(format!(
                "message {} has no field {name}",
                self.0.descriptor().full_name()
            ));
        }
        self.0
            .get_field_by_name(name)
            .map(|v| v.into_owned())
            .ok_or_else(|| format!("field {name} missing"))
    }

    pub fn u32(&self, name: &str) -> Result<u32, String> {
        self.get(name)?
            .as_u32()
            .ok_or_else(|| format!("field {name} is not uint32"))
    }

    pub fn f64(&self, name: &str) -> Result<f64, String> {
        let v = self.get(name)?;
        v.as_f64()
            .or_else(|| v.as_f32().map(f64::from))
            .ok_or_else(|| format!("field {name} is not a float"))
    }

    pub fn string(&self, name: &str) -> Result<String, String> {
        self.get(name)?
            .as_str()
            .map(str::to_owned)
            .ok_or_else(|| format!("field {name} is not a string"))
    }

    pub fn bytes(&self, name: &str) -> Result<Vec<u8>, String> {
        self.get(name)?
            .as_bytes()
            .map(|b| b.to_vec())
            .ok_or_else(|| format!("field {name} is not bytes"))
    }

    pub fn f64_list(&self, name: &str) -> Result<Vec<f64>, String> {
        let v = self.get(name)?;
        let list = v
            .as_list()
            .ok_or_else(|| format!("field {name} is not a list"))?;
        list.iter()
            .map(|x| {
                x.as_f64()
                    .ok_or_else(|| format!("field {name} holds a non-double"))
            })
            .collect()
    }

    pub fn message(&self, name: &str) -> Result<Fields, String> {
        self.get(name)?
            .as_message()
            .cloned()
            .map(Fields)
            .ok_or_else(|| format!("field {name} is not a message"))
    }

    /// A `google.protobuf.Timestamp` field in nanoseconds.
    pub fn timestamp_ns(&self, name: &str) -> Result<u64, String> {
        let t = self.message(name)?;
        let seconds = t
            .get("seconds")?
            .as_i64()
            .ok_or("timestamp seconds is not int64")?;
        let nanos = t
            .get("nanos")?
            .as_i32()
            .ok_or("timestamp nanos is not int32")?;
        stamp_ns(seconds, i64::from(nanos))
    }
}

/// A (seconds, nanoseconds) stamp in nanoseconds; negative or overflowing stamps are refused.
pub fn stamp_ns(seconds: i64, nanos: i64) -> Result<u64, String> {
    let out_of_range = || format!("timestamp {seconds} s {nanos} ns out of range");
    if seconds < 0 || !(0..1_000_000_000).contains(&nanos) {
        return Err(out_of_range());
    }
    (seconds as u64)
        .checked_mul(1_000_000_000)
        .and_then(|s| s.checked_add(nanos as u64))
        .ok_or_else(out_of_range)
}

/// `foxglove.RawImage`.
#[derive(Debug, Clone, PartialEq)]
pub struct RawImage {
    pub timestamp_ns: u64,
    pub frame_id: String,
    pub width: u32,
    pub height: u32,
    pub encoding: String,
    pub step: u32,
    pub data: Vec<u8>,
}

impl RawImage {
    /// The pixel buffer (Foxglove images are little-endian).
    pub fn pixels(&self) -> RawPixels<'_> {
        RawPixels {
            width: self.width,
            height: self.height,
            step: self.step,
            encoding: &self.encoding,
            big_endian: false,
            data: &self.data,
        }
    }

    /// Reads and checks a RawImage: known encoding, `step ≥ width·bpp`, `data = step·height`.
    pub fn from_fields(f: &Fields) -> Result<Self, String> {
        let image = Self {
            timestamp_ns: f.timestamp_ns("timestamp")?,
            frame_id: f.string("frame_id")?,
            width: f.u32("width")?,
            height: f.u32("height")?,
            encoding: f.string("encoding")?,
            step: f.u32("step")?,
            data: f.bytes("data")?,
        };
        image.pixels().check(&IngestLimits::default())?;
        Ok(image)
    }
}

/// `foxglove.CompressedImage`.
#[derive(Debug, Clone, PartialEq)]
pub struct CompressedImage {
    pub timestamp_ns: u64,
    pub frame_id: String,
    pub format: String,
    pub data: Vec<u8>,
}

impl CompressedImage {
    pub fn from_fields(f: &Fields) -> Result<Self, String> {
        let image = Self {
            timestamp_ns: f.timestamp_ns("timestamp")?,
            frame_id: f.string("frame_id")?,
            format: f.string("format")?,
            data: f.bytes("data")?,
        };
        CompressedFormat::parse(&image.format)?;
        if image.data.is_empty() {
            return Err("empty compressed image".into());
        }
        Ok(image)
    }
}

/// `foxglove.CameraCalibration` (pinhole part: K, size, frame).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraCalibration {
    pub timestamp_ns: u64,
    pub frame_id: String,
    pub width: u32,
    pub height: u32,
    pub distortion_model: String,
    pub d: Vec<f64>,
    /// Row-major 3×3 intrinsic matrix.
    pub k: [f64; 9],
}

impl CameraCalibration {
    pub fn from_fields(f: &Fields) -> Result<Self, String> {
        let k: [f64; 9] = f
            .f64_list("K")?
            .try_into()
            .map_err(|v: Vec<f64>| format!("K has {} values, not 9", v.len()))?;
        let cal = Self {
            timestamp_ns: f.timestamp_ns("timestamp")?,
            frame_id: f.string("frame_id")?,
            width: f.u32("width")?,
            height: f.u32("height")?,
            distortion_model: f.string("distortion_model")?,
            d: f.f64_list("D")?,
            k,
        };
        cal.validated()
    }

    /// Checks the size against the limits and that K is a pinhole matrix.
    pub fn validated(self) -> Result<Self, String> {
        IngestLimits::default()
            .check_image(self.width, self.height)
            .map_err(|e| format!("calibration: {e}"))?;
        let k = &self.k;
        if !k.iter().all(|v| v.is_finite()) || k[0] <= 0.0 || k[4] <= 0.0 {
            return Err(format!("K is not a pinhole matrix: {k:?}"));
        }
        Ok(self)
    }
}

/// `foxglove.PoseInFrame`: `frame_from_child`, where `frame_id` names the parent frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseInFrame {
    pub timestamp_ns: u64,
    pub frame_id: String,
    pub pose: Isometry3<f64>,
}

impl PoseInFrame {
    pub fn from_fields(f: &Fields) -> Result<Self, String> {
        let pose = f.message("pose")?;
        let p = pose.message("position")?;
        let q = pose.message("orientation")?;
        Ok(Self {
            timestamp_ns: f.timestamp_ns("timestamp")?,
            frame_id: f.string("frame_id")?,
            pose: pose_from_parts(
                [p.f64("x")?, p.f64("y")?, p.f64("z")?],
                [q.f64("w")?, q.f64("x")?, q.f64("y")?, q.f64("z")?],
            )?,
        })
    }
}

/// A pose from a translation and a `[w, x, y, z]` quaternion (normalised); NaN, infinite or
/// zero quaternions are refused.
pub fn pose_from_parts(t: [f64; 3], q_wxyz: [f64; 4]) -> Result<Isometry3<f64>, String> {
    let [w, x, y, z] = q_wxyz;
    let q = Quaternion::new(w, x, y, z);
    let norm = q.norm();
    if !(t.iter().all(|v| v.is_finite()) && norm.is_finite() && norm > 1e-6) {
        return Err(format!(
            "non-finite pose or zero quaternion: t = {t:?}, q = {q_wxyz:?}"
        ));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}
