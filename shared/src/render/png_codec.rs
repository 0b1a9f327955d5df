//! PNG encoding and decoding of a [`Canvas`] with the `png` crate. Decoding takes 8- and
//! 16-bit grey, grey+alpha, RGB, RGBA and palette images (16-bit is cut to 8, alpha dropped),
//! which covers PNG-compressed colour frames of a recording.

use std::path::Path;

use super::canvas::{Canvas, MAX_SIDE};
use super::error::RenderError;

/// The canvas as an 8-bit RGB PNG.
pub fn encode_png(canvas: &Canvas) -> Result<Vec<u8>, RenderError> {
    let mut out = Vec::new();
    {
        let mut encoder =
            png::Encoder::new(&mut out, canvas.width() as u32, canvas.height() as u32);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder
            .write_header()
            .map_err(|e| RenderError::PngEncode(e.to_string()))?;
        writer
            .write_image_data(canvas.as_rgb8())
            .map_err(|e| RenderError::PngEncode(e.to_string()))?;
        writer
            .finish()
            .map_err(|e| RenderError::PngEncode(e.to_string()))?;
    }
    Ok(out)
}

/// Writes the canvas to `path` as PNG.
pub fn write_png(canvas: &Canvas, path: &Path) -> Result<(), RenderError> {
    let bytes = encode_png(canvas)?;
    std::fs::write(path, bytes).map_err(|source| RenderError::Io {
        path: path.to_owned(),
        source,
    })
}

/// Decodes a PNG into an rgb8 canvas.
pub fn decode_png(bytes: &[u8]) -> Result<Canvas, RenderError> {
    let bad = |e: png::DecodingError| RenderError::PngDecode(e.to_string());
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().map_err(bad)?;
    let (width, height) = {
        let info = reader.info();
        (info.width as usize, info.height as usize)
    };
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(RenderError::BadSize {
            width,
            height,
            max: MAX_SIDE,
        });
    }
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| RenderError::PngDecode("image too large".into()))?;
    let mut buf = vec![0u8; size];
    let frame = reader.next_frame(&mut buf).map_err(bad)?;
    let (color, depth) = (frame.color_type, frame.bit_depth);
    if depth != png::BitDepth::Eight {
        return Err(RenderError::PngDecode(format!(
            "bit depth {depth:?} after expansion, expected 8"
        )));
    }
    let channels = match color {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => {
            return Err(RenderError::PngDecode("palette image not expanded".into()));
        }
    };
    let mut rgb = Vec::with_capacity(3 * width * height);
    for row in buf[..frame.buffer_size()]
        .chunks_exact(frame.line_size)
        .take(height)
    {
        for px in row[..width * channels].chunks_exact(channels) {
            match channels {
                1 | 2 => rgb.extend_from_slice(&[px[0], px[0], px[0]]),
                _ => rgb.extend_from_slice(&px[..3]),
            }
        }
    }
    Canvas::from_rgb8(width, height, rgb)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use nalgebra::Point2;

    use super::*;

    #[test]
    fn a_drawing_round_trips_through_png() {
        let mut c = Canvas::new(37, 23, [12, 200, 77]).unwrap();
        c.draw_line(
            Point2::new(0.0, 0.0),
            Point2::new(36.0, 22.0),
            2.5,
            [250, 1, 3],
            0.8,
        );
        c.draw_text(3, 3, "T7", [0, 0, 0], 1);
        let bytes = encode_png(&c).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let back = decode_png(&bytes).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn grey_and_rgba_pngs_decode_to_rgb() {
        for (color, channels) in [(png::ColorType::Grayscale, 1), (png::ColorType::Rgba, 4)] {
            let mut bytes = Vec::new();
            {
                let mut e = png::Encoder::new(&mut bytes, 2, 1);
                e.set_color(color);
                e.set_depth(png::BitDepth::Eight);
                let mut w = e.write_header().unwrap();
                let data: Vec<u8> = (0..2 * channels as u8).map(|i| 10 * (i + 1)).collect();
                w.write_image_data(&data).unwrap();
            }
            let c = decode_png(&bytes).unwrap();
            let expected = if channels == 1 {
                vec![10, 10, 10, 20, 20, 20]
            } else {
                vec![10, 20, 30, 50, 60, 70]
            };
            assert_eq!(c.as_rgb8(), expected.as_slice(), "{color:?}");
        }
    }

    #[test]
    fn garbage_is_an_error() {
        assert!(matches!(
            decode_png(b"not a png"),
            Err(RenderError::PngDecode(_))
        ));
        let c = Canvas::new(4, 4, [0; 3]).unwrap();
        let bytes = encode_png(&c).unwrap();
        assert!(decode_png(&bytes[..bytes.len() / 2]).is_err());
    }
}
