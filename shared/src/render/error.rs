//! Errors of the render area: each variant names what was wrong and with which value.

use std::path::PathBuf;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum RenderError {
    /// An image side is zero or larger than [`MAX_SIDE`](super::MAX_SIDE).
    #[error("image size {width}x{height}: each side must be 1..={max}")]
    BadSize {
        width: usize,
        height: usize,
        max: usize,
    },
    /// An rgb8 buffer whose length is not `3 · width · height`.
    #[error("rgb8 buffer of {found} bytes for {width}x{height}, expected {expected}")]
    BufferLength {
        width: usize,
        height: usize,
        expected: usize,
        found: usize,
    },
    /// A camera whose intrinsics are not a pinhole camera, or whose size differs from the image.
    #[error("camera: {reason}")]
    Camera { reason: String },
    #[error("PNG encoding: {0}")]
    PngEncode(String),
    #[error("PNG decoding: {0}")]
    PngDecode(String),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}
