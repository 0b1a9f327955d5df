//! Image payloads to pixels: raw buffers (`rgb8`, `bgr8`, …, `16UC1`, `32FC1`) and compressed
//! ones (PNG, JPEG; ROS `compressedDepth` PNG). Every size is checked against the
//! [`IngestLimits`] before the decoder allocates the output.

use std::io::Cursor;

use zune_jpeg::JpegDecoder;
use zune_jpeg::zune_core::bytestream::ZCursor;
use zune_jpeg::zune_core::colorspace::ColorSpace;
use zune_jpeg::zune_core::options::DecoderOptions;

use super::limits::IngestLimits;

/// A colour image as rgb8: row-major, 3 bytes a pixel, no padding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ColorImage {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl ColorImage {
    /// The `[r, g, b]` of pixel (u, v); `None` outside the image.
    pub fn pixel(&self, u: u32, v: u32) -> Option<[u8; 3]> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let i = 3 * (v as usize * self.width as usize + u as usize);
        Some([self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]])
    }
}

/// A raw image buffer as the message carries it.
#[derive(Debug, Clone, Copy)]
pub struct RawPixels<'a> {
    pub width: u32,
    pub height: u32,
    pub step: u32,
    pub encoding: &'a str,
    /// Multi-byte samples are big-endian (ROS `is_bigendian`).
    pub big_endian: bool,
    pub data: &'a [u8],
}

/// Bytes per pixel of a raw image encoding this ingest understands.
pub fn bytes_per_pixel(encoding: &str) -> Option<u32> {
    match encoding {
        "rgb8" | "bgr8" => Some(3),
        "rgba8" | "bgra8" => Some(4),
        "mono8" | "8UC1" => Some(1),
        "mono16" | "16UC1" => Some(2),
        "32FC1" => Some(4),
        _ => None,
    }
}

impl<'a> RawPixels<'a> {
    /// Checks the size against the limits, the encoding, `step ≥ width·bpp` and
    /// `data = step·height`.
    pub fn check(self, limits: &IngestLimits) -> Result<u32, String> {
        limits.check_image(self.width, self.height)?;
        let bpp = bytes_per_pixel(self.encoding)
            .ok_or_else(|| format!("unknown image encoding {:?}", self.encoding))?;
        let row = u64::from(self.width) * u64::from(bpp);
        if u64::from(self.step) < row {
            return Err(format!(
                "step {} shorter than a row of {row} bytes",
                self.step
            ));
        }
        let expected = u64::from(self.step) * u64::from(self.height);
        if self.data.len() as u64 != expected {
            return Err(format!(
                "{} data bytes, expected step·height = {expected}",
                self.data.len()
            ));
        }
        Ok(bpp)
    }

    /// The rows without their padding.
    fn rows(self, bpp: u32) -> impl Iterator<Item = &'a [u8]> {
        let row = (self.width * bpp) as usize;
        self.data
            .chunks_exact(self.step as usize)
            .take(self.height as usize)
            .map(move |r| &r[..row])
    }

    /// `16UC1` / `mono16` samples.
    pub fn to_u16(self, limits: &IngestLimits) -> Result<Vec<u16>, String> {
        if self.check(limits)? != 2 || !matches!(self.encoding, "16UC1" | "mono16") {
            return Err(format!("encoding {:?} is not 16UC1", self.encoding));
        }
        let convert: fn([u8; 2]) -> u16 = if self.big_endian {
            u16::from_be_bytes
        } else {
            u16::from_le_bytes
        };
        Ok(self.samples(convert))
    }

    /// `32FC1` samples.
    pub fn to_f32(self, limits: &IngestLimits) -> Result<Vec<f32>, String> {
        if self.check(limits)? != 4 || self.encoding != "32FC1" {
            return Err(format!("encoding {:?} is not 32FC1", self.encoding));
        }
        let convert: fn([u8; 4]) -> f32 = if self.big_endian {
            f32::from_be_bytes
        } else {
            f32::from_le_bytes
        };
        Ok(self.samples(convert))
    }

    /// Every `N`-byte sample of the (checked) image, row by row, through `convert`. One
    /// allocation of the final size and exact-size row loops, which the compiler vectorises:
    /// a 640×480 depth image in well under a millisecond (a chained iterator without a size
    /// took a third of a 30 Hz demo's decoding).
    fn samples<T, const N: usize>(self, convert: fn([u8; N]) -> T) -> Vec<T> {
        let mut out = Vec::with_capacity(self.width as usize * self.height as usize);
        for row in self.rows(N as u32) {
            out.extend(
                row.chunks_exact(N)
                    .map(|b| convert(b.try_into().expect("chunks_exact yields N bytes"))),
            );
        }
        out
    }

    /// Any 8-bit colour or grey encoding as rgb8.
    pub fn to_rgb8(self, limits: &IngestLimits) -> Result<ColorImage, String> {
        let bpp = self.check(limits)?;
        let pick: fn(&[u8]) -> [u8; 3] = match self.encoding {
            "rgb8" | "rgba8" => |p| [p[0], p[1], p[2]],
            "bgr8" | "bgra8" => |p| [p[2], p[1], p[0]],
            "mono8" | "8UC1" => |p| [p[0], p[0], p[0]],
            other => return Err(format!("colour encoding {other:?} is not an 8-bit image")),
        };
        let mut rgb = Vec::with_capacity(3 * self.width as usize * self.height as usize);
        for row in self.rows(bpp) {
            for p in row.chunks_exact(bpp as usize) {
                rgb.extend_from_slice(&pick(p));
            }
        }
        Ok(ColorImage {
            width: self.width,
            height: self.height,
            rgb,
        })
    }
}

/// What a compressed payload is, from a Foxglove `format` (`png`, `jpeg`) or a ROS
/// `image_transport` one (`bgr8; jpeg compressed bgr8`, `16UC1; compressedDepth png`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CompressedFormat {
    Png,
    Jpeg,
    /// PNG after the 12-byte `compressedDepth` header.
    CompressedDepthPng,
}

impl CompressedFormat {
    pub fn parse(format: &str) -> Result<Self, String> {
        let f = format.to_ascii_lowercase();
        let codec = f.rsplit(';').next().unwrap_or("").trim();
        let has = |w: &str| codec.split_whitespace().any(|t| t == w);
        if has("compresseddepth") {
            if has("png") {
                return Ok(Self::CompressedDepthPng);
            }
            return Err(format!(
                "compressed image format {format:?}: only PNG compressedDepth is supported"
            ));
        }
        if has("png") {
            Ok(Self::Png)
        } else if has("jpeg") || has("jpg") {
            Ok(Self::Jpeg)
        } else {
            Err(format!(
                "unknown compressed image format {format:?} (known: png, jpeg)"
            ))
        }
    }
}

/// Length of the `compressedDepth` header (`int32` format + `float32[2]` depth quantisation).
const COMPRESSED_DEPTH_HEADER: usize = 12;

/// A decoded PNG: 8-bit samples are expanded to rgb8; 16-bit grey is kept.
enum PngPixels {
    Rgb(ColorImage),
    Gray16 {
        width: u32,
        height: u32,
        samples: Vec<u16>,
    },
}

fn decode_png(data: &[u8], limits: &IngestLimits, keep_16_bit: bool) -> Result<PngPixels, String> {
    let mut decoder = png::Decoder::new_with_limits(
        Cursor::new(data),
        png::Limits {
            // The decoder's own working memory; the output size is checked below.
            bytes: (limits.max_image_pixels as usize).saturating_mul(8),
        },
    );
    decoder.set_transformations(if keep_16_bit {
        png::Transformations::IDENTITY
    } else {
        png::Transformations::EXPAND | png::Transformations::STRIP_16
    });
    let mut reader = decoder.read_info().map_err(|e| format!("bad PNG: {e}"))?;
    let (width, height) = reader.info().size();
    limits.check_image(width, height)?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| format!("PNG {width}x{height} too large"))?;
    let mut buf = vec![0u8; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| format!("bad PNG: {e}"))?;
    let bytes = &buf[..info.buffer_size()];
    let (w, h) = (width as usize, height as usize);
    let line = info.line_size;
    let rows = bytes.chunks_exact(line).take(h);
    use png::{BitDepth, ColorType};
    match (info.color_type, info.bit_depth) {
        (ColorType::Grayscale, BitDepth::Sixteen) if keep_16_bit => Ok(PngPixels::Gray16 {
            width,
            height,
            samples: rows
                .flat_map(|r| r[..2 * w].chunks_exact(2))
                .map(|b| u16::from_be_bytes([b[0], b[1]]))
                .collect(),
        }),
        (color, BitDepth::Eight) => {
            let channels = match color {
                ColorType::Grayscale => 1,
                ColorType::GrayscaleAlpha => 2,
                ColorType::Rgb => 3,
                ColorType::Rgba => 4,
                ColorType::Indexed => return Err("PNG palette not expanded".into()),
            };
            let pick = |p: &[u8]| match channels {
                1 | 2 => [p[0], p[0], p[0]],
                _ => [p[0], p[1], p[2]],
            };
            let rgb = rows
                .flat_map(|r| r[..channels * w].chunks_exact(channels))
                .flat_map(pick)
                .collect();
            Ok(PngPixels::Rgb(ColorImage { width, height, rgb }))
        }
        (color, depth) => Err(format!(
            "PNG of {color:?} at {depth:?} is not an image here"
        )),
    }
}

fn decode_jpeg(data: &[u8], limits: &IngestLimits) -> Result<ColorImage, String> {
    let side = limits.max_image_side as usize;
    let options = DecoderOptions::new_safe()
        .set_max_width(side)
        .set_max_height(side)
        .jpeg_set_out_colorspace(ColorSpace::RGB);
    let mut decoder = JpegDecoder::new_with_options(ZCursor::new(data), options);
    decoder
        .decode_headers()
        .map_err(|e| format!("bad JPEG: {e:?}"))?;
    let (w, h) = decoder.dimensions().ok_or("bad JPEG: no frame header")?;
    let (width, height) = (
        u32::try_from(w).map_err(|_| format!("JPEG width {w} too large"))?,
        u32::try_from(h).map_err(|_| format!("JPEG height {h} too large"))?,
    );
    limits.check_image(width, height)?;
    let size = decoder
        .output_buffer_size()
        .ok_or("bad JPEG: no output size")?;
    if size != 3 * w * h {
        return Err(format!("JPEG decodes to {size} bytes, not rgb8 {w}x{h}"));
    }
    let mut rgb = vec![0u8; size];
    decoder
        .decode_into(&mut rgb)
        .map_err(|e| format!("bad JPEG: {e:?}"))?;
    Ok(ColorImage { width, height, rgb })
}

/// A compressed colour image (PNG or JPEG) as rgb8.
pub fn color_from_compressed(
    format: &str,
    data: &[u8],
    limits: &IngestLimits,
) -> Result<ColorImage, String> {
    match CompressedFormat::parse(format)? {
        CompressedFormat::Jpeg => decode_jpeg(data, limits),
        CompressedFormat::Png => match decode_png(data, limits, false)? {
            PngPixels::Rgb(c) => Ok(c),
            PngPixels::Gray16 { .. } => Err("16-bit PNG is not a colour image".into()),
        },
        CompressedFormat::CompressedDepthPng => {
            Err(format!("{format:?} is a depth format, not colour"))
        }
    }
}

/// A compressed depth image: a 16-bit greyscale PNG of millimetres (plain, or after the ROS
/// `compressedDepth` header). Returns width, height, samples.
pub fn depth_mm_from_compressed(
    format: &str,
    data: &[u8],
    limits: &IngestLimits,
) -> Result<(u32, u32, Vec<u16>), String> {
    let png = match CompressedFormat::parse(format)? {
        CompressedFormat::Png => data,
        CompressedFormat::CompressedDepthPng => data
            .get(COMPRESSED_DEPTH_HEADER..)
            .ok_or_else(|| format!("compressedDepth payload of {} bytes", data.len()))?,
        CompressedFormat::Jpeg => return Err("JPEG cannot hold depth; use 16-bit PNG".into()),
    };
    match decode_png(png, limits, true)? {
        PngPixels::Gray16 {
            width,
            height,
            samples,
        } => Ok((width, height, samples)),
        PngPixels::Rgb(_) => Err("depth PNG is not 16-bit greyscale".into()),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn png_bytes(
        width: u32,
        height: u32,
        color: png::ColorType,
        depth: png::BitDepth,
        data: &[u8],
    ) -> Vec<u8> {
        let mut out = Vec::new();
        let mut e = png::Encoder::new(&mut out, width, height);
        e.set_color(color);
        e.set_depth(depth);
        let mut w = e.write_header().unwrap();
        w.write_image_data(data).unwrap();
        w.finish().unwrap();
        out
    }

    #[test]
    fn formats_parse_foxglove_and_ros_names() {
        use CompressedFormat::*;
        assert_eq!(CompressedFormat::parse("png").unwrap(), Png);
        assert_eq!(CompressedFormat::parse("jpeg").unwrap(), Jpeg);
        assert_eq!(
            CompressedFormat::parse("bgr8; jpeg compressed bgr8").unwrap(),
            Jpeg
        );
        assert_eq!(
            CompressedFormat::parse("16UC1; compressedDepth png").unwrap(),
            CompressedDepthPng
        );
        let e = CompressedFormat::parse("webp").unwrap_err();
        assert!(e.contains("\"webp\""), "{e}");
    }

    #[test]
    fn png_colour_and_16_bit_depth_round_trip() {
        let rgb: Vec<u8> = (0..4 * 3 * 3).map(|i| (i * 7) as u8).collect();
        let bytes = png_bytes(4, 3, png::ColorType::Rgb, png::BitDepth::Eight, &rgb);
        let c = color_from_compressed("png", &bytes, &IngestLimits::default()).unwrap();
        assert_eq!((c.width, c.height), (4, 3));
        assert_eq!(c.rgb, rgb);

        let mm: Vec<u16> = vec![0, 1, 999, 1000, 40_000, 65_535];
        let be: Vec<u8> = mm.iter().flat_map(|v| v.to_be_bytes()).collect();
        let bytes = png_bytes(3, 2, png::ColorType::Grayscale, png::BitDepth::Sixteen, &be);
        let (w, h, d) = depth_mm_from_compressed("png", &bytes, &IngestLimits::default()).unwrap();
        assert_eq!((w, h), (3, 2));
        assert_eq!(d, mm);
        let mut ros = vec![0u8; COMPRESSED_DEPTH_HEADER];
        ros.extend_from_slice(&bytes);
        let (_, _, d) =
            depth_mm_from_compressed("16UC1; compressedDepth png", &ros, &IngestLimits::default())
                .unwrap();
        assert_eq!(d, mm);
        // An 8-bit PNG is no depth image; a 16-bit one reads as colour with 8-bit samples.
        let rgb_png = png_bytes(4, 3, png::ColorType::Rgb, png::BitDepth::Eight, &rgb);
        let e = depth_mm_from_compressed("png", &rgb_png, &IngestLimits::default()).unwrap_err();
        assert!(e.contains("not 16-bit greyscale"), "{e}");
        let grey = color_from_compressed("png", &bytes, &IngestLimits::default()).unwrap();
        assert_eq!(grey.pixel(1, 1), Some([156, 156, 156])); // 40 000 >> 8
    }

    #[test]
    fn oversized_and_broken_images_are_refused_before_decoding() {
        let rgb = vec![0u8; 64 * 64 * 3];
        let bytes = png_bytes(64, 64, png::ColorType::Rgb, png::BitDepth::Eight, &rgb);
        let small = IngestLimits {
            max_image_pixels: 1000,
            ..IngestLimits::default()
        };
        let e = color_from_compressed("png", &bytes, &small).unwrap_err();
        assert!(e.contains("4096 pixels"), "{e}");
        for cut in [0, 8, 20, 40, bytes.len() - 5] {
            assert!(color_from_compressed("png", &bytes[..cut], &IngestLimits::default()).is_err());
            assert!(
                color_from_compressed("jpeg", &bytes[..cut], &IngestLimits::default()).is_err()
            );
        }
    }

    #[test]
    fn raw_buffers_convert_with_padding_and_byte_order() {
        // 2×1 bgra8 with 2 padding bytes a row.
        let data = [3, 2, 1, 255, 6, 5, 4, 255, 0, 0];
        let raw = RawPixels {
            width: 2,
            height: 1,
            step: 10,
            encoding: "bgra8",
            big_endian: false,
            data: &data,
        };
        let c = raw.to_rgb8(&IngestLimits::default()).unwrap();
        assert_eq!(c.rgb, [1, 2, 3, 4, 5, 6]);
        let data = [0x03, 0xe8, 0x00, 0x01];
        let raw = RawPixels {
            width: 2,
            height: 1,
            step: 4,
            encoding: "16UC1",
            big_endian: true,
            data: &data,
        };
        assert_eq!(raw.to_u16(&IngestLimits::default()).unwrap(), [1000, 1]);
        // 2×2 little-endian 16UC1 and 32FC1, each row padded by 2 bytes.
        let data = [0xe8, 0x03, 0x02, 0x00, 9, 9, 0x05, 0x00, 0xff, 0xff, 9, 9];
        let le = RawPixels {
            width: 2,
            height: 2,
            step: 6,
            encoding: "16UC1",
            big_endian: false,
            data: &data,
        };
        assert_eq!(
            le.to_u16(&IngestLimits::default()).unwrap(),
            [1000, 2, 5, 65535]
        );
        let floats: Vec<u8> = [[1.5f32, -2.0], [0.25, 7.0]]
            .iter()
            .flat_map(|row| {
                let mut bytes: Vec<u8> = row.iter().flat_map(|v| v.to_be_bytes()).collect();
                bytes.extend([0, 0]);
                bytes
            })
            .collect();
        let metres = RawPixels {
            width: 2,
            height: 2,
            step: 10,
            encoding: "32FC1",
            big_endian: true,
            data: &floats,
        };
        assert_eq!(
            metres.to_f32(&IngestLimits::default()).unwrap(),
            [1.5, -2.0, 0.25, 7.0]
        );
        let wrong = RawPixels {
            data: &data[..3],
            ..raw
        };
        assert!(
            wrong
                .to_u16(&IngestLimits::default())
                .unwrap_err()
                .contains("3 data bytes")
        );
        let e = RawPixels {
            encoding: "yuv422",
            ..raw
        }
        .to_rgb8(&IngestLimits::default())
        .unwrap_err();
        assert!(e.contains("unknown image encoding \"yuv422\""), "{e}");
    }
}
