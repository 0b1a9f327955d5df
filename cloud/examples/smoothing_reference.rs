//! Exports the raw ICP object tracks of sim demos, and our smoothing of them, for the GTSAM
//! comparison (`infra/bench/reference_smoothing.py`).
//!
//! `cargo run --release -p fmimic-cloud --example smoothing_reference -- [--max-iterations N]
//! [--objects a,b] OUT.json DEMO.mcap…`: `--max-iterations` overrides the smoother's cap (both
//! solvers get the same one through the JSON's `params`), `--objects` keeps the named objects.

use std::time::Instant;

use fmimic_cloud::grounding::object_pose_tracking::track_sequence;
use fmimic_cloud::grounding::{
    ObjectModel, ObjectTracker, PoseMeasurement, SmoothingParams, TrackerParams, smooth_track,
};
use fmimic_cloud::ingest::{ChannelMap, FrameReader, read_demo_metadata};
use nalgebra::Isometry3;
use serde_json::{Value, json};

fn pose_json(frame: u64, p: &Isometry3<f64>) -> Value {
    let q = p.rotation.quaternion();
    json!({"frame": frame, "q": [q.w, q.i, q.j, q.k], "t": p.translation.vector.as_slice()})
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let usage =
        "usage: smoothing_reference [--max-iterations N] [--objects a,b] OUT.json DEMO.mcap…";
    let mut params = SmoothingParams::default();
    let mut only: Option<Vec<String>> = None;
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    while let Some(flag) = args.first().filter(|a| a.starts_with("--")).cloned() {
        let value = args.get(1).cloned().ok_or(usage)?;
        match flag.as_str() {
            "--max-iterations" => params.max_iterations = value.parse()?,
            "--objects" => only = Some(value.split(',').map(str::to_owned).collect()),
            _ => return Err(format!("unknown option {flag}; {usage}").into()),
        }
        args.drain(..2);
    }
    let [out, demos @ ..] = args.as_slice() else {
        return Err(usage.into());
    };
    let mut chains = Vec::new();
    for demo in demos {
        let path = std::path::Path::new(demo);
        let metadata = read_demo_metadata(path)?;
        let period = 1.0 / metadata.fps.unwrap_or(30.0);
        let kept = |name: &str| only.as_ref().is_none_or(|o| o.iter().any(|n| n == name));
        for object in metadata
            .objects
            .iter()
            .filter(|o| o.joint == "free" && kept(&o.name))
        {
            let model = ObjectModel::from_description(object)?;
            let mut tracker = ObjectTracker::new(model, TrackerParams::default())?;
            let mut clouds = Vec::new();
            for frame in FrameReader::open(path, ChannelMap::default(), false)? {
                let frame = frame?;
                if let Some(points) = frame.points_of(object.mask_id) {
                    clouds.push((frame.index, points?));
                }
            }
            let raw =
                track_sequence(&mut tracker, &clouds).map_err(|(f, e)| format!("{f}: {e}"))?;
            let measurements: Vec<PoseMeasurement> = raw
                .iter()
                .map(|(frame, e)| PoseMeasurement {
                    frame: *frame,
                    camera_from_object: e.camera_from_object,
                    fitness: e.fitness.clamp(1e-3, 1.0),
                })
                .collect();
            // Median of 5 solves of the whole track.
            let mut times = Vec::new();
            let mut smoothed = None;
            for _ in 0..5 {
                let t = Instant::now();
                smoothed = Some(smooth_track(&measurements, period, &params)?);
                times.push(t.elapsed().as_secs_f64() * 1e3);
            }
            times.sort_by(f64::total_cmp);
            let Some(smoothed) = smoothed else { continue };
            for chain in &smoothed.chains {
                let inside = |f: u64| (chain.first_frame..=chain.last_frame).contains(&f);
                chains.push(json!({
                    "demo": path.file_name().map(|n| n.to_string_lossy().into_owned()),
                    "object": object.name,
                    "frame_period_s": period,
                    "first_frame": chain.first_frame,
                    "last_frame": chain.last_frame,
                    "iterations": chain.iterations,
                    "final_cost": chain.final_cost,
                    "track_solve_ms_median": times[times.len() / 2],
                    "track_frames": smoothed.poses.len(),
                    "measurements": measurements.iter().filter(|m| inside(m.frame)).map(|m| {
                        let mut v = pose_json(m.frame, &m.camera_from_object);
                        v["fitness"] = json!(m.fitness);
                        v
                    }).collect::<Vec<_>>(),
                    "smoothed": smoothed.poses.iter().filter(|(f, _)| inside(*f))
                        .map(|(f, p)| pose_json(*f, p)).collect::<Vec<_>>(),
                }));
            }
        }
    }
    let doc = json!({"params": params, "chains": chains});
    std::fs::write(out, serde_json::to_string(&doc)?)?;
    eprintln!(
        "{} chains → {out}",
        doc["chains"].as_array().map_or(0, Vec::len)
    );
    Ok(())
}
