//! Bounds on what one recording may make ingest allocate: every length and image size read
//! from a file is checked against these before memory is reserved for it.

/// Longest record accepted (a chunk, or one image message), bytes.
pub const MAX_RECORD_BYTES: usize = 512 * 1024 * 1024;
/// Most messages read from one file.
pub const MAX_MESSAGES: u64 = 50_000_000;
/// Largest image accepted (width × height), pixels: a little over 8K UHD (7680 × 4320).
pub const MAX_IMAGE_PIXELS: u64 = 40_000_000;
/// Longest image side accepted, pixels.
pub const MAX_IMAGE_SIDE: u32 = 16_384;

/// The bounds one reader works under.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IngestLimits {
    /// Longest record (chunk or message) read, bytes.
    pub max_record_bytes: usize,
    /// Largest decoded image, pixels.
    pub max_image_pixels: u64,
    /// Longest image side, pixels.
    pub max_image_side: u32,
}

impl Default for IngestLimits {
    fn default() -> Self {
        Self {
            max_record_bytes: MAX_RECORD_BYTES,
            max_image_pixels: MAX_IMAGE_PIXELS,
            max_image_side: MAX_IMAGE_SIDE,
        }
    }
}

impl IngestLimits {
    /// Checks an image size before anything is allocated for it.
    pub fn check_image(&self, width: u32, height: u32) -> Result<(), String> {
        if width == 0 || height == 0 {
            return Err(format!("zero-size image {width}x{height}"));
        }
        if width > self.max_image_side || height > self.max_image_side {
            return Err(format!(
                "image {width}x{height} has a side over the limit of {} pixels",
                self.max_image_side
            ));
        }
        let pixels = u64::from(width) * u64::from(height);
        if pixels > self.max_image_pixels {
            return Err(format!(
                "image {width}x{height} ({pixels} pixels) over the limit of {} pixels",
                self.max_image_pixels
            ));
        }
        Ok(())
    }
}
