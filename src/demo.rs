//! `fmimic demo`: the main job, on embedded defaults. It runs the parts of the pipeline that
//! exist end to end, on real data it makes itself, and reports what it measured:
//!
//! 1. the sim's scripted demonstrator records RGB-D demos (MCAP) of a few tasks;
//! 2. the cloud ingests each recording (streaming: metadata, calibration, depth, masks);
//! 3. every movable object is located on the first frame by global registration against its
//!    model, then tracked frame to frame by ICP (the object pose tracks ξ_O of interaction
//!    estimation);
//! 4. the tracks are scored against the recording's ground truth (`/gt/objects`).
//!
//! Skill learning, the bank and execution on robots are not part of this build yet; the demo
//! says so instead of pretending.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use fmimic_cloud::grounding::{ObjectModel, ObjectTracker, TrackerParams, pose_error};
use fmimic_cloud::ingest::{ChannelMap, FrameReader, read_demo_metadata};
use serde::Serialize;

/// Tasks the demo records by default: grasping, stacking, placing, lifting a lid, pouring.
pub const DEFAULT_TASKS: &[&str] = &[
    "pick_up_cup",
    "stack_block",
    "put_fruit_on_plate",
    "take_lid_off_saucepan",
    "pour_cup_to_cup",
];

#[derive(Debug, Clone)]
pub struct DemoOptions {
    pub tasks: Vec<String>,
    pub seed: u64,
    pub width: u32,
    pub height: u32,
    pub fps: f64,
}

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

#[derive(Debug, Clone, Serialize)]
pub struct TaskReport {
    pub task: String,
    pub demo: PathBuf,
    pub demonstrator_success: bool,
    pub frames: usize,
    pub record_s: f64,
    pub track_s: f64,
    pub objects: Vec<ObjectReport>,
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

/// Runs the demo; progress goes to stderr, the table (or JSON) to stdout.
pub fn run(data_dir: &Path, options: &DemoOptions, json: bool) -> Result<Vec<TaskReport>> {
    let demos = data_dir.join("demos");
    std::fs::create_dir_all(&demos).with_context(|| format!("creating {}", demos.display()))?;
    eprintln!(
        "fmimic demo: {} tasks, data in {}",
        options.tasks.len(),
        data_dir.display()
    );
    let mut reports = Vec::new();
    for (i, task) in options.tasks.iter().enumerate() {
        let path = demos.join(format!("{task}-seen-{}.mcap", options.seed));
        eprint!(
            "[{}/{}] {task}: recording a demo ({}x{} @ {} Hz) … ",
            i + 1,
            options.tasks.len(),
            options.width,
            options.height,
            options.fps
        );
        let t0 = Instant::now();
        let request = crate::sim::RecordRequest {
            task,
            variant: "seen",
            seed: options.seed,
            width: options.width,
            height: options.height,
            fps: options.fps,
            extra: &[],
        };
        let success = crate::sim::record(&request, &path)?;
        let record_s = t0.elapsed().as_secs_f64();
        eprint!("{record_s:.1} s; tracking objects … ");
        let t1 = Instant::now();
        let (frames, objects) = track_objects(&path, task)?;
        let track_s = t1.elapsed().as_secs_f64();
        eprintln!("{track_s:.1} s");
        reports.push(TaskReport {
            task: task.clone(),
            demo: path,
            demonstrator_success: success,
            frames,
            record_s,
            track_s,
            objects,
        });
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&reports)?);
        return Ok(reports);
    }
    println!();
    println!(
        "Object pose tracks against ground truth (first frame: global registration; then ICP)"
    );
    println!(
        "{:<22} {:<10} {:>7} {:>11} {:>12} {:>12} {:>10} {:>9}",
        "task", "object", "tracked", "init ADD-S", "ADD-S med", "ADD-S p95", "t med", "t p95"
    );
    let mut unseen = Vec::new();
    for r in &reports {
        for o in &r.objects {
            if o.frames_tracked == 0 {
                unseen.push(format!("{}/{}", o.task, o.object));
                continue;
            }
            println!(
                "{:<22} {:<10} {:>3}/{:<3} {:>8.1} mm {:>9.1} mm {:>9.1} mm {:>7.1} mm {:>6.1} mm",
                o.task,
                o.object,
                o.frames_tracked,
                o.frames_visible,
                o.first_frame_add_s_mm,
                o.add_s_mm_median,
                o.add_s_mm_p95,
                o.translation_mm_median,
                o.translation_mm_p95
            );
        }
    }
    if !unseen.is_empty() {
        println!(
            "never located (too few visible points at this resolution): {}",
            unseen.join(", ")
        );
    }
    println!();
    println!(
        "{:<22} {:>12} {:>8} {:>10} {:>10}",
        "task", "demonstrator", "frames", "record s", "track s"
    );
    for r in &reports {
        let outcome = if r.demonstrator_success {
            "success"
        } else {
            "failure"
        };
        println!(
            "{:<22} {:>12} {:>8} {:>10.1} {:>10.1}",
            r.task, outcome, r.frames, r.record_s, r.track_s
        );
    }
    println!();
    println!("Not in this build yet: skill learning, the knowledge bank, fleet execution.");
    Ok(reports)
}
