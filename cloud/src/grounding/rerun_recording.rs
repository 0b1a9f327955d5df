//! A rerun recording (`.rrd`) of a grounded demo, to look at the grounding in 3-D and over time
//! with the rerun viewer: what the track PNG (`track_drawing`) draws over one keyframe, for
//! every frame. The recording's frames are streamed from the MCAP file (one in memory at a
//! time) and logged on two timelines, `frame` (the frame index) and `time` (seconds from the
//! first frame).
//!
//! Entity paths (`world` is the recording's world frame, z up; without a camera pose it is the
//! camera frame of the first frame):
//!
//! | path | what |
//! |---|---|
//! | `world` | view coordinates (right-handed, z up; the camera's x right, y down, z forward without a camera pose) |
//! | `world/camera` | `Transform3D` world_from_camera, at each frame where it changes |
//! | `world/camera/image` | `Pinhole`: the depth camera's intrinsics and resolution |
//! | `world/camera/image/rgb` | `Image`: the colour image (rgb8) when it shares the depth camera |
//! | `world/camera/image/depth` | `DepthImage`: the depth image (shown as a point cloud in 3-D) |
//! | `color` | `Image`: a colour image of another size than the depth camera's (2-D only) |
//! | `world/camera/<demonstrator>` | `Transform3D` camera_from_tcp of ξ_G (`gripper` or `hand`) per tracked frame, its axes |
//! | `world/camera/objects/<name>` | `Transform3D` camera_from_object of each ξ_O per tracked frame, its axes |
//! | `world/camera/objects/<name>/model` | `Mesh3D`: the object model the tracker registers, from the object's first tracked frame |
//! | `world/paths/<name>` | `LineStrips3D`: the whole track's origin path in the world (static) |
//! | `world/segments/<i>` | `LineStrips3D`: the gripper, master and slave paths over segment i (static) |
//! | `world/segments/<i>/contacts` | `Points3D`: the gripper at t_b (`b<i>`) and t_e (`e<i>`) (static) |
//! | `segments` | `TextLog`: each segment at t_b (phase, master, slave, frames, text) and its end at t_e |
//! | `plots/gripper_width_m` | `Scalars`: the finger opening, robot demos |
//! | `task` | `TextDocument`: T_t and T_o with their relations (static) |
//!
//! Colours are the PNG's: T_o's objects in order from the palette, the demonstrator white.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use fmimic_shared::geometry::{GeometryError, PinholeIntrinsics};
use fmimic_shared::model::{EntityTrack, GroundedDemo, Phase};
use fmimic_shared::render::{Rgb, palette};
use nalgebra::{Isometry3, Point3};
use re_sdk::{EntityPath, EntityPathPart, RecordingStream, RecordingStreamBuilder};
use re_sdk_types::AsComponents;
use re_sdk_types::archetypes::{
    DepthImage, Image, LineStrips3D, Mesh3D, Pinhole, Points3D, Scalars, TextDocument, TextLog,
    Transform3D, TransformAxes3D, ViewCoordinates,
};
use re_sdk_types::components::{self, Color, MediaType, TextLogLevel};
use re_sdk_types::datatypes::{ChannelDatatype, Quaternion, Rgba32};
use thiserror::Error;

use super::object_model::ObjectModel;
use super::task_recognition::keyframes;
use super::track_drawing::GRIPPER_COLOR;
use crate::ingest::{ChannelMap, DepthBuffer, FrameReader, IngestError, read_demo_metadata};

/// The timeline of frame indices.
pub const FRAME_TIMELINE: &str = "frame";
/// The timeline of seconds from the first frame.
pub const TIME_TIMELINE: &str = "time";
/// Axis length drawn at the gripper's and the objects' origins, metres.
const AXIS_LENGTH_M: f32 = 0.05;
const PATH_RADIUS_M: f32 = 0.002;
const MARKER_RADIUS_M: f32 = 0.006;

/// What goes into the recording beyond the tracks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RerunParams {
    /// Images on every `image_stride`-th frame and on every keyframe; 1 logs every frame.
    pub image_stride: u64,
    /// Log the depth image with the colour image.
    pub depth: bool,
}

impl Default for RerunParams {
    fn default() -> Self {
        Self {
            image_stride: 1,
            depth: true,
        }
    }
}

/// What a recording holds.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RerunSummary {
    pub frames: u64,
    pub color_images: u64,
    pub depth_images: u64,
    /// Each track's entity path and the number of poses logged on it.
    pub tracks: Vec<(String, usize)>,
    pub segments: usize,
}

#[derive(Debug, Error)]
pub enum RerunRecordingError {
    #[error(transparent)]
    Ingest(#[from] IngestError),
    #[error("{path}: cannot write the rerun recording: {source}")]
    Create {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: rerun: {reason}")]
    Rerun { path: PathBuf, reason: String },
    #[error("{path}: the model of {object}: {source}")]
    Model {
        path: PathBuf,
        object: String,
        #[source]
        source: GeometryError,
    },
}

/// An entity path from unescaped parts (object names may hold any character).
fn entity(parts: &[&str]) -> EntityPath {
    EntityPath::new(parts.iter().map(|p| EntityPathPart::new(*p)).collect())
}

fn color(rgb: Rgb) -> Color {
    Color::from_rgb(rgb[0], rgb[1], rgb[2])
}

fn point(p: &Point3<f64>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

/// A pose as a rerun transform (parent_from_child: p_parent = pose · p_child).
fn transform(pose: &Isometry3<f64>) -> Transform3D {
    let q = pose.rotation.coords; // i, j, k, w
    Transform3D::from_translation_rotation(
        point(&Point3::from(pose.translation.vector)),
        Quaternion::from_xyzw([q.x as f32, q.y as f32, q.z as f32, q.w as f32]),
    )
}

/// The pinhole of `k`. Rerun puts pixel (0, 0)'s corner at the origin, our intrinsics put its
/// centre there (docs/FORMATS.md): the principal point moves by half a pixel.
fn pinhole(k: &PinholeIntrinsics) -> Pinhole {
    let (fx, fy) = (k.fx as f32, k.fy as f32);
    let (cx, cy) = (k.cx as f32 + 0.5, k.cy as f32 + 0.5);
    Pinhole::new([[fx, 0.0, 0.0], [0.0, fy, 0.0], [cx, cy, 1.0]])
        .with_resolution([k.width as f32, k.height as f32])
        .with_camera_xyz(components::ViewCoordinates::RDF)
}

fn depth_image(depth: &DepthBuffer, k: &PinholeIntrinsics) -> DepthImage {
    let resolution = [k.width as u32, k.height as u32];
    match depth {
        DepthBuffer::Millimetres(mm) => {
            let bytes: Vec<u8> = mm.iter().flat_map(|d| d.to_ne_bytes()).collect();
            DepthImage::from_gray16(bytes, resolution).with_meter(1000.0_f32)
        }
        DepthBuffer::Metres(m) => {
            let bytes: Vec<u8> = m.iter().flat_map(|d| d.to_ne_bytes()).collect();
            DepthImage::from_data_type_and_bytes(bytes, resolution, ChannelDatatype::F32)
                .with_meter(1.0_f32)
        }
    }
}

/// One track of the demo and where it is logged.
struct LoggedTrack<'a> {
    track: &'a EntityTrack,
    entity: EntityPath,
    color: Rgb,
    model: Option<ObjectModel>,
}

/// The recording stream and the file it writes, for errors.
struct Log<'a> {
    rec: RecordingStream,
    out: &'a Path,
}

impl Log<'_> {
    fn error(&self, reason: impl std::fmt::Display) -> RerunRecordingError {
        RerunRecordingError::Rerun {
            path: self.out.to_owned(),
            reason: reason.to_string(),
        }
    }

    fn at(&self, frame: u64, t_s: f64) {
        self.rec.set_time_sequence(FRAME_TIMELINE, frame as i64);
        self.rec.set_duration_secs(TIME_TIMELINE, t_s);
    }

    fn log(
        &self,
        path: impl Into<EntityPath>,
        what: &impl AsComponents,
    ) -> Result<(), RerunRecordingError> {
        self.rec.log(path, what).map_err(|e| self.error(e))
    }

    fn log_static(
        &self,
        path: impl Into<EntityPath>,
        what: &impl AsComponents,
    ) -> Result<(), RerunRecordingError> {
        self.rec.log_static(path, what).map_err(|e| self.error(e))
    }
}

/// Writes the rerun recording of `demo` (grounded from the recording at `path`, whose topics
/// `channels` names) to `out`.
pub fn write_rerun_recording(
    path: &Path,
    demo: &GroundedDemo,
    channels: &ChannelMap,
    params: &RerunParams,
    out: &Path,
) -> Result<RerunSummary, RerunRecordingError> {
    let metadata = read_demo_metadata(path)?;
    // The SDK's own error for an unwritable file is less plain: try the file first.
    std::fs::File::create(out).map_err(|source| RerunRecordingError::Create {
        path: out.to_owned(),
        source,
    })?;
    let name = path
        .file_stem()
        .map_or_else(|| "demo".to_owned(), |s| s.to_string_lossy().into_owned());
    let rec = RecordingStreamBuilder::new("fmimic")
        .recording_name(name)
        // An explicit file: not switched off by the `RERUN` environment variable.
        .enabled(true)
        .save(out)
        .map_err(|e| RerunRecordingError::Rerun {
            path: out.to_owned(),
            reason: e.to_string(),
        })?;
    // Only the demo's own timelines.
    rec.set_log_time_enabled(false);
    rec.set_log_tick_enabled(false);
    let log = Log { rec, out };

    // Colours as the PNG gives them: T_o's objects first, then the other tracked objects.
    let mut colors: Vec<(String, Rgb)> = Vec::new();
    for name in demo
        .objects
        .iter()
        .map(|o| o.name.as_str())
        .chain(demo.tracks.iter().map(|t| t.name.as_str()))
    {
        if metadata.objects.iter().any(|o| o.name == name) && !colors.iter().any(|(n, _)| n == name)
        {
            colors.push((name.to_owned(), palette(colors.len())));
        }
    }
    let mut tracks: Vec<LoggedTrack<'_>> = Vec::new();
    for track in &demo.tracks {
        let description = metadata.objects.iter().find(|o| o.name == track.name);
        let logged = match description {
            Some(o) => LoggedTrack {
                track,
                entity: entity(&["world", "camera", "objects", &track.name]),
                color: colors
                    .iter()
                    .find(|(n, _)| *n == track.name)
                    .map_or(GRIPPER_COLOR, |(_, c)| *c),
                model: Some(ObjectModel::from_description(o).map_err(|source| {
                    RerunRecordingError::Model {
                        path: path.to_owned(),
                        object: track.name.clone(),
                        source,
                    }
                })?),
            },
            // Not an object of the scene: the demonstrator (gripper or hand).
            None => LoggedTrack {
                track,
                entity: entity(&["world", "camera", &track.name]),
                color: GRIPPER_COLOR,
                model: None,
            },
        };
        tracks.push(logged);
    }

    let world_known = demo.world_from_camera.is_some();
    let view = if world_known {
        ViewCoordinates::RIGHT_HAND_Z_UP()
    } else {
        ViewCoordinates::RDF()
    };
    log.log_static("world", &view)?;
    log.log_static(
        "task",
        &TextDocument::new(task_text(demo)).with_media_type(MediaType::markdown()),
    )?;

    // The frames, streamed: camera, images, gripper opening, and every track's pose.
    let key: BTreeSet<u64> = keyframes(demo.frames, demo.fps).into_iter().collect();
    let stride = params.image_stride.max(1);
    let mut summary = RerunSummary {
        segments: demo.segments.len(),
        ..RerunSummary::default()
    };
    let mut counts = vec![0usize; tracks.len()];
    let mut frame_times: BTreeMap<u64, f64> = BTreeMap::new();
    let mut world_from_camera_at: BTreeMap<u64, Isometry3<f64>> = BTreeMap::new();
    let (mut first_ns, mut camera, mut intrinsics) = (None, None, None);
    for frame in FrameReader::open(path, channels.clone(), false)? {
        let mut frame = frame?;
        let first = *first_ns.get_or_insert(frame.log_time_ns);
        let t_s = frame.log_time_ns.saturating_sub(first) as f64 * 1e-9;
        log.at(frame.index, t_s);
        frame_times.insert(frame.index, t_s);
        summary.frames += 1;
        let world_from_camera = frame.world_from_camera.unwrap_or_else(Isometry3::identity);
        world_from_camera_at.insert(frame.index, world_from_camera);
        if camera != Some(world_from_camera) {
            log.log("world/camera", &transform(&world_from_camera))?;
            camera = Some(world_from_camera);
        }
        let k = frame.intrinsics;
        if intrinsics != Some(k) {
            log.log("world/camera/image", &pinhole(&k))?;
            intrinsics = Some(k);
        }
        if frame.index % stride == 0 || key.contains(&frame.index) {
            if let Some(c) = frame.color.take() {
                let registered = (c.width as usize, c.height as usize) == (k.width, k.height);
                let at = if registered {
                    "world/camera/image/rgb"
                } else {
                    "color"
                };
                log.log(at, &Image::from_rgb24(c.rgb, [c.width, c.height]))?;
                summary.color_images += 1;
            }
            if params.depth {
                log.log("world/camera/image/depth", &depth_image(&frame.depth, &k))?;
                summary.depth_images += 1;
            }
        }
        if let Some(width) = frame.gripper_width_m {
            log.log("plots/gripper_width_m", &Scalars::single(width))?;
        }
        let Ok(index) = u32::try_from(frame.index) else {
            continue;
        };
        for (t, count) in tracks.iter().zip(&mut counts) {
            if let Some(pose) = t.track.at(index) {
                log.log(t.entity.clone(), &transform(&pose.pose))?;
                *count += 1;
            }
        }
    }

    // From each track's first pose on: its axes, an object's model.
    for t in &tracks {
        let Some(&first) = t.track.frames.first() else {
            continue;
        };
        let first = u64::from(first);
        log.at(first, frame_times.get(&first).copied().unwrap_or(0.0));
        log.log(t.entity.clone(), &TransformAxes3D::new(AXIS_LENGTH_M))?;
        match &t.model {
            Some(model) => {
                let vertices: Vec<[f32; 3]> = model.mesh.vertices.iter().map(point).collect();
                let triangles: Vec<[u32; 3]> = model
                    .mesh
                    .triangles
                    .iter()
                    .map(|tri| tri.map(|i| i as u32))
                    .collect();
                let mesh = Mesh3D::new(vertices)
                    .with_triangle_indices(triangles)
                    .with_albedo_factor(Rgba32::from_rgb(t.color[0], t.color[1], t.color[2]));
                log.log(t.entity.join(&entity(&["model"])), &mesh)?;
            }
            None => {
                let origin = Points3D::new([[0.0f32; 3]])
                    .with_colors([color(t.color)])
                    .with_radii([MARKER_RADIUS_M])
                    .with_labels([t.track.name.as_str()]);
                log.log(t.entity.clone(), &origin)?;
            }
        }
    }

    // The paths in the world frame (the camera may move): whole tracks, then each segment's.
    let in_world = |track: &EntityTrack, frames: std::ops::RangeInclusive<u32>| -> Vec<[f32; 3]> {
        track
            .frames
            .iter()
            .zip(&track.poses_in_camera)
            .filter(|(f, _)| frames.contains(*f))
            .map(|(f, p)| {
                let world_from_camera = world_from_camera_at
                    .range(..=u64::from(*f))
                    .next_back()
                    .map_or_else(Isometry3::identity, |(_, w)| *w);
                point(&(world_from_camera * Point3::from(p.pose.translation.vector)))
            })
            .collect()
    };
    for t in &tracks {
        let strip = LineStrips3D::new([in_world(t.track, 0..=u32::MAX)])
            .with_colors([color(t.color)])
            .with_radii([PATH_RADIUS_M])
            .with_labels([t.track.name.as_str()]);
        log.log_static(entity(&["world", "paths", &t.track.name]), &strip)?;
    }
    let demonstrator = tracks.iter().find(|t| t.model.is_none());
    let mut events: Vec<(u32, String)> = Vec::new();
    for s in &demo.segments {
        let frames = s.begin_frame..=s.end_frame;
        let index = s.index.to_string();
        let mut strips: Vec<(Vec<[f32; 3]>, Rgb, String)> = Vec::new();
        let mut seen: Vec<&str> = Vec::new();
        for name in [
            demonstrator.map(|t| t.track.name.as_str()),
            Some(s.master.as_str()),
            Some(s.slave.as_str()),
        ]
        .into_iter()
        .flatten()
        {
            if seen.contains(&name) {
                continue;
            }
            seen.push(name);
            if let Some(t) = tracks.iter().find(|t| t.track.name == name) {
                let path = in_world(t.track, frames.clone());
                if !path.is_empty() {
                    strips.push((path, t.color, format!("{} τ{index}", t.track.name)));
                }
            }
        }
        let segment = entity(&["world", "segments", &index]);
        let gripper_path = demonstrator.map(|t| in_world(t.track, frames.clone()));
        if let Some((b, e)) = gripper_path
            .as_ref()
            .and_then(|p| Some((*p.first()?, *p.last()?)))
        {
            let contacts = Points3D::new([b, e])
                .with_colors([color(GRIPPER_COLOR), color(GRIPPER_COLOR)])
                .with_radii([MARKER_RADIUS_M, MARKER_RADIUS_M * 0.6])
                .with_labels([format!("b{index}"), format!("e{index}")]);
            log.log_static(segment.join(&entity(&["contacts"])), &contacts)?;
        }
        let paths = LineStrips3D::new(strips.iter().map(|(p, _, _)| p.clone()))
            .with_colors(strips.iter().map(|(_, c, _)| color(*c)))
            .with_radii([PATH_RADIUS_M * 1.5])
            .with_labels(strips.iter().map(|(_, _, l)| l.clone()));
        log.log_static(segment, &paths)?;

        // The segment in the text log at t_b, its end at t_e.
        let phase = match s.phase {
            Phase::Grasp => "grasp",
            Phase::Manipulation => "manipulation",
        };
        events.push((
            s.begin_frame,
            format!(
                "τ{index} {phase}: master {}, slave {}, frames {}–{}: {}",
                s.master, s.slave, s.begin_frame, s.end_frame, s.text
            ),
        ));
        events.push((
            s.end_frame,
            format!("τ{index} {phase} ends (t_e = frame {})", s.end_frame),
        ));
    }
    // In time order (segments overlap): the viewer keeps a sorted log.
    events.sort_by_key(|(frame, _)| *frame);
    for (frame, text) in events {
        let t_s = frame_times.get(&u64::from(frame)).copied().unwrap_or(0.0);
        log.at(u64::from(frame), t_s);
        log.log(
            "segments",
            &TextLog::new(text).with_level(TextLogLevel::INFO),
        )?;
    }

    summary.tracks = tracks
        .iter()
        .zip(counts)
        .map(|(t, n)| (t.entity.to_string(), n))
        .collect();
    log.rec.flush_blocking().map_err(|e| log.error(e))?;
    // Dropping the last handle writes the file's footer and closes it.
    drop(log);
    Ok(summary)
}

/// T_t and T_o as markdown.
fn task_text(demo: &GroundedDemo) -> String {
    let mut text = format!(
        "# {}\n\n{} frames at {} fps, {} segments\n\n",
        demo.task_text.as_deref().unwrap_or("(no task text)"),
        demo.frames,
        demo.fps,
        demo.segments.len()
    );
    for o in &demo.objects {
        let relations: Vec<String> = o
            .relations
            .iter()
            .map(|r| format!("{} {}", format!("{:?}", r.kind).to_lowercase(), r.other))
            .collect();
        let _ = writeln!(text, "- {}: {}", o.name, relations.join(", "));
    }
    text
}
