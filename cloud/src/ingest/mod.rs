//! Ingest of demo recordings (MCAP): streaming, bounded reading of channels, messages and
//! metadata. Decoding of the image, calibration and pose channels builds on this.

mod error;
pub mod foxglove;
mod mcap_stream;

pub use error::IngestError;
pub use mcap_stream::{
    ChannelInfo, ChannelSummary, MAX_MESSAGES, MAX_RECORD_BYTES, McapEvent, McapStream,
    McapSummary, SchemaInfo, summarize,
};
