//! Speed and accuracy of grounding one demo, the current pipeline against the unsampled one
//! (`TrackerParams::unsampled`, every pixel back-projected) in the same run, and the tracking
//! loop's clouds exported for the Open3D reference (`infra/bench/reference_tracking.py`).
//!
//! `cargo run --release -p fmimic-cloud --example grounding_speed -- DEMO.mcap [RUNS] [OUT_DIR]`

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

use fmimic_cloud::grounding::{
    GroundingParams, ObjectModel, ObjectSymmetry, ObjectTracker, TrackerParams,
    demonstrator_entity, evaluate, ground,
};
use fmimic_cloud::ingest::{ChannelMap, FrameReader, read_demo_metadata};
use fmimic_cloud::reasoner::OfflineReasoner;
use fmimic_shared::geometry::{BackProjectionOptions, InstanceMask, back_project_depth};
use nalgebra::{Isometry3, Point3};
use serde_json::{Value, json};

/// (frame index, observed points in camera, true camera_from_object).
type ObservedFrame = (u64, Vec<Point3<f64>>, Option<Isometry3<f64>>);

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn pose_json(p: &Isometry3<f64>) -> Value {
    let q = p.rotation.quaternion();
    json!({"q": [q.w, q.i, q.j, q.k], "t": p.translation.vector.as_slice()})
}

fn configurations() -> Vec<(&'static str, GroundingParams)> {
    let mut unsampled = GroundingParams::default();
    unsampled.tracker = TrackerParams::unsampled();
    unsampled.video.sampling_width_px = usize::MAX;
    vec![
        ("unsampled", unsampled),
        ("current", GroundingParams::default()),
    ]
}

/// The tracking loop alone on the involved objects' clouds: timing, stats and errors modulo
/// symmetry; the clouds, models and poses go to `out` for the Open3D reference.
fn tracking_loop(
    path: &Path,
    objects: &[String],
    out: Option<&Path>,
) -> Result<Value, Box<dyn std::error::Error>> {
    let metadata = read_demo_metadata(path)?;
    let params = GroundingParams::default();
    let mut report = serde_json::Map::new();
    for name in objects {
        let Some(object) = metadata.objects.iter().find(|o| &o.name == name) else {
            continue;
        };
        let model = ObjectModel::from_description(object)?;
        let symmetry = ObjectSymmetry::of(&model)?;
        let mut clouds: Vec<ObservedFrame> = Vec::new();
        for frame in FrameReader::open(path, ChannelMap::default(), true)?.without_color() {
            let frame = frame?;
            let Some(labels) = frame.mask.as_deref() else {
                continue;
            };
            let options = BackProjectionOptions {
                stride: params.video.pixel_stride(frame.intrinsics.width),
                mask: Some(InstanceMask {
                    labels,
                    label: object.mask_id,
                }),
            };
            let points = back_project_depth(&frame.intrinsics, frame.depth.as_image(), &options)?
                .points_in_camera;
            let step = points.len().div_ceil(params.tracker.max_icp_points).max(1);
            let points: Vec<Point3<f64>> = points.into_iter().step_by(step).collect();
            clouds.push((
                frame.index,
                points,
                frame.gt_camera_from_object.get(name).copied(),
            ));
        }
        let mut by_config = serde_json::Map::new();
        for (label, tracker_params) in [
            ("unsampled", TrackerParams::unsampled()),
            ("current", TrackerParams::default()),
        ] {
            let mut tracker = ObjectTracker::new(model.clone(), tracker_params)?;
            let (mut translation_mm, mut rotation_deg) = (Vec::new(), Vec::new());
            let mut first_pose = None;
            let t = Instant::now();
            for (frame, points, truth) in &clouds {
                if let Some(e) = tracker.track(points)? {
                    first_pose.get_or_insert((*frame, e.camera_from_object));
                    if let Some(g) = truth {
                        let s = symmetry.pose_error(&e.camera_from_object, g);
                        translation_mm.push(s.translation_m * 1e3);
                        rotation_deg.push(s.rotation_rad.to_degrees());
                    }
                }
            }
            let seconds = t.elapsed().as_secs_f64();
            let stats = tracker.stats();
            by_config.insert(
                label.into(),
                json!({
                    "seconds": seconds,
                    "frames": stats.frames,
                    "predicted": stats.predicted,
                    "recovered": stats.recovered,
                    "detections": stats.detections,
                    "translation_mm_median": median(translation_mm.clone()),
                    "translation_mm_p95": percentile(&translation_mm, 0.95),
                    "rotation_deg_median": median(rotation_deg.clone()),
                    "rotation_deg_p95": percentile(&rotation_deg, 0.95),
                }),
            );
            if let (Some(dir), "current", Some((frame0, pose0))) = (out, label, first_pose) {
                export(
                    dir,
                    name,
                    &model,
                    &symmetry,
                    &clouds,
                    frame0,
                    &pose0,
                    &tracker_params,
                )?;
            }
        }
        report.insert(name.clone(), Value::Object(by_config));
    }
    Ok(Value::Object(report))
}

fn percentile(values: &[f64], q: f64) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)]
}

/// `<dir>/<object>.json` (model, symmetry centre and axis, frames with the ground truth, the
/// first pose) and `<dir>/<object>.bin` (the observed points, f64 little-endian xyz).
#[allow(clippy::too_many_arguments)]
fn export(
    dir: &Path,
    name: &str,
    model: &ObjectModel,
    symmetry: &ObjectSymmetry,
    clouds: &[ObservedFrame],
    first_frame: u64,
    first_pose: &Isometry3<f64>,
    params: &TrackerParams,
) -> Result<(), Box<dyn std::error::Error>> {
    std::fs::create_dir_all(dir)?;
    let mut bin = std::io::BufWriter::new(std::fs::File::create(dir.join(format!("{name}.bin")))?);
    let mut frames = Vec::new();
    let mut offset = 0usize;
    for (frame, points, truth) in clouds {
        // The same subsample the tracker's frame-to-frame ICP uses.
        let step = points.len().div_ceil(params.tracking_points.max(1)).max(1);
        let used: Vec<&Point3<f64>> = points.iter().step_by(step).collect();
        for p in &used {
            for v in [p.x, p.y, p.z] {
                bin.write_all(&v.to_le_bytes())?;
            }
        }
        frames.push(json!({
            "frame": frame, "offset": offset, "count": used.len(),
            "truth": truth.as_ref().map(pose_json),
        }));
        offset += used.len();
    }
    bin.flush()?;
    let normals = model.points_in_object.normals.clone().unwrap_or_default();
    let doc = json!({
        "model_points": model.points_in_object.points.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>(),
        "model_normals": normals.iter().map(|n| [n.x, n.y, n.z]).collect::<Vec<_>>(),
        "symmetry": {
            "center": symmetry.center_in_object.coords.as_slice(),
            "axis": symmetry.axis_in_object.map(|a| a.into_inner().as_slice().to_vec()),
            "spherical": symmetry.spherical,
            "discrete": symmetry.discrete.iter().map(|q| [q.w, q.i, q.j, q.k]).collect::<Vec<_>>(),
        },
        "min_points": params.min_points,
        "tracking_distance_m": params.tracking_distance_m,
        "first_frame": first_frame,
        "first_pose": pose_json(first_pose),
        "frames": frames,
    });
    std::fs::write(
        dir.join(format!("{name}.json")),
        serde_json::to_string(&doc)?,
    )?;
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(demo) = args.first() else {
        return Err("usage: grounding_speed DEMO.mcap [RUNS] [OUT_DIR]".into());
    };
    let path = Path::new(demo);
    let runs: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(3);
    let out = args.get(2).map(Path::new);
    let reasoner = OfflineReasoner::default();
    let metadata = read_demo_metadata(path)?;
    let configs = configurations();
    let hand = demonstrator_entity(&metadata, &configs[0].1.video).ok_or("no demonstrator")?;
    let mut timings: BTreeMap<&str, Vec<Value>> = BTreeMap::new();
    let mut accuracy: BTreeMap<&str, Value> = BTreeMap::new();
    let mut involved: Vec<String> = Vec::new();
    // Interleaved, so both configurations see the same load on the shared machine.
    for _ in 0..runs {
        for (label, params) in &configs {
            let (demo, t) = ground(path, None, params, &reasoner)?;
            timings
                .entry(label)
                .or_default()
                .push(serde_json::to_value(t)?);
            let e = evaluate(path, &demo, t, &hand, &params.channels)?;
            accuracy.insert(
                label,
                json!({"tracking": e.tracking, "objects": e.objects, "segments": e.segments}),
            );
            for s in &demo.segments {
                for n in [&s.master, &s.slave] {
                    if n != &hand && !involved.contains(n) {
                        involved.push(n.clone());
                    }
                }
            }
        }
    }
    let mut report = serde_json::Map::new();
    for (label, runs) in &timings {
        let keys: Vec<String> = runs[0]
            .as_object()
            .map(|o| o.keys().cloned().collect())
            .unwrap_or_default();
        let medians: serde_json::Map<String, Value> = keys
            .iter()
            .map(|k| {
                let v: Vec<f64> = runs.iter().filter_map(|r| r[k].as_f64()).collect();
                (k.clone(), json!(median(v)))
            })
            .collect();
        report.insert(
            (*label).into(),
            json!({"timing_s_median": medians, "accuracy": accuracy.get(label)}),
        );
    }
    report.insert("tracking_loop".into(), tracking_loop(path, &involved, out)?);
    println!("{}", serde_json::to_string_pretty(&Value::Object(report))?);
    Ok(())
}
