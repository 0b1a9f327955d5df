//! The canvas: an rgb8 image, row-major, with alpha-blended pixel writes. Drawing outside the
//! image is clipped silently (a track may leave the view); only the canvas size is checked.

use super::color::Rgb;
use super::error::RenderError;

/// Largest image side accepted, pixels.
pub const MAX_SIDE: usize = 16_384;

/// An rgb8 image, `width × height`, row-major, 3 bytes a pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Canvas {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

fn check_size(width: usize, height: usize) -> Result<(), RenderError> {
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(RenderError::BadSize {
            width,
            height,
            max: MAX_SIDE,
        });
    }
    Ok(())
}

impl Canvas {
    /// A canvas filled with `background`.
    pub fn new(width: usize, height: usize, background: Rgb) -> Result<Self, RenderError> {
        check_size(width, height)?;
        Ok(Self {
            width,
            height,
            rgb: background.repeat(width * height),
        })
    }

    /// A canvas starting from an rgb8 image (a camera frame), `3 · width · height` bytes.
    pub fn from_rgb8(width: usize, height: usize, rgb: Vec<u8>) -> Result<Self, RenderError> {
        check_size(width, height)?;
        let expected = 3 * width * height;
        if rgb.len() != expected {
            return Err(RenderError::BufferLength {
                width,
                height,
                expected,
                found: rgb.len(),
            });
        }
        Ok(Self { width, height, rgb })
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// The pixels, row-major rgb8.
    pub fn as_rgb8(&self) -> &[u8] {
        &self.rgb
    }

    pub fn into_rgb8(self) -> Vec<u8> {
        self.rgb
    }

    /// The colour at `(x, y)`; `None` outside the image.
    pub fn pixel(&self, x: i64, y: i64) -> Option<Rgb> {
        let i = self.offset(x, y)?;
        Some([self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]])
    }

    fn offset(&self, x: i64, y: i64) -> Option<usize> {
        let inside = x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height;
        inside.then(|| 3 * (y as usize * self.width + x as usize))
    }

    /// Sets `(x, y)` to `color`; nothing outside the image.
    pub fn set_pixel(&mut self, x: i64, y: i64, color: Rgb) {
        if let Some(i) = self.offset(x, y) {
            self.rgb[i..i + 3].copy_from_slice(&color);
        }
    }

    /// Blends `color` over `(x, y)` with opacity `alpha` (clamped to 0..=1):
    /// `out = alpha · color + (1 − alpha) · under`.
    pub fn blend_pixel(&mut self, x: i64, y: i64, color: Rgb, alpha: f64) {
        let alpha = if alpha.is_nan() {
            0.0
        } else {
            alpha.clamp(0.0, 1.0)
        };
        if alpha <= 0.0 {
            return;
        }
        if let Some(i) = self.offset(x, y) {
            for (under, over) in self.rgb[i..i + 3].iter_mut().zip(color) {
                let mixed = alpha * f64::from(over) + (1.0 - alpha) * f64::from(*under);
                *under = mixed.round().clamp(0.0, 255.0) as u8;
            }
        }
    }

    /// Blends `color` over the rectangle with top-left `(x, y)`, `w × h` pixels.
    pub fn fill_rect(&mut self, x: i64, y: i64, w: i64, h: i64, color: Rgb, alpha: f64) {
        let (x0, y0) = (x.max(0), y.max(0));
        let x1 = x.saturating_add(w).min(self.width as i64);
        let y1 = y.saturating_add(h).min(self.height as i64);
        for yy in y0..y1 {
            for xx in x0..x1 {
                self.blend_pixel(xx, yy, color, alpha);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn sizes_and_buffers_are_checked() {
        assert!(matches!(
            Canvas::new(0, 4, [0; 3]),
            Err(RenderError::BadSize { width: 0, .. })
        ));
        assert!(matches!(
            Canvas::from_rgb8(2, 2, vec![0; 11]),
            Err(RenderError::BufferLength {
                expected: 12,
                found: 11,
                ..
            })
        ));
        let c = Canvas::from_rgb8(2, 1, vec![1, 2, 3, 4, 5, 6]).unwrap();
        assert_eq!(c.pixel(1, 0), Some([4, 5, 6]));
        assert_eq!(c.pixel(2, 0), None);
        assert_eq!(c.pixel(-1, 0), None);
    }

    #[test]
    fn blending_mixes_by_alpha_and_clips() {
        let mut c = Canvas::new(3, 3, [100, 0, 200]).unwrap();
        c.blend_pixel(1, 1, [200, 100, 0], 0.5);
        assert_eq!(c.pixel(1, 1), Some([150, 50, 100]));
        c.blend_pixel(0, 0, [9, 9, 9], 1.0);
        assert_eq!(c.pixel(0, 0), Some([9, 9, 9]));
        c.blend_pixel(2, 2, [9, 9, 9], 0.0);
        assert_eq!(c.pixel(2, 2), Some([100, 0, 200]));
        c.blend_pixel(5, -3, [9, 9, 9], 1.0); // outside: ignored
        c.fill_rect(-5, -5, 100, 100, [7, 7, 7], 1.0);
        assert!(c.as_rgb8().iter().all(|&b| b == 7));
    }
}
