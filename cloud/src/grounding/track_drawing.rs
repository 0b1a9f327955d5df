//! A grounded demo drawn over one of its keyframes 𝒦 (paper: "Task recognition" samples
//! them every 3 s): each segment's object tracks ξ_O (the object origin's path, one colour per
//! object, a disc and its name where the object's first track starts), the gripper track ξ_G, markers at the contact begin t_b (disc)
//! and end t_e (ring), and a legend. The background is the keyframe's colour image, or its
//! depth shaded (near bright) when the recording has no colour the drawing can decode.

use std::path::{Path, PathBuf};

use fmimic_shared::geometry::PinholeIntrinsics;
use fmimic_shared::model::{GroundedDemo, TimedPose};
use fmimic_shared::render::{
    BLACK, Canvas, LabelStyle, RenderError, Rgb, WHITE, decode_png, palette, project, text_size,
};
use nalgebra::{Point2, Point3};
use thiserror::Error;

use super::task_recognition::keyframes;
use crate::ingest::foxglove::{CompressedImage, ProtobufDecoder, RawImage};
use crate::ingest::{ChannelMap, DepthBuffer, FrameReader, IngestError, McapEvent, McapStream};

/// The colour channel of the sim's recordings (Foxglove RawImage or CompressedImage).
pub const COLOR_TOPIC: &str = "/camera/color";
/// Colour of the gripper track ξ_G.
pub const GRIPPER_COLOR: Rgb = WHITE;
const TRACK_THICKNESS_PX: f64 = 2.0;
const OUTLINE_THICKNESS_PX: f64 = 4.0;
const MARKER_RADIUS_PX: f64 = 4.0;

#[derive(Debug, Error)]
pub enum TrackDrawingError {
    #[error(transparent)]
    Ingest(#[from] IngestError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error("{path}: keyframe {requested} asked, the demo has {available} (0..{available})")]
    NoSuchKeyframe {
        path: PathBuf,
        requested: usize,
        available: usize,
    },
    #[error("{path}: keyframe {keyframe} is frame {frame}, which the recording does not hold")]
    FrameMissing {
        path: PathBuf,
        keyframe: usize,
        frame: u64,
    },
}

/// What the drawing's background is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Background {
    Color,
    /// Shaded depth, and why colour was not used.
    Depth {
        reason: String,
    },
}

/// A drawn demo: the picture, which frame it shows, and the colour given to each track.
#[derive(Debug, Clone)]
pub struct TrackDrawing {
    pub canvas: Canvas,
    pub keyframe: usize,
    pub frame: u64,
    pub background: Background,
    /// Track colours: object name (or "gripper") → colour, in legend order.
    pub colors: Vec<(String, Rgb)>,
}

/// Draws `demo` (grounded from the recording at `path`, the sim's channels) over its keyframe
/// number `keyframe`.
pub fn draw_tracks(
    path: &Path,
    demo: &GroundedDemo,
    keyframe: usize,
) -> Result<TrackDrawing, TrackDrawingError> {
    draw_tracks_with_channels(path, demo, keyframe, &ChannelMap::default())
}

/// [`draw_tracks`] for a recording whose topics `channels` names.
pub fn draw_tracks_with_channels(
    path: &Path,
    demo: &GroundedDemo,
    keyframe: usize,
    channels: &ChannelMap,
) -> Result<TrackDrawing, TrackDrawingError> {
    let kf = keyframes(demo.frames, demo.fps);
    let frame_index = *kf
        .get(keyframe)
        .ok_or_else(|| TrackDrawingError::NoSuchKeyframe {
            path: path.to_owned(),
            requested: keyframe,
            available: kf.len(),
        })?;
    let mut frame = None;
    for f in FrameReader::open(path, channels.clone(), false)?.without_color() {
        let f = f?;
        if f.index == frame_index {
            frame = Some(f);
            break;
        }
    }
    let frame = frame.ok_or_else(|| TrackDrawingError::FrameMissing {
        path: path.to_owned(),
        keyframe,
        frame: frame_index,
    })?;
    let k = frame.intrinsics;
    let (mut canvas, background) =
        match keyframe_color(path, &channels.color, frame.log_time_ns, &k)? {
            Ok(canvas) => (canvas, Background::Color),
            Err(reason) => (
                shaded_depth(&frame.depth, &k)?,
                Background::Depth { reason },
            ),
        };

    let mut colors: Vec<(String, Rgb)> = Vec::new();
    let mut color_of = |name: &str| -> Rgb {
        if let Some((_, c)) = colors.iter().find(|(n, _)| n == name) {
            return *c;
        }
        let c = palette(colors.len());
        colors.push((name.to_owned(), c));
        c
    };
    // Objects in T_o order first, so a name keeps its colour across demos of one task.
    for o in &demo.objects {
        color_of(&o.name);
    }
    let mut tracks: Vec<(&str, &[TimedPose])> = Vec::new();
    for s in &demo.segments {
        tracks.push((&s.master, &s.master_in_camera));
        tracks.push((&s.slave, &s.slave_in_camera));
    }
    let tracks: Vec<(&str, Rgb, Vec<Point2<f64>>)> = tracks
        .into_iter()
        .filter(|(_, t)| !t.is_empty())
        .map(|(name, t)| (name, color_of(name), origins_px(&k, t)))
        .collect();
    colors.retain(|(name, _)| tracks.iter().any(|(n, _, _)| n == name));
    colors.push(("gripper".into(), GRIPPER_COLOR));

    // Lines first (each over a dark outline so it reads on any image), markers and names on top.
    for s in &demo.segments {
        stroke(
            &mut canvas,
            &origins_px(&k, &s.gripper_in_camera),
            GRIPPER_COLOR,
        );
    }
    for (_, color, path_px) in &tracks {
        stroke(&mut canvas, path_px, *color);
    }
    for s in &demo.segments {
        let gripper = origins_px(&k, &s.gripper_in_camera);
        if let (Some(b), Some(e)) = (gripper.first(), gripper.last()) {
            canvas.stroke_circle(*e, MARKER_RADIUS_PX + 1.0, 2.0, BLACK, 1.0);
            canvas.stroke_circle(*e, MARKER_RADIUS_PX, 2.0, GRIPPER_COLOR, 1.0);
            canvas.fill_circle(*b, MARKER_RADIUS_PX + 1.0, BLACK, 1.0);
            canvas.fill_circle(*b, MARKER_RADIUS_PX, GRIPPER_COLOR, 1.0);
            let style = LabelStyle::default();
            let at = |p: &Point2<f64>| (p.x.round() as i64 + 7, p.y.round() as i64 + 3);
            let (x, y) = at(b);
            canvas.draw_label(x, y, &format!("b{}", s.index), &style);
            let (x, y) = at(e);
            canvas.draw_label(x, y, &format!("e{}", s.index), &style);
        }
    }
    // Each object's first track start: a disc in its colour and its name above.
    let mut named: Vec<&str> = Vec::new();
    for (name, color, path_px) in &tracks {
        let Some(start) = path_px.first() else {
            continue;
        };
        if named.contains(name) {
            continue;
        }
        named.push(name);
        canvas.fill_circle(*start, MARKER_RADIUS_PX + 1.0, BLACK, 1.0);
        canvas.fill_circle(*start, MARKER_RADIUS_PX, *color, 1.0);
        let (w, _) = text_size(name, 1);
        canvas.draw_label(
            start.x.round() as i64 - w as i64 / 2 - 2,
            start.y.round() as i64 - 20,
            name,
            &LabelStyle::colored(*color),
        );
    }
    let title = format!(
        "{}  frame {frame_index}",
        demo.task_text.as_deref().unwrap_or("(no task text)")
    );
    draw_legend(&mut canvas, &title, &colors);
    Ok(TrackDrawing {
        canvas,
        keyframe,
        frame: frame_index,
        background,
        colors,
    })
}

/// Projected origins of a pose track; poses behind the camera are left out.
fn origins_px(k: &PinholeIntrinsics, track: &[TimedPose]) -> Vec<Point2<f64>> {
    track
        .iter()
        .filter_map(|p| {
            project(
                &Point3::from(p.pose.translation.vector),
                k.fx,
                k.fy,
                k.cx,
                k.cy,
            )
        })
        .collect()
}

fn stroke(canvas: &mut Canvas, path_px: &[Point2<f64>], color: Rgb) {
    canvas.draw_polyline(path_px, OUTLINE_THICKNESS_PX, BLACK, 0.6);
    canvas.draw_polyline(path_px, TRACK_THICKNESS_PX, color, 1.0);
}

fn draw_legend(canvas: &mut Canvas, title: &str, colors: &[(String, Rgb)]) {
    let rows: Vec<String> = std::iter::once(title.to_owned())
        .chain(colors.iter().map(|(n, _)| n.clone()))
        .chain(std::iter::once("disc t_b, ring t_e".to_owned()))
        .collect();
    let line_h = 11i64;
    let width = rows.iter().map(|r| text_size(r, 1).0).max().unwrap_or(0) as i64 + 20;
    canvas.fill_rect(2, 2, width, rows.len() as i64 * line_h + 4, BLACK, 0.6);
    for (i, row) in rows.iter().enumerate() {
        let y = 4 + i as i64 * line_h;
        let swatch = match i {
            0 => None,
            i if i <= colors.len() => Some(colors[i - 1].1),
            _ => None,
        };
        let x = if i == 0 { 5 } else { 16 };
        if let Some(c) = swatch {
            canvas.fill_rect(5, y + 1, 8, 8, c, 1.0);
        }
        canvas.draw_text(x, y + 1, row, WHITE, 1);
    }
}

/// The depth image as grey: Lambert shading of the surface normals from depth gradients
/// (a light above-left of the camera) mixed with a near-bright depth ramp over the 2nd–98th
/// percentiles; invalid pixels black. Shapes read even where depth varies little.
fn shaded_depth(depth: &DepthBuffer, k: &PinholeIntrinsics) -> Result<Canvas, RenderError> {
    let metres: Vec<Option<f64>> = match depth {
        DepthBuffer::Millimetres(d) => d
            .iter()
            .map(|&mm| (mm > 0).then(|| f64::from(mm) * 1e-3))
            .collect(),
        DepthBuffer::Metres(d) => d
            .iter()
            .map(|&m| (m.is_finite() && m > 0.0).then_some(f64::from(m)))
            .collect(),
    };
    let (w, h) = (k.width, k.height);
    if metres.len() != w * h {
        return Err(RenderError::BufferLength {
            width: w,
            height: h,
            expected: w * h,
            found: metres.len(),
        });
    }
    let mut valid: Vec<f64> = metres.iter().flatten().copied().collect();
    valid.sort_by(f64::total_cmp);
    let at = |q: f64| -> f64 {
        let i = (valid.len().saturating_sub(1) as f64 * q).round() as usize;
        valid.get(i).copied().unwrap_or(0.0)
    };
    let (lo, hi) = (at(0.02), at(0.98));
    let span = (hi - lo).max(1e-6);
    let z = |x: usize, y: usize| metres[y * w + x];
    // Towards the light, camera frame (x right, y down, z forward).
    let light = nalgebra::Vector3::new(-0.4, -0.6, -1.0).normalize();
    let mut rgb = Vec::with_capacity(3 * w * h);
    for y in 0..h {
        for x in 0..w {
            let Some(m) = z(x, y) else {
                rgb.extend_from_slice(&[0, 0, 0]);
                continue;
            };
            // Central differences where both neighbours are valid, one-sided otherwise.
            let slope = |a: Option<f64>, b: Option<f64>, step_px: f64, f: f64| -> f64 {
                match (a, b) {
                    (Some(a), Some(b)) => (b - a) / step_px * f / m,
                    _ => 0.0,
                }
            };
            let (xl, xr) = (x.saturating_sub(1), (x + 1).min(w - 1));
            let (yu, yd) = (y.saturating_sub(1), (y + 1).min(h - 1));
            let dzdx = slope(z(xl, y), z(xr, y), (xr - xl).max(1) as f64, k.fx);
            let dzdy = slope(z(x, yu), z(x, yd), (yd - yu).max(1) as f64, k.fy);
            // The surface z(X, Y) has the camera-facing normal (∂z/∂X, ∂z/∂Y, −1).
            let normal = nalgebra::Vector3::new(dzdx, dzdy, -1.0).normalize();
            let lambert = normal.dot(&light).max(0.0);
            let near = 1.0 - ((m - lo) / span).clamp(0.0, 1.0);
            let g = (30.0 + 220.0 * (0.4 * near + 0.6 * lambert)).round() as u8;
            rgb.extend_from_slice(&[g, g, g]);
        }
    }
    Canvas::from_rgb8(w, h, rgb)
}

/// The colour image logged at `log_time_ns` on `topic` (the sim's is [`COLOR_TOPIC`]), as a
/// canvas of the camera's size. The inner `Err` says why there is none to use (no channel,
/// JPEG, another size…); the outer one is a recording that does not read.
fn keyframe_color(
    path: &Path,
    topic: &str,
    log_time_ns: u64,
    k: &PinholeIntrinsics,
) -> Result<Result<Canvas, String>, IngestError> {
    if topic.is_empty() {
        return Ok(Err("the channel map names no colour topic".into()));
    }
    let mut stream = McapStream::open(path)?;
    while let Some(event) = stream.next_event() {
        let McapEvent::Message {
            channel,
            log_time_ns: t,
            data,
        } = event?
        else {
            continue;
        };
        if channel.topic != topic || t < log_time_ns {
            continue;
        }
        if t > log_time_ns {
            break;
        }
        let Some(schema) = &channel.schema else {
            return Ok(Err(format!("{topic} has no schema")));
        };
        let d = match ProtobufDecoder::new(schema) {
            Ok(d) => d,
            Err(reason) => return Ok(Err(reason)),
        };
        let fields = match d.decode(&data) {
            Ok(f) => f,
            Err(reason) => return Ok(Err(reason)),
        };
        let canvas = if schema.name.ends_with("CompressedImage") {
            CompressedImage::from_fields(&fields).and_then(|img| match img.format.as_str() {
                "png" => decode_png(&img.data).map_err(|e| e.to_string()),
                other => Err(format!("{other} colour is not decoded here")),
            })
        } else {
            RawImage::from_fields(&fields).and_then(|img| raw_to_canvas(&img))
        };
        return Ok(canvas.and_then(|c| {
            if (c.width(), c.height()) == (k.width, k.height) {
                Ok(c)
            } else {
                Err(format!(
                    "colour {}x{} differs from the depth camera's {}x{}",
                    c.width(),
                    c.height(),
                    k.width,
                    k.height
                ))
            }
        }));
    }
    Ok(Err(format!("no {topic} message at t = {log_time_ns} ns")))
}

/// A Foxglove RawImage (rgb8, bgr8, rgba8, bgra8, mono8) as an rgb8 canvas.
fn raw_to_canvas(img: &RawImage) -> Result<Canvas, String> {
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    let (channels, order): (usize, [usize; 3]) = match img.encoding.as_str() {
        "rgb8" => (3, [0, 1, 2]),
        "bgr8" | "8UC3" => (3, [2, 1, 0]),
        "rgba8" => (4, [0, 1, 2]),
        "bgra8" => (4, [2, 1, 0]),
        "mono8" | "8UC1" => (1, [0, 0, 0]),
        other => return Err(format!("colour encoding {other:?} is not decoded here")),
    };
    let mut rgb = Vec::with_capacity(3 * w * h);
    for row in img.data.chunks_exact(step).take(h) {
        for px in row[..w * channels].chunks_exact(channels) {
            rgb.extend(order.iter().map(|&i| px[i]));
        }
    }
    Canvas::from_rgb8(w, h, rgb).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn raw_colour_encodings_become_rgb() {
        let img = |encoding: &str, step: u32, data: Vec<u8>| RawImage {
            timestamp_ns: 0,
            frame_id: "camera".into(),
            width: 2,
            height: 1,
            encoding: encoding.into(),
            step,
            data,
        };
        let bgr = raw_to_canvas(&img("bgr8", 7, vec![1, 2, 3, 4, 5, 6, 99])).unwrap();
        assert_eq!(bgr.as_rgb8(), &[3, 2, 1, 6, 5, 4]);
        let rgba = raw_to_canvas(&img("rgba8", 8, vec![1, 2, 3, 0, 4, 5, 6, 0])).unwrap();
        assert_eq!(rgba.as_rgb8(), &[1, 2, 3, 4, 5, 6]);
        let mono = raw_to_canvas(&img("mono8", 2, vec![7, 8])).unwrap();
        assert_eq!(mono.as_rgb8(), &[7, 7, 7, 8, 8, 8]);
        assert!(raw_to_canvas(&img("32FC1", 8, vec![0; 8])).is_err());
    }

    #[test]
    fn depth_shades_near_bright_and_invalid_black() {
        // A wall facing the camera at 0.5 m, a step back to 1 m, an invalid pixel.
        let k = PinholeIntrinsics::new(10.0, 10.0, 3.0, 0.0, 7, 1).unwrap();
        let mm = vec![500, 500, 500, 1000, 1000, 1000, 0];
        let c = shaded_depth(&DepthBuffer::Millimetres(mm), &k).unwrap();
        let g = |x| c.pixel(x, 0).unwrap()[0];
        assert_eq!(g(0), g(1), "a flat wall shades evenly");
        assert_eq!(g(4), g(5));
        assert!(g(0) > g(5) + 50, "near {} vs far {}", g(0), g(5));
        assert_eq!(c.pixel(6, 0), Some([0; 3]));
        // A frontal wall faces the light at cos = 1/|(−0.4, −0.6, −1)|.
        let lambert = 1.0 / (0.16f64 + 0.36 + 1.0).sqrt();
        assert_eq!(f64::from(g(5)), (30.0 + 220.0 * 0.6 * lambert).round());
        assert!(shaded_depth(&DepthBuffer::Millimetres(vec![1; 3]), &k).is_err());
    }
}
