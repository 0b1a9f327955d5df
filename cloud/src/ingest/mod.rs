//! Ingest of demo recordings (MCAP): streaming, bounded reading of channels, messages and
//! metadata. Decoding of the image, calibration and pose channels builds on this.

mod demo_frames;
mod demo_metadata;
mod error;
pub mod foxglove;
mod mcap_stream;

pub use demo_frames::{ChannelMap, DepthBuffer, Frame, FrameReader, HAND_KEYPOINTS};
pub use demo_metadata::{
    DemoMetadata, ObjectDescription, ObjectPiece, PieceShape, parse_mask_labels,
    read_demo_metadata, read_metadata,
};
pub use error::IngestError;
pub use mcap_stream::{
    ChannelInfo, ChannelSummary, MAX_MESSAGES, MAX_RECORD_BYTES, McapEvent, McapStream,
    McapSummary, SchemaInfo, summarize,
};
