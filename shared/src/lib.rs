//! fmimic-shared: what the cloud, the edge and the tools share — the data model, the wire
//! protocol, and the geometry kernels of the FMimic method.

pub mod geometry;
pub mod model;
pub mod program;
pub mod protocol;
pub mod reasoner;
pub mod render;
pub mod text;
pub mod validate;
