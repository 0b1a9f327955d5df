//! The grounding pipeline of one demo (paper: "Human-object Interaction Grounding"): task
//! recognition → video parsing → subtask recognition → interaction estimation, into a
//! [`GroundedDemo`]. With the offline reasoner, T_t comes from the user or the recording's
//! metadata and T_o's relations from geometry.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::Instant;

use fmimic_shared::geometry::{
    BackProjectionOptions, GeometryError, InstanceMask, back_project_depth,
};
use fmimic_shared::model::{ContentHash, EntityTrack, GroundedDemo, Phase, Segment, TimedPose};
use fmimic_shared::reasoner::Reasoner;
use fmimic_shared::validate::{SCHEMA_VERSION, Validate, ValidationError};
use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;
use thiserror::Error;

use super::interaction_estimation::{HandPoseError, gripper_in_camera};
use super::object_model::ObjectModel;
use super::object_pose_tracking::{ObjectTracker, PoseEstimate, TrackerParams};
use super::pose_smoothing::{PoseMeasurement, SmoothingError, SmoothingParams, smooth_track};
use super::subtask_recognition::{SubtaskLabel, recognize_subtasks};
use super::task_recognition::recognize_task;
use super::video_parsing::{
    VideoParser, VideoParsingError, VideoParsingParams, earlier_begin, fixed_objects,
    model_cloud_distance, without_joint_contacts,
};
use super::view_consistency::SceneDepth;
use crate::ingest::{
    ChannelMap, DemoMetadata, FrameReader, IngestError, ObjectDescription, read_demo_metadata,
};

#[derive(Debug, Clone)]
pub struct GroundingParams {
    pub video: VideoParsingParams,
    pub tracker: TrackerParams,
    /// Smoothing of the object tracks; `None` (the default) keeps the raw ICP poses. Off by
    /// default: on the 10 Hz sim demos of docs/RESULTS.md it made several tracks worse.
    pub smoothing: Option<SmoothingParams>,
    /// Objects are tracked on every `tracking_stride`-th frame (and the last); the smoother
    /// fills the frames in between from the motion prior.
    pub tracking_stride: u64,
    /// Which topic holds what (`fmimic ground --channels FILE|preset`); the sim's by default.
    pub channels: ChannelMap,
}

impl Default for GroundingParams {
    fn default() -> Self {
        Self {
            video: VideoParsingParams::default(),
            tracker: TrackerParams::default(),
            smoothing: None,
            tracking_stride: 1,
            channels: ChannelMap::default(),
        }
    }
}

/// Wall time of each step, seconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct GroundingTimings {
    pub task_recognition: f64,
    /// Waiting for the recording's frames (one pass, shared by the steps below), decoded on a
    /// thread of their own while the steps work.
    pub frame_reading: f64,
    pub video_parsing: f64,
    pub subtask_recognition: f64,
    /// Object points, global registration and ICP tracking (parallel over objects).
    pub interaction_estimation: f64,
    pub pose_smoothing: f64,
    pub total: f64,
}

#[derive(Debug, Error)]
pub enum GroundingError {
    #[error(transparent)]
    Ingest(#[from] IngestError),
    #[error(transparent)]
    VideoParsing(#[from] VideoParsingError),
    #[error("{path}: {reason}")]
    Metadata { path: PathBuf, reason: String },
    #[error("{path}: frame {frame}: {source}")]
    Geometry {
        path: PathBuf,
        frame: u64,
        #[source]
        source: GeometryError,
    },
    #[error("{path}: frame {frame}: {source}")]
    HandPose {
        path: PathBuf,
        frame: u64,
        #[source]
        source: HandPoseError,
    },
    #[error("{path}: reasoner: {source}")]
    Reasoner {
        path: PathBuf,
        #[source]
        source: fmimic_shared::reasoner::ReasonerError,
    },
    #[error("{path}: smoothing the track of {object}: {source}")]
    Smoothing {
        path: PathBuf,
        object: String,
        #[source]
        source: SmoothingError,
    },
    #[error("{path}: the grounded demo is invalid: {source}")]
    Invalid {
        path: PathBuf,
        #[source]
        source: ValidationError,
    },
}

fn file_hash(path: &Path) -> Result<ContentHash, IngestError> {
    let io = |source| IngestError::Io {
        path: path.to_owned(),
        source,
    };
    let mut file = std::fs::File::open(path).map_err(io)?;
    let mut hasher = blake3::Hasher::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = file.read(&mut buf).map_err(io)?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(ContentHash::from_blake3(hasher.finalize()))
}

/// The mask label of the demonstrator (gripper or hand) of a recording.
pub fn demonstrator_entity(metadata: &DemoMetadata, params: &VideoParsingParams) -> Option<String> {
    params
        .hand_entities
        .iter()
        .find(|h| metadata.mask_labels.values().any(|l| l == *h))
        .cloned()
}

/// At most `max` points, uniformly strided.
fn strided(points: Vec<Point3<f64>>, max: usize) -> Vec<Point3<f64>> {
    if points.len() <= max {
        return points;
    }
    let step = points.len().div_ceil(max.max(1));
    points.into_iter().step_by(step).collect()
}

/// Reads and parses a recording's `fmimic` metadata record.
pub fn demo_metadata(path: &Path) -> Result<DemoMetadata, GroundingError> {
    Ok(read_demo_metadata(path)?)
}

/// Decoded frames waiting for video parsing and back-projection at most (a 640×480 frame's
/// depth and mask are about 1.5 MB).
const FRAMES_IN_FLIGHT: usize = 4;

/// Whether the object is a part that cannot turn: on a slide joint, or fixed in place.
fn cannot_turn(object: &ObjectDescription) -> bool {
    matches!(object.joint.as_str(), "slide" | "fixed")
}

/// The demonstrator's observed points kept per frame at most (uniformly strided).
const HAND_POINTS: usize = 1000;

/// The scene's depth is kept in blocks of this many sampled pixels a side.
const SCENE_BLOCK_SAMPLES: usize = 2;

/// One object's observed points: (frame, points in the camera frame) per tracked frame.
type FrameClouds = Vec<(u64, Vec<Point3<f64>>)>;

/// An object tracked by interaction estimation.
struct TrackedObject {
    /// Its index among the recording's candidate objects.
    candidate: usize,
    /// Its tracker, which holds the model.
    tracker: ObjectTracker,
    /// ξ_O: its pose per frame where it was found.
    track: Vec<(u64, PoseEstimate)>,
}

/// Contact begins of held objects completed by their models. Video parsing's `dist()` sees only
/// the visible surfaces: a held tool's working side (a brush's bristles under its head) faces
/// away from the camera and reaches an object before anything seen of the tool does, so the ε
/// marker comes late (6 frames for a sweep's strokes at 10 Hz). Once the tool is tracked its
/// registered model stands for the whole tool: each stroke of a tool sweep (a manipulation
/// segment that gathers objects) whose master or slave is held (in a grasp segment of it) at
/// t_b begins instead at the first frame of the run of frames before t_b in which the tool is
/// still held and its posed model is within ε of the cloud of the other entity or of an object
/// the stroke gathers (video parsing's marker equation on the completed cloud). The begin never
/// moves before the end of the segment before it, and only moves earlier: the model contains
/// every visible point of the tool.
///
/// Only strokes, for now. On a placement (a held fruit brought onto its plate) the same rule
/// moves the begin one frame earlier, nearer the true contact, but the learner's trajectory
/// families then no longer merge three put_fruit_on_plate demos into one program (one demo
/// reproduced 9 mm off; 0.1 mm with the visible-surface begins), so placements keep video
/// parsing's begins until the learner takes the extra frame.
fn complete_contact_begins(
    labels: &mut [SubtaskLabel],
    candidates: &[&ObjectDescription],
    clouds: &[FrameClouds],
    tracks: &[TrackedObject],
    epsilon_m: f64,
    held_in: impl Fn(&str, u64) -> bool,
) {
    let index_of = |name: &str| candidates.iter().position(|o| o.name == name);
    let cloud_at = |i: usize, frame: u64| {
        clouds[i]
            .binary_search_by_key(&frame, |(f, _)| *f)
            .ok()
            .map(|k| clouds[i][k].1.as_slice())
    };
    let ends: Vec<u64> = labels.iter().map(|l| l.end_frame).collect();
    for label in labels
        .iter_mut()
        .filter(|l| l.phase == Phase::Manipulation && !l.gathered.is_empty())
    {
        let t_b = label.begin_frame;
        let Some((tool, other)) = [(&label.master, &label.slave), (&label.slave, &label.master)]
            .into_iter()
            .find(|(tool, _)| held_in(tool, t_b))
        else {
            continue;
        };
        let Some(TrackedObject { tracker, track, .. }) =
            index_of(tool).and_then(|i| tracks.iter().find(|t| t.candidate == i))
        else {
            continue;
        };
        let partners: Vec<usize> = std::iter::once(other)
            .chain(&label.gathered)
            .filter_map(|name| index_of(name))
            .collect();
        let floor = ends.iter().filter(|&&e| e < t_b).max().map_or(0, |e| e + 1);
        label.begin_frame = earlier_begin(t_b, floor, |frame| {
            let Ok(k) = track.binary_search_by_key(&frame, |(f, _)| *f) else {
                return false;
            };
            let pose = &track[k].1.camera_from_object;
            held_in(tool, frame)
                && partners.iter().any(|&p| {
                    cloud_at(p, frame).is_some_and(|points| {
                        model_cloud_distance(tracker.model_tree(), pose, points) < epsilon_m
                    })
                })
        });
    }
}

/// Grounds one recording. `task_text` overrides the recording's own instruction.
pub fn ground(
    path: &Path,
    task_text: Option<&str>,
    params: &GroundingParams,
    reasoner: &dyn Reasoner,
) -> Result<(GroundedDemo, GroundingTimings), GroundingError> {
    let started = Instant::now();
    let metadata_error = |reason: String| GroundingError::Metadata {
        path: path.to_owned(),
        reason,
    };
    let metadata = demo_metadata(path)?;
    let task_text = task_text
        .map(str::to_owned)
        .or_else(|| metadata.task_text.clone());
    let hand = demonstrator_entity(&metadata, &params.video).ok_or_else(|| {
        metadata_error(format!(
            "no demonstrator ({}) among the mask labels",
            params.video.hand_entities.join(", ")
        ))
    })?;

    // Task recognition: keyframes, detections, the reasoner's T_t and T_o.
    let t = Instant::now();
    let mut not_objects = params.video.ignored_entities.clone();
    not_objects.push(hand.clone());
    let recognition = recognize_task(
        path,
        &metadata,
        metadata.frames.unwrap_or(0),
        &not_objects,
        task_text.as_deref(),
        reasoner,
        &params.channels,
    )?;
    let task_text = Some(recognition.task_text);
    let task_recognition = t.elapsed().as_secs_f64();

    // One pass over the frames. Video parsing: contact markers t_b / t_e and segments (paper
    // eq. for t_b, t_e). The same pass keeps ξ_G and each object's observed points for
    // interaction estimation, so the recording is decoded once.
    let mut parser = VideoParser::new(&metadata.mask_labels, params.video.clone())?
        .with_fixed(fixed_objects(&metadata));
    let candidates: Vec<&ObjectDescription> = metadata
        .objects
        .iter()
        .filter(|o| !not_objects.contains(&o.name))
        .collect();
    let stride = params.tracking_stride.max(1);
    let mut clouds: Vec<FrameClouds> = vec![Vec::new(); candidates.len()];
    // The demonstrator's own observed points per tracked frame, where a part on a slide joint
    // or fixed will use them: a pose that puts it through the fingers is wrong
    // (`ObjectTracker::hold_orientation`).
    let hand_mask_id = metadata
        .mask_labels
        .iter()
        .find(|(_, name)| **name == hand)
        .map(|(id, _)| *id)
        .filter(|_| candidates.iter().any(|o| cannot_turn(o)));
    let mut hand_clouds: BTreeMap<u64, Vec<Point3<f64>>> = BTreeMap::new();
    // The whole depth image per tracked frame, coarsely, for the free-space test of parts no
    // view shows (`ObjectTracker::resolve_near_turns`).
    let mut scenes: BTreeMap<u64, SceneDepth> = BTreeMap::new();
    let mut frame_times: BTreeMap<u64, f64> = BTreeMap::new();
    let mut gripper_track: BTreeMap<u64, TimedPose> = BTreeMap::new();
    let mut world_from_camera: Option<Isometry3<f64>> = None;
    // The camera's pose in the world, per frame where it is known.
    let mut camera_poses: BTreeMap<u64, Isometry3<f64>> = BTreeMap::new();
    let mut frames = 0u64;
    let (mut video_parsing, mut object_points) = (0.0, 0.0);
    let mut frame_reading = 0.0;
    let last_frame = metadata.frames.map(|n| n.saturating_sub(1));
    // Frames are decoded on a thread of their own, at most FRAMES_IN_FLIGHT ahead of the steps
    // that use them (decoding is a third of the pass; the two overlap on two cores). The first
    // error stops both: the receiver goes, and the reader's next send fails.
    let reader = FrameReader::open(path, params.channels.clone(), false)?.without_color();
    std::thread::scope(|scope| -> Result<(), GroundingError> {
        let (sender, receiver) = std::sync::mpsc::sync_channel(FRAMES_IN_FLIGHT);
        scope.spawn(move || {
            for frame in reader {
                let failed = frame.is_err();
                if sender.send(frame).is_err() || failed {
                    break;
                }
            }
        });
        loop {
            let t = Instant::now();
            let Ok(frame) = receiver.recv() else {
                break;
            };
            frame_reading += t.elapsed().as_secs_f64();
            let frame = frame?;
            frames += 1;
            let t = Instant::now();
            parser.push(&frame)?;
            video_parsing += t.elapsed().as_secs_f64();
            let t_s = frame.log_time_ns as f64 * 1e-9;
            frame_times.insert(frame.index, t_s);
            if frame.index == 0 {
                world_from_camera = frame.world_from_camera;
            }
            if let Some(pose) = frame.world_from_camera {
                camera_poses.insert(frame.index, pose);
            }
            let gripper = gripper_in_camera(&frame).map_err(|source| GroundingError::HandPose {
                path: path.to_owned(),
                frame: frame.index,
                source,
            })?;
            if let Some((pose, _)) = gripper {
                gripper_track.insert(frame.index, TimedPose { t_s, pose });
            }
            if frame.index % stride != 0 && Some(frame.index) != last_frame {
                continue;
            }
            let t = Instant::now();
            let pixel_stride = params.video.pixel_stride(frame.intrinsics.width);
            let masked_points = |label: u16| {
                let Some(labels) = frame.mask.as_deref() else {
                    return Err(metadata_error(format!(
                        "frame {} has no instance mask",
                        frame.index
                    )));
                };
                let options = BackProjectionOptions {
                    stride: pixel_stride,
                    mask: Some(InstanceMask { labels, label }),
                };
                back_project_depth(&frame.intrinsics, frame.depth.as_image(), &options)
                    .map(|p| p.points_in_camera)
                    .map_err(|source| GroundingError::Geometry {
                        path: path.to_owned(),
                        frame: frame.index,
                        source,
                    })
            };
            for (object, cloud) in candidates.iter().zip(&mut clouds) {
                let points = masked_points(object.mask_id)?;
                cloud.push((frame.index, strided(points, params.tracker.max_icp_points)));
            }
            if let Some(scene) = SceneDepth::new(
                &frame.intrinsics,
                frame.depth.as_image(),
                SCENE_BLOCK_SAMPLES * pixel_stride,
                pixel_stride,
            ) {
                scenes.insert(frame.index, scene);
            }
            if let Some(id) = hand_mask_id {
                let points = masked_points(id)?;
                hand_clouds.insert(frame.index, strided(points, HAND_POINTS));
            }
            object_points += t.elapsed().as_secs_f64();
        }
        Ok(())
    })?;
    let t = Instant::now();
    let intervals = without_joint_contacts(parser.finish()?, &metadata.objects);
    video_parsing += t.elapsed().as_secs_f64();

    // Subtask recognition: phase, master, slave, text per segment.
    let t = Instant::now();
    let mut labels = recognize_subtasks(
        &intervals,
        &hand,
        task_text.as_deref(),
        metadata.fps.unwrap_or(30.0),
        reasoner,
    )
    .map_err(|source| GroundingError::Reasoner {
        path: path.to_owned(),
        source,
    })?;
    let subtask_recognition = t.elapsed().as_secs_f64();

    // Interaction estimation: ξ_O for the objects the segments involve, one object per task.
    let t = Instant::now();
    let mut involved: Vec<usize> = Vec::new();
    for label in &labels {
        for name in [&label.master, &label.slave] {
            if let Some(i) = candidates.iter().position(|o| &o.name == name)
                && !involved.contains(&i)
            {
                involved.push(i);
            }
        }
    }
    // No segment (no contact within ε): track every task object, so that the learner can tell
    // which one the hand comes to rest on (a reach, `learner::reach`).
    if labels.is_empty() {
        involved = (0..candidates.len()).collect();
    }
    let geometry = |frame: u64| {
        move |source| GroundingError::Geometry {
            path: path.to_owned(),
            frame,
            source,
        }
    };
    // The frames each object is held in: its grasp segments, whose markers are the fingers
    // closing on it and opening (a manipulation segment of a held object may outlast the hold:
    // a peg left in its hole stays in contact with the board). The hand's motion predicts it
    // there.
    let holds: Vec<(String, u64, u64)> = labels
        .iter()
        .filter(|l| l.phase == Phase::Grasp)
        .map(|l| (l.master.clone(), l.begin_frame, l.end_frame))
        .collect();
    let held_in = |name: &str, frame: u64| {
        holds
            .iter()
            .any(|(held, begin, end)| held == name && (*begin..=*end).contains(&frame))
    };
    let raw_tracks: Vec<TrackedObject> = involved
        .par_iter()
        .map(|&i| {
            let model = ObjectModel::from_description(candidates[i]).map_err(geometry(0))?;
            let mut tracker = ObjectTracker::new(model, params.tracker).map_err(geometry(0))?;
            tracker.set_free_body(candidates[i].joint == "free");
            let mut track = Vec::with_capacity(clouds[i].len());
            for (frame, points) in &clouds[i] {
                if let Some(pose) = camera_poses.get(frame) {
                    // The world's up direction (+z) in the camera frame.
                    tracker.set_up_in_camera(&(pose.rotation.inverse() * Vector3::z()));
                }
                tracker.set_holder(
                    gripper_track
                        .get(frame)
                        .filter(|_| held_in(&candidates[i].name, *frame))
                        .map(|g| &g.pose),
                );
                if let Some(e) = tracker.track(points).map_err(geometry(*frame))? {
                    track.push((*frame, e));
                }
            }
            tracker.resolve_near_turns(&clouds[i], &scenes, &mut track);
            // A part on a slide joint never turns, and a fixed one never moves (a static camera
            // without poses).
            let world_from_camera = |frame| {
                camera_poses
                    .get(&frame)
                    .copied()
                    .unwrap_or_else(Isometry3::identity)
            };
            match candidates[i].joint.as_str() {
                "fixed" => {
                    tracker.hold_pose(&clouds[i], &hand_clouds, &mut track, world_from_camera);
                }
                "slide" => {
                    tracker.hold_orientation(
                        &clouds[i],
                        &hand_clouds,
                        &mut track,
                        world_from_camera,
                    );
                }
                _ => {}
            }
            Ok(TrackedObject {
                candidate: i,
                tracker,
                track,
            })
        })
        .collect::<Result<_, GroundingError>>()?;
    complete_contact_begins(
        &mut labels,
        &candidates,
        &clouds,
        &raw_tracks,
        params.video.epsilon_m,
        held_in,
    );
    let interaction_estimation = object_points + t.elapsed().as_secs_f64();

    // Smoothing of each ξ_O (factor graph with a motion prior), then the poses of the frames
    // that were tracked or skipped by the stride; frames where the object was lost stay out.
    let t = Instant::now();
    let frame_period_s = 1.0 / metadata.fps.filter(|f| *f > 0.0).unwrap_or(30.0);
    let mut object_tracks: BTreeMap<String, BTreeMap<u64, TimedPose>> = BTreeMap::new();
    for TrackedObject {
        candidate: i,
        track,
        ..
    } in &raw_tracks
    {
        let attempted: std::collections::BTreeSet<u64> =
            clouds[*i].iter().map(|(f, _)| *f).collect();
        let found: std::collections::BTreeSet<u64> = track.iter().map(|(f, _)| *f).collect();
        let poses: Vec<(u64, Isometry3<f64>)> = match &params.smoothing {
            Some(smoothing) => {
                let measurements: Vec<PoseMeasurement> = track
                    .iter()
                    .map(|(frame, e)| PoseMeasurement {
                        frame: *frame,
                        camera_from_object: e.camera_from_object,
                        fitness: e.fitness.clamp(1e-3, 1.0),
                    })
                    .collect();
                smooth_track(&measurements, frame_period_s, smoothing)
                    .map_err(|source| GroundingError::Smoothing {
                        path: path.to_owned(),
                        object: candidates[*i].name.clone(),
                        source,
                    })?
                    .poses
            }
            None => track
                .iter()
                .map(|(f, e)| (*f, e.camera_from_object))
                .collect(),
        };
        let out = object_tracks
            .entry(candidates[*i].name.clone())
            .or_default();
        for (frame, pose) in poses {
            if (found.contains(&frame) || !attempted.contains(&frame))
                && let Some(&t_s) = frame_times.get(&frame)
            {
                out.insert(frame, TimedPose { t_s, pose });
            }
        }
    }
    let pose_smoothing = t.elapsed().as_secs_f64();

    let slice =
        |track: Option<&BTreeMap<u64, TimedPose>>, begin: u64, end: u64| -> Vec<TimedPose> {
            track
                .map(|t| t.range(begin..=end).map(|(_, p)| p.clone()).collect())
                .unwrap_or_default()
        };
    let segments = labels
        .iter()
        .enumerate()
        .map(|(i, l)| Segment {
            index: i as u32,
            text: l.text.clone(),
            phase: l.phase,
            master: l.master.clone(),
            slave: l.slave.clone(),
            begin_frame: l.begin_frame as u32,
            end_frame: l.end_frame as u32,
            gripper_in_camera: slice(Some(&gripper_track), l.begin_frame, l.end_frame),
            master_in_camera: slice(object_tracks.get(&l.master), l.begin_frame, l.end_frame),
            slave_in_camera: slice(object_tracks.get(&l.slave), l.begin_frame, l.end_frame),
            gathered: l.gathered.clone(),
        })
        .collect();
    let to_track = |name: &str, track: &BTreeMap<u64, TimedPose>| EntityTrack {
        name: name.to_owned(),
        frames: track.keys().map(|&f| f as u32).collect(),
        poses_in_camera: track.values().cloned().collect(),
    };
    let mut tracks = vec![to_track(&hand, &gripper_track)];
    tracks.extend(object_tracks.iter().map(|(n, t)| to_track(n, t)));
    let demo = GroundedDemo {
        schema_version: SCHEMA_VERSION,
        source: file_hash(path)?,
        task_text,
        objects: recognition.objects,
        fps: metadata.fps.unwrap_or(0.0),
        frames,
        world_from_camera,
        segments,
        tracks,
    };
    demo.validate().map_err(|source| GroundingError::Invalid {
        path: path.to_owned(),
        source,
    })?;
    let timings = GroundingTimings {
        task_recognition,
        frame_reading,
        video_parsing,
        subtask_recognition,
        interaction_estimation,
        pose_smoothing,
        total: started.elapsed().as_secs_f64(),
    };
    Ok((demo, timings))
}
