//! Task recognition (paper: "Task recognition"): keyframes 𝒦 sampled every 3 s (at least 5),
//! detections on the first keyframe (labels from the instance masks, 3-D bounds from the
//! back-projected depth, in the world frame when the camera pose is known), and one reasoner
//! call for T_t and T_o.

use std::path::Path;

use fmimic_shared::reasoner::{Detection, Reasoner, TaskRecognition, TaskRecognitionRequest};

use super::ground::GroundingError;
use crate::ingest::{ChannelMap, DemoMetadata, FrameReader};

/// Keyframe spacing (paper: 3 s) and the fewest keyframes (paper: 5).
pub const KEYFRAME_INTERVAL_S: f64 = 3.0;
pub const MIN_KEYFRAMES: usize = 5;
/// Fewer observed points than this: no detection.
const MIN_DETECTION_POINTS: usize = 20;

/// Keyframe indices of a demo of `frames` frames at `fps`: every 3 s, or 5 spread uniformly
/// when that gives fewer than 5.
pub fn keyframes(frames: u64, fps: f64) -> Vec<u64> {
    if frames == 0 {
        return Vec::new();
    }
    let step = (KEYFRAME_INTERVAL_S * fps).round().max(1.0) as u64;
    let every: Vec<u64> = (0..frames).step_by(step as usize).collect();
    if every.len() >= MIN_KEYFRAMES || frames < MIN_KEYFRAMES as u64 {
        return if every.len() >= MIN_KEYFRAMES {
            every
        } else {
            (0..frames).collect()
        };
    }
    let last = (frames - 1) as f64;
    (0..MIN_KEYFRAMES)
        .map(|i| (last * i as f64 / (MIN_KEYFRAMES - 1) as f64).round() as u64)
        .collect()
}

/// Detections on the first frame and the reasoner's T_t, T_o.
pub fn recognize_task(
    path: &Path,
    metadata: &DemoMetadata,
    frames: u64,
    ignored: &[String],
    task_hint: Option<&str>,
    reasoner: &dyn Reasoner,
    channels: &ChannelMap,
) -> Result<TaskRecognition, GroundingError> {
    let bad = |reason: String| GroundingError::Metadata {
        path: path.to_owned(),
        reason,
    };
    let first = FrameReader::open(path, channels.clone(), false)?
        .without_color()
        .next()
        .ok_or_else(|| bad("no frames".into()))??;
    let mut detections = Vec::new();
    for (&mask_id, label) in &metadata.mask_labels {
        if ignored.contains(label) {
            continue;
        }
        let Some(points) = first.points_of(mask_id) else {
            return Err(bad("the first frame has no instance mask".into()));
        };
        let points = points.map_err(|source| GroundingError::Geometry {
            path: path.to_owned(),
            frame: 0,
            source,
        })?;
        if points.len() < MIN_DETECTION_POINTS {
            continue;
        }
        let (mut min, mut max) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in &points {
            let p = first.world_from_camera.map_or(*p, |w| w * p);
            for k in 0..3 {
                min[k] = min[k].min(p[k]);
                max[k] = max[k].max(p[k]);
            }
        }
        detections.push(Detection {
            label: label.clone(),
            min,
            max,
            points: points.len(),
        });
    }
    let request = TaskRecognitionRequest {
        keyframes: keyframes(frames, metadata.fps.unwrap_or(30.0)),
        detections,
        world_frame: first.world_from_camera.is_some(),
        task_hint: task_hint.map(str::to_owned),
    };
    reasoner
        .recognize_task(&request)
        .map_err(|source| GroundingError::Reasoner {
            path: path.to_owned(),
            source,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keyframes_every_three_seconds_at_least_five() {
        assert_eq!(
            keyframes(30 * 20, 30.0),
            vec![0, 90, 180, 270, 360, 450, 540]
        );
        assert_eq!(keyframes(270, 30.0), vec![0, 67, 135, 202, 269]);
        assert_eq!(keyframes(3, 30.0), vec![0, 1, 2]);
        assert!(keyframes(0, 30.0).is_empty());
    }
}
