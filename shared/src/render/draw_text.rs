//! Text labels in the 8×8 bitmap font of the `font8x8` crate (basic Latin); other characters
//! draw as `?`. Glyphs scale by whole pixels.

use font8x8::legacy::BASIC_LEGACY;

use super::canvas::Canvas;
use super::color::{BLACK, Rgb, WHITE};

/// Side of one glyph cell at scale 1, pixels.
pub const GLYPH_SIDE: usize = 8;

/// Width and height, pixels, of `text` at `scale` (at least 1).
pub fn text_size(text: &str, scale: usize) -> (usize, usize) {
    let scale = scale.max(1);
    (
        text.chars().count() * GLYPH_SIDE * scale,
        GLYPH_SIDE * scale,
    )
}

fn glyph(c: char) -> [u8; 8] {
    let code = c as u32;
    let printable = (0x20..0x7f).contains(&code);
    BASIC_LEGACY[if printable {
        code as usize
    } else {
        '?' as usize
    }]
}

impl Canvas {
    /// Draws `text` with its top-left corner at `(x, y)`.
    pub fn draw_text(&mut self, x: i64, y: i64, text: &str, color: Rgb, scale: usize) {
        let scale = scale.max(1) as i64;
        let side = GLYPH_SIDE as i64;
        for (i, c) in text.chars().enumerate() {
            let gx = x + i as i64 * side * scale;
            for (row, bits) in glyph(c).iter().enumerate() {
                for col in 0..side {
                    // Bit 0 is the leftmost pixel of a row.
                    if bits >> col & 1 == 1 {
                        let px = gx + col * scale;
                        let py = y + row as i64 * scale;
                        self.fill_rect(px, py, scale, scale, color, 1.0);
                    }
                }
            }
        }
    }

    /// `text` on a box (a 2-pixel margin around it) in `style`; `(x, y)` is the box's top-left
    /// corner. Returns the box's size.
    pub fn draw_label(&mut self, x: i64, y: i64, text: &str, style: &LabelStyle) -> (usize, usize) {
        let (w, h) = text_size(text, style.scale);
        let (bw, bh) = (w + 4, h + 4);
        self.fill_rect(
            x,
            y,
            bw as i64,
            bh as i64,
            style.background,
            style.background_alpha,
        );
        self.draw_text(x + 2, y + 2, text, style.color, style.scale);
        (bw, bh)
    }
}

/// How a label looks: text colour, box colour and opacity, glyph scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelStyle {
    pub color: Rgb,
    pub background: Rgb,
    pub background_alpha: f64,
    pub scale: usize,
}

impl Default for LabelStyle {
    /// White text on a black box at 75 % opacity, scale 1.
    fn default() -> Self {
        Self {
            color: WHITE,
            background: BLACK,
            background_alpha: 0.75,
            scale: 1,
        }
    }
}

impl LabelStyle {
    /// The default style with text in `color`.
    pub fn colored(color: Rgb) -> Self {
        Self {
            color,
            ..Self::default()
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// The box of the pixels that differ from `bg`.
    fn ink_box(c: &Canvas, bg: Rgb) -> Option<(i64, i64, i64, i64)> {
        let mut b: Option<(i64, i64, i64, i64)> = None;
        for y in 0..c.height() as i64 {
            for x in 0..c.width() as i64 {
                if c.pixel(x, y) != Some(bg) {
                    b = Some(match b {
                        None => (x, y, x, y),
                        Some((x0, y0, x1, y1)) => (x0.min(x), y0.min(y), x1.max(x), y1.max(y)),
                    });
                }
            }
        }
        b
    }

    #[test]
    fn glyphs_render_inside_their_cells() {
        let mut c = Canvas::new(40, 12, [0; 3]).unwrap();
        c.draw_text(2, 2, "T1", [255; 3], 1);
        let (x0, y0, x1, y1) = ink_box(&c, [0; 3]).unwrap();
        assert!(
            x0 >= 2 && y0 >= 2 && x1 < 2 + 16 && y1 < 2 + 8,
            "{x0} {y0} {x1} {y1}"
        );
        // Both glyphs have ink: some in the first cell, some in the second.
        assert!(x0 < 10 && x1 >= 10);
        // 'T' has a full top bar of 6 pixels in font8x8.
        let top: usize = (2..10).filter(|&x| c.pixel(x, 2) == Some([255; 3])).count();
        assert_eq!(top, 6);
    }

    #[test]
    fn a_label_fills_its_box_and_scales() {
        let mut c = Canvas::new(60, 30, [0; 3]).unwrap();
        let style = LabelStyle {
            color: [255; 3],
            background: [10, 20, 30],
            background_alpha: 1.0,
            scale: 2,
        };
        let (w, h) = c.draw_label(1, 1, "ab", &style);
        assert_eq!((w, h), (2 * 16 + 4, 16 + 4));
        assert_eq!(text_size("ab", 2), (32, 16));
        assert_eq!(c.pixel(1, 1), Some([10, 20, 30]));
        assert_eq!(c.pixel(w as i64, h as i64), Some([10, 20, 30]));
        assert_eq!(c.pixel(w as i64 + 1, h as i64 + 1), Some([0; 3]));
        let white = c
            .as_rgb8()
            .chunks(3)
            .filter(|p| p == &[255, 255, 255])
            .count();
        assert!(
            white > 0 && white % 4 == 0,
            "scale 2: ink in 2×2 blocks, {white}"
        );
    }

    #[test]
    fn unknown_characters_draw_as_question_marks() {
        let mut a = Canvas::new(10, 10, [0; 3]).unwrap();
        let mut b = a.clone();
        a.draw_text(0, 0, "ξ", [255; 3], 1);
        b.draw_text(0, 0, "?", [255; 3], 1);
        assert_eq!(a, b);
        assert_eq!(text_size("ξ_G", 1), (24, 8));
    }
}
