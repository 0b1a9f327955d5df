//! Errors of the skill learner.

use thiserror::Error;

use fmimic_shared::geometry::GeometryError;
use fmimic_shared::reasoner::ReasonerError;
use fmimic_shared::validate::ValidationError;

#[derive(Debug, Error)]
pub enum LearnError {
    #[error("no demos to learn from")]
    NoDemos,
    #[error("demo {demo}: segment {segment}: no {entity} track at frame {frame}")]
    MissingTrack {
        demo: usize,
        segment: u32,
        entity: String,
        frame: u32,
    },
    #[error("demo {demo}: no object model of {object}")]
    MissingModel { demo: usize, object: String },
    #[error("demo {demo}: segment {segment}: {reason}")]
    Degenerate {
        demo: usize,
        segment: u32,
        reason: String,
    },
    #[error("demo {demo} is of another task ({found:?}, expected {expected:?})")]
    OtherTask {
        demo: usize,
        found: Option<String>,
        expected: Option<String>,
    },
    #[error("{what}: {source}")]
    Geometry {
        what: String,
        #[source]
        source: GeometryError,
    },
    #[error(transparent)]
    Reasoner(#[from] ReasonerError),
    #[error("the learned {what} is invalid: {source}")]
    Invalid {
        what: String,
        #[source]
        source: ValidationError,
    },
}
