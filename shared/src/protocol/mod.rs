//! The wire protocol: Zenoh key expressions, the CBOR codec, and the messages.
//!
//! Messages are CBOR maps (field names as keys), enums externally tagged in snake_case
//! (`"observe"`, `{"move_to": {...}}`), poses and numeric arrays as packed little-endian `f64`
//! byte strings. Every message carries `schema_version`; [`decode`] refuses a wrong version,
//! NaN/inf values, absurd sizes and unknown fields or enum values, as error values.

mod codec;
pub mod keys;
pub mod messages;
pub mod samples;

pub use codec::{MAX_MESSAGE_BYTES, Message, ProtocolError, decode, encode};
pub use keys::{DEFAULT_PREFIX, Keys};
pub use messages::bank::{
    BankEvent, BankEventKind, RankedSkill, RetrievalRequest, RetrievalResponse,
};
pub use messages::fleet::{ReportAck, RunReply, RunRequest, RunResult, SimScene};
pub use messages::learn::{
    DemoSource, JobState, LearnChunk, LearnProgress, LearnRequest, MAX_CHUNK_BYTES, MAX_DEMO_BYTES,
};
pub use messages::robot::{
    ErrorCode, GripperState, ObjectBox, Observation, ObservedObject, RemoteError, RobotCommand,
    RobotReply, RobotRequest, RobotResponse, RobotState, Variant,
};
pub use messages::sim::{
    RolloutReply, RolloutRequest, RolloutTrajectory, SimResetReply, SimResetRequest,
};
