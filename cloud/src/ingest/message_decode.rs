//! One decoder per channel for the camera and pose messages, whichever way they were written:
//! Foxglove protobuf (`foxglove.RawImage`, `CompressedImage`, `CameraCalibration`,
//! `PoseInFrame`) or ROS 2 CDR (`sensor_msgs/msg/Image`, `CompressedImage`, `CameraInfo`,
//! `geometry_msgs/msg/PoseStamped`, `TransformStamped`). Both decode to the same values.

use nalgebra::Isometry3;

use super::foxglove::{
    CameraCalibration, CompressedImage, PoseInFrame, ProtobufDecoder, RawImage, pose_from_parts,
    stamp_ns,
};
use super::image_decode::RawPixels;
use super::mcap_stream::ChannelInfo;
use super::ros2_cdr::CdrReader;

/// A raw image with its byte order (Foxglove images are little-endian).
#[derive(Debug, Clone, PartialEq)]
pub struct RawImageMessage {
    pub stamp_ns: u64,
    pub frame_id: String,
    pub width: u32,
    pub height: u32,
    pub step: u32,
    pub encoding: String,
    pub big_endian: bool,
    pub data: Vec<u8>,
}

impl RawImageMessage {
    pub fn pixels(&self) -> RawPixels<'_> {
        RawPixels {
            width: self.width,
            height: self.height,
            step: self.step,
            encoding: &self.encoding,
            big_endian: self.big_endian,
            data: &self.data,
        }
    }
}

/// What a camera or pose channel message holds.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    Raw(RawImageMessage),
    Compressed(CompressedImage),
    Calibration(CameraCalibration),
    /// `parent_from_child`, with the parent's frame id.
    Pose(PoseInFrame),
}

impl Decoded {
    /// The stamp the message carries (its header or `timestamp` field).
    pub fn stamp_ns(&self) -> u64 {
        match self {
            Decoded::Raw(m) => m.stamp_ns,
            Decoded::Compressed(m) => m.timestamp_ns,
            Decoded::Calibration(m) => m.timestamp_ns,
            Decoded::Pose(m) => m.timestamp_ns,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum MessageType {
    RawImage,
    CompressedImage,
    Calibration,
    PoseInFrame,
    PoseStamped,
    TransformStamped,
}

#[derive(Debug, Clone)]
enum Codec {
    Protobuf(ProtobufDecoder),
    Cdr,
}

/// The decoder of one channel.
#[derive(Debug, Clone)]
pub struct ChannelDecoder {
    codec: Codec,
    message_type: MessageType,
}

/// Type names accepted per message type, Foxglove then ROS 2 (`pkg/msg/T` and `pkg/T`).
fn message_type(schema: &str) -> Option<MessageType> {
    let ros = |pkg: &str, name: &str| {
        schema == format!("{pkg}/msg/{name}") || schema == format!("{pkg}/{name}")
    };
    Some(match schema {
        "foxglove.RawImage" => MessageType::RawImage,
        "foxglove.CompressedImage" => MessageType::CompressedImage,
        "foxglove.CameraCalibration" => MessageType::Calibration,
        "foxglove.PoseInFrame" => MessageType::PoseInFrame,
        _ if ros("sensor_msgs", "Image") => MessageType::RawImage,
        _ if ros("sensor_msgs", "CompressedImage") => MessageType::CompressedImage,
        _ if ros("sensor_msgs", "CameraInfo") => MessageType::Calibration,
        _ if ros("geometry_msgs", "PoseStamped") => MessageType::PoseStamped,
        _ if ros("geometry_msgs", "TransformStamped") => MessageType::TransformStamped,
        _ => return None,
    })
}

impl ChannelDecoder {
    /// The decoder of `channel`; an error names what about the channel cannot be read.
    pub fn new(channel: &ChannelInfo) -> Result<Self, String> {
        let Some(schema) = &channel.schema else {
            return Err(format!(
                "{} channel without a schema",
                channel.message_encoding
            ));
        };
        let message_type = message_type(&schema.name).ok_or_else(|| {
            format!(
                "schema {:?} is not an image, calibration or pose type",
                schema.name
            )
        })?;
        let codec = match channel.message_encoding.as_str() {
            "protobuf" => Codec::Protobuf(ProtobufDecoder::new(schema)?),
            "cdr" => Codec::Cdr,
            other => return Err(format!("message encoding {other:?} (known: protobuf, cdr)")),
        };
        if matches!(
            (&codec, message_type),
            (Codec::Cdr, MessageType::PoseInFrame)
                | (Codec::Protobuf(_), MessageType::PoseStamped)
                | (Codec::Protobuf(_), MessageType::TransformStamped)
        ) {
            return Err(format!(
                "schema {:?} in encoding {:?}",
                schema.name, channel.message_encoding
            ));
        }
        Ok(Self {
            codec,
            message_type,
        })
    }

    pub fn decode(&self, data: &[u8]) -> Result<Decoded, String> {
        match &self.codec {
            Codec::Protobuf(d) => {
                let f = d.decode(data)?;
                Ok(match self.message_type {
                    MessageType::RawImage => {
                        let m = RawImage::from_fields(&f)?;
                        Decoded::Raw(RawImageMessage {
                            stamp_ns: m.timestamp_ns,
                            frame_id: m.frame_id,
                            width: m.width,
                            height: m.height,
                            step: m.step,
                            encoding: m.encoding,
                            big_endian: false,
                            data: m.data,
                        })
                    }
                    MessageType::CompressedImage => {
                        Decoded::Compressed(CompressedImage::from_fields(&f)?)
                    }
                    MessageType::Calibration => {
                        Decoded::Calibration(CameraCalibration::from_fields(&f)?)
                    }
                    _ => Decoded::Pose(PoseInFrame::from_fields(&f)?),
                })
            }
            Codec::Cdr => decode_cdr(self.message_type, data),
        }
    }
}

/// `std_msgs/Header`: stamp (`int32 sec`, `uint32 nanosec`), `frame_id`.
fn header(r: &mut CdrReader<'_>) -> Result<(u64, String), String> {
    let sec = r.i32()?;
    let nanosec = r.u32()?;
    let stamp = stamp_ns(i64::from(sec), i64::from(nanosec))?;
    Ok((stamp, r.string()?))
}

/// `geometry_msgs/Point` (or `Vector3`) then `Quaternion {x, y, z, w}`.
fn pose(r: &mut CdrReader<'_>) -> Result<Isometry3<f64>, String> {
    let t = r.f64_array::<3>()?;
    let [x, y, z, w] = r.f64_array::<4>()?;
    pose_from_parts(t, [w, x, y, z])
}

fn decode_cdr(message_type: MessageType, data: &[u8]) -> Result<Decoded, String> {
    let mut r = CdrReader::new(data)?;
    let (stamp, frame_id) = header(&mut r)?;
    Ok(match message_type {
        MessageType::RawImage => {
            let height = r.u32()?;
            let width = r.u32()?;
            let encoding = r.string()?;
            let big_endian = r.u8()? != 0;
            let step = r.u32()?;
            let data = r.bytes()?.to_vec();
            Decoded::Raw(RawImageMessage {
                stamp_ns: stamp,
                frame_id,
                width,
                height,
                step,
                encoding,
                big_endian,
                data,
            })
        }
        MessageType::CompressedImage => {
            let format = r.string()?;
            let data = r.bytes()?;
            if data.is_empty() {
                return Err("empty compressed image".into());
            }
            Decoded::Compressed(CompressedImage {
                timestamp_ns: stamp,
                frame_id,
                format,
                data: data.to_vec(),
            })
        }
        MessageType::Calibration => {
            let height = r.u32()?;
            let width = r.u32()?;
            let distortion_model = r.string()?;
            let d = r.f64_seq()?;
            let k = r.f64_array::<9>()?;
            // r, p, binning and roi follow; the pinhole K is what ingest uses.
            Decoded::Calibration(
                CameraCalibration {
                    timestamp_ns: stamp,
                    frame_id,
                    width,
                    height,
                    distortion_model,
                    d,
                    k,
                }
                .validated()?,
            )
        }
        MessageType::PoseStamped => Decoded::Pose(PoseInFrame {
            timestamp_ns: stamp,
            frame_id,
            pose: pose(&mut r)?,
        }),
        MessageType::TransformStamped => {
            let _child_frame_id = r.string()?;
            Decoded::Pose(PoseInFrame {
                timestamp_ns: stamp,
                frame_id,
                pose: pose(&mut r)?,
            })
        }
        MessageType::PoseInFrame => return Err("foxglove.PoseInFrame is not CDR".into()),
    })
}
