//! Ingest of demo recordings (MCAP): streaming, bounded reading of channels, messages and
//! metadata; decoding of the image (raw, PNG, JPEG), calibration and pose channels, written as
//! Foxglove protobuf or ROS 2 CDR; frames assembled per a channel map.

mod channel_map;
mod demo_frames;
mod demo_metadata;
mod error;
pub mod foxglove;
mod image_decode;
mod limits;
mod mcap_stream;
mod message_decode;
mod record_check;
mod ros2_cdr;

pub use channel_map::{ChannelMap, FrameSync, PRESETS};
pub use demo_frames::{DepthBuffer, Frame, FrameReader, HAND_KEYPOINTS};
pub use demo_metadata::{
    DemoMetadata, ObjectDescription, ObjectPiece, PieceShape, parse_mask_labels,
    read_demo_metadata, read_metadata,
};
pub use error::IngestError;
pub use image_decode::{
    ColorImage, CompressedFormat, color_from_compressed, depth_mm_from_compressed,
};
pub use limits::{IngestLimits, MAX_IMAGE_PIXELS, MAX_IMAGE_SIDE, MAX_MESSAGES, MAX_RECORD_BYTES};
pub use mcap_stream::{
    ChannelInfo, ChannelSummary, McapEvent, McapStream, McapSummary, SchemaInfo, summarize,
};
pub use message_decode::{ChannelDecoder, Decoded, RawImageMessage};
pub use ros2_cdr::CdrReader;
