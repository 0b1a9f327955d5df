//! Object pose tracking scored against a recording's ground truth: every movable object is
//! located on the first frame by global registration against its model, then tracked frame to
//! frame by ICP (the object pose tracks ξ_O of interaction estimation), and each estimate is
//! compared with `/gt/objects`.

use std::path::Path;

use anyhow::{Context, Result, bail};
use fmimic_cloud::grounding::{ObjectModel, ObjectTracker, TrackerParams, pose_error};
use fmimic_cloud::ingest::{ChannelMap, FrameReader, read_demo_metadata};
use serde::Serialize;

/// Tracking quality of one object over one demo.
#[derive(Debug, Clone, Serialize)]
pub struct ObjectReport {
    pub task: String,
    pub object: String,
    pub frames: usize,
    /// Frames with enough visible points to track (not occluded, not out of view).
    pub frames_visible: usize,
    pub frames_tracked: usize,
    pub first_frame_add_s_mm: f64,
    pub translation_mm_median: f64,
    pub translation_mm_p95: f64,
    pub add_s_mm_median: f64,
    pub add_s_mm_p95: f64,
}

fn percentile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = (q * (v.len() - 1) as f64).round() as usize;
    v[rank.min(v.len() - 1)]
}

/// Tracks every movable object of a recording and scores it against the ground truth.
pub fn track_objects(path: &Path, task: &str) -> Result<(usize, Vec<ObjectReport>)> {
    let metadata = read_demo_metadata(path)?;
    struct Track {
        mask_id: u16,
        tracker: ObjectTracker,
        visible: usize,
        translation_mm: Vec<f64>,
        add_s_mm: Vec<f64>,
        first_add_s_mm: f64,
    }
    let mut tracks = Vec::new();
    for object in metadata.objects.iter().filter(|o| o.joint == "free") {
        let model = ObjectModel::from_description(object)
            .with_context(|| format!("model of {}", object.name))?;
        tracks.push(Track {
            mask_id: object.mask_id,
            tracker: ObjectTracker::new(model, TrackerParams::default())?,
            visible: 0,
            translation_mm: Vec::new(),
            add_s_mm: Vec::new(),
            first_add_s_mm: f64::NAN,
        });
    }
    let mut frames = 0;
    for frame in FrameReader::open(path, ChannelMap::default(), true)? {
        let frame = frame?;
        frames += 1;
        if frame.mask.is_none() {
            bail!(
                "{}: frame {} has no instance mask",
                path.display(),
                frame.index
            );
        }
        for t in &mut tracks {
            let points = frame
                .points_of(t.mask_id)
                .unwrap_or_else(|| Ok(Vec::new()))?;
            if points.len() >= TrackerParams::default().min_points {
                t.visible += 1;
            }
            let first = t.tracker.last().is_none();
            let Some(estimate) = t.tracker.track(&points)? else {
                continue;
            };
            let name = &t.tracker.model().name;
            let Some(truth) = frame.gt_camera_from_object.get(name) else {
                continue;
            };
            let err = pose_error(t.tracker.model(), &estimate.camera_from_object, truth)?;
            if first {
                t.first_add_s_mm = err.add_s_m * 1e3;
            }
            t.translation_mm.push(err.translation_m * 1e3);
            t.add_s_mm.push(err.add_s_m * 1e3);
        }
    }
    let reports = tracks
        .into_iter()
        .map(|t| ObjectReport {
            task: task.to_owned(),
            object: t.tracker.model().name.clone(),
            frames,
            frames_visible: t.visible,
            frames_tracked: t.translation_mm.len(),
            first_frame_add_s_mm: t.first_add_s_mm,
            translation_mm_median: percentile(&t.translation_mm, 0.5),
            translation_mm_p95: percentile(&t.translation_mm, 0.95),
            add_s_mm_median: percentile(&t.add_s_mm, 0.5),
            add_s_mm_p95: percentile(&t.add_s_mm, 0.95),
        })
        .collect();
    Ok((frames, reports))
}
