//! The grounding pipeline of one demo (paper: "Human-object Interaction Grounding"): task
//! recognition → video parsing → subtask recognition → interaction estimation, into a
//! [`GroundedDemo`]. With the offline reasoner, T_t comes from the user or the recording's
//! metadata and T_o's relations from geometry.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::Instant;

use fmimic_shared::geometry::GeometryError;
use fmimic_shared::model::{ContentHash, EntityTrack, GroundedDemo, Segment, TimedPose};
use fmimic_shared::reasoner::Reasoner;
use fmimic_shared::validate::{SCHEMA_VERSION, Validate, ValidationError};
use nalgebra::Isometry3;
use thiserror::Error;

use super::interaction_estimation::{HandPoseError, gripper_in_camera};
use super::object_model::ObjectModel;
use super::object_pose_tracking::{ObjectTracker, TrackerParams};
use super::subtask_recognition::recognize_subtasks;
use super::task_recognition::recognize_task;
use super::video_parsing::{VideoParsingError, VideoParsingParams, parse_video};
use crate::ingest::{ChannelMap, DemoMetadata, FrameReader, IngestError, read_demo_metadata};

#[derive(Debug, Clone, Default)]
pub struct GroundingParams {
    pub video: VideoParsingParams,
    pub tracker: TrackerParams,
}

/// Wall time of each step, seconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct GroundingTimings {
    pub task_recognition: f64,
    pub video_parsing: f64,
    pub subtask_recognition: f64,
    pub interaction_estimation: f64,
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

/// Reads and parses a recording's `fmimic` metadata record.
pub fn demo_metadata(path: &Path) -> Result<DemoMetadata, GroundingError> {
    Ok(read_demo_metadata(path)?)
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
    )?;
    let task_text = Some(recognition.task_text);
    let task_recognition = t.elapsed().as_secs_f64();

    // Video parsing: contact markers t_b / t_e and segments (paper eq. for t_b, t_e).
    let t = Instant::now();
    let intervals = parse_video(path, params.video.clone())?;
    let video_parsing = t.elapsed().as_secs_f64();

    // Subtask recognition: phase, master, slave, text per segment.
    let t = Instant::now();
    let labels = recognize_subtasks(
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

    // Interaction estimation: ξ_G for every frame, ξ_O for the objects the segments involve.
    let t = Instant::now();
    let mut trackers: BTreeMap<String, (u16, ObjectTracker)> = BTreeMap::new();
    for label in &labels {
        for name in [&label.master, &label.slave] {
            if trackers.contains_key(name) || *name == hand {
                continue;
            }
            let Some(object) = metadata.objects.iter().find(|o| &o.name == name) else {
                continue;
            };
            let model = ObjectModel::from_description(object).map_err(|source| {
                GroundingError::Geometry {
                    path: path.to_owned(),
                    frame: 0,
                    source,
                }
            })?;
            let tracker = ObjectTracker::new(model, params.tracker).map_err(|source| {
                GroundingError::Geometry {
                    path: path.to_owned(),
                    frame: 0,
                    source,
                }
            })?;
            trackers.insert(name.clone(), (object.mask_id, tracker));
        }
    }
    let mut gripper_track: BTreeMap<u64, TimedPose> = BTreeMap::new();
    let mut object_tracks: BTreeMap<String, BTreeMap<u64, TimedPose>> = BTreeMap::new();
    let mut world_from_camera: Option<Isometry3<f64>> = None;
    let mut frames = 0u64;
    for frame in FrameReader::open(path, ChannelMap::default(), false)? {
        let frame = frame?;
        frames += 1;
        let t_s = frame.log_time_ns as f64 * 1e-9;
        if frame.index == 0 {
            world_from_camera = frame.world_from_camera;
        }
        let gripper = gripper_in_camera(&frame).map_err(|source| GroundingError::HandPose {
            path: path.to_owned(),
            frame: frame.index,
            source,
        })?;
        if let Some((pose, _)) = gripper {
            gripper_track.insert(frame.index, TimedPose { t_s, pose });
        }
        if trackers.is_empty() {
            continue;
        }
        for (name, (mask_id, tracker)) in &mut trackers {
            let geometry = |source| GroundingError::Geometry {
                path: path.to_owned(),
                frame: frame.index,
                source,
            };
            let Some(points) = frame.points_of(*mask_id) else {
                return Err(metadata_error(format!(
                    "frame {} has no instance mask",
                    frame.index
                )));
            };
            let points = points.map_err(geometry)?;
            if let Some(estimate) = tracker.track(&points).map_err(geometry)? {
                object_tracks.entry(name.clone()).or_default().insert(
                    frame.index,
                    TimedPose {
                        t_s,
                        pose: estimate.camera_from_object,
                    },
                );
            }
        }
    }
    let interaction_estimation = t.elapsed().as_secs_f64();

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
        video_parsing,
        subtask_recognition,
        interaction_estimation,
        total: started.elapsed().as_secs_f64(),
    };
    Ok((demo, timings))
}
