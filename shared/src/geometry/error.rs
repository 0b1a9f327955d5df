//! Errors of the geometry kernels: one enum for the area, each variant naming what was wrong.

use thiserror::Error;

/// What a geometry kernel refuses, as a value (never a panic).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GeometryError {
    /// A kernel was given no points where it needs some.
    #[error("{what}: the point set is empty")]
    EmptyInput { what: &'static str },

    /// A coordinate (or weight, or pose entry) is NaN or infinite.
    #[error("{what}: non-finite value at index {index}")]
    NonFinite { what: &'static str, index: usize },

    /// Fewer points (or correspondences, or samples) than the kernel needs.
    #[error("{what}: {found} found, {required} required")]
    TooFewPoints {
        what: &'static str,
        found: usize,
        required: usize,
    },

    /// Two inputs that must have the same length do not.
    #[error("{what}: lengths differ ({left} vs {right})")]
    LengthMismatch {
        what: &'static str,
        left: usize,
        right: usize,
    },

    /// The input is geometrically degenerate (collinear, coincident, zero spread…).
    #[error("{what}: degenerate input ({reason})")]
    Degenerate {
        what: &'static str,
        reason: &'static str,
    },

    /// A parameter is out of its valid range.
    #[error("invalid parameter {name} = {value}: {expected}")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        expected: &'static str,
    },

    /// An image has a zero or inconsistent size.
    #[error("{what}: invalid image size {width}x{height} with {len} values")]
    InvalidImage {
        what: &'static str,
        width: usize,
        height: usize,
        len: usize,
    },

    /// A robust estimator found no model with enough support.
    #[error("{what}: no model reached {required} inliers (best {best})")]
    NoConsensus {
        what: &'static str,
        best: usize,
        required: usize,
    },
}

/// Result alias of the geometry area.
pub type GeometryResult<T> = Result<T, GeometryError>;
