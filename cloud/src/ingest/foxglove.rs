//! Foxglove well-known schemas (RawImage, CompressedImage, CameraCalibration, PoseInFrame)
//! decoded from protobuf messages with the descriptor the recording itself carries, so any
//! writer's field numbering works. Field names follow the Foxglove schema definitions.

use std::sync::Arc;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use prost_reflect::{DescriptorPool, DynamicMessage, MessageDescriptor, ReflectMessage, Value};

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
        if seconds < 0 || !(0..1_000_000_000).contains(&nanos) {
            return Err(format!("timestamp {seconds} s {nanos} ns out of range"));
        }
        Ok(seconds as u64 * 1_000_000_000 + nanos as u64)
    }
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

/// Bytes per pixel of a raw image encoding this ingest understands.
pub fn bytes_per_pixel(encoding: &str) -> Option<u32> {
    match encoding {
        "rgb8" | "bgr8" | "8UC3" => Some(3),
        "rgba8" | "bgra8" => Some(4),
        "mono8" | "8UC1" => Some(1),
        "mono16" | "16UC1" => Some(2),
        "32FC1" => Some(4),
        _ => None,
    }
}

impl RawImage {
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
        if image.width == 0 || image.height == 0 {
            return Err(format!("zero-size image {}x{}", image.width, image.height));
        }
        let bpp = bytes_per_pixel(&image.encoding)
            .ok_or_else(|| format!("unknown image encoding {:?}", image.encoding))?;
        let row = u64::from(image.width) * u64::from(bpp);
        if u64::from(image.step) < row {
            return Err(format!(
                "step {} shorter than a row of {row} bytes",
                image.step
            ));
        }
        let expected = u64::from(image.step) * u64::from(image.height);
        if image.data.len() as u64 != expected {
            return Err(format!(
                "{} data bytes, expected step·height = {expected}",
                image.data.len()
            ));
        }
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
        if !matches!(image.format.as_str(), "png" | "jpeg" | "jpg") {
            return Err(format!(
                "unknown compressed image format {:?}",
                image.format
            ));
        }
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
        if cal.width == 0 || cal.height == 0 {
            return Err(format!(
                "zero-size calibration {}x{}",
                cal.width, cal.height
            ));
        }
        if !cal.k.iter().all(|v| v.is_finite()) || cal.k[0] <= 0.0 || cal.k[4] <= 0.0 {
            return Err(format!("K is not a pinhole matrix: {:?}", cal.k));
        }
        Ok(cal)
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
        let t = Translation3::new(p.f64("x")?, p.f64("y")?, p.f64("z")?);
        let q = Quaternion::new(q.f64("w")?, q.f64("x")?, q.f64("y")?, q.f64("z")?);
        let norm = q.norm();
        if !(t.vector.iter().all(|v| v.is_finite()) && norm.is_finite() && norm > 1e-6) {
            return Err("non-finite pose or zero quaternion".into());
        }
        Ok(Self {
            timestamp_ns: f.timestamp_ns("timestamp")?,
            frame_id: f.string("frame_id")?,
            pose: Isometry3::from_parts(t, UnitQuaternion::from_quaternion(q)),
        })
    }
}
