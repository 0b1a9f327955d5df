//! Grounding under perturbed sensing (issue 4's robustness target): a sim demo recorded with
//! 5 mm Gaussian depth noise and the objects half occluded in 20 % of the frames
//! (`fmimic sim record --depth-noise-mm 5 --occlude 0.2`) is still grounded with the right
//! segments, and its object tracks stay within 15 mm at the 95th percentile.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use fmimic_cloud::grounding::{
    GroundingEvaluation, GroundingParams, demo_metadata, demonstrator_entity, evaluate, ground,
};
use fmimic_cloud::ingest::ChannelMap;
use fmimic_cloud::reasoner::OfflineReasoner;

fn record_perturbed(task: &str, variant: &str, seed: u64) -> std::path::PathBuf {
    let path = std::env::temp_dir().join(format!(
        "fmimic-robust-{}-{task}-{variant}-{seed}.mcap",
        std::process::id()
    ));
    let request = fmimic::sim::RecordRequest {
        task,
        variant,
        seed,
        width: 320,
        height: 240,
        fps: 10.0,
        extra: &["--depth-noise-mm", "5", "--occlude", "0.2"],
    };
    assert!(
        fmimic::sim::record(&request, &path).unwrap(),
        "{task}: demonstrator failed"
    );
    path
}

fn occluded_frames(path: &std::path::Path) -> usize {
    let metadata = fmimic_cloud::ingest::read_metadata(path, "fmimic")
        .unwrap()
        .unwrap();
    let p: serde_json::Value = serde_json::from_str(&metadata["perturbation"]).unwrap();
    p["occluded_frames"].as_array().unwrap().len()
}

/// Grounds the noisy recording of `task` `variant` (seed 0) and evaluates it against its
/// ground truth, with the segment labels checked; also the recording's frame count and how
/// many of its frames were occluded.
fn noisy_evaluation(task: &str, variant: &str) -> (GroundingEvaluation, usize, usize) {
    let path = record_perturbed(task, variant, 0);
    let params = GroundingParams::default();
    let (demo, timings) = ground(&path, None, &params, &OfflineReasoner::default()).unwrap();
    let metadata = demo_metadata(&path).unwrap();
    let frames = metadata.frames.unwrap() as usize;
    let occluded = occluded_frames(&path);
    let hand = demonstrator_entity(&metadata, &params.video).unwrap();
    let e = evaluate(&path, &demo, timings, &hand, &ChannelMap::default()).unwrap();
    std::fs::remove_file(&path).ok();
    assert!(
        e.segments.labels_correct,
        "{task} {variant}: {:?}",
        e.segments
    );
    (e, frames, occluded)
}

#[test]
fn noisy_half_occluded_demos_are_tracked_within_15_mm_p95() {
    // Measured with `fmimic ground --eval` on this recording: 19 of 82 frames occluded, labels
    // right, boundary error 1 frame, object translation 1.9 / 11.7 mm (median / p95).
    let task = "stack_block";
    let (e, frames, occluded) = noisy_evaluation(task, "seen");
    assert!(
        occluded * 10 >= frames && occluded * 10 <= frames * 4,
        "{task}: {occluded} of {frames} frames occluded"
    );
    let t = e.tracking.translation_mm;
    assert!(t.count > 20, "{task}: {t:?}");
    assert!(t.p95 <= 15.0, "{task}: translation {t:?}");
}

#[test]
fn a_noisy_button_cap_on_its_slide_joint_keeps_its_orientation() {
    // Measured with `fmimic ground --eval` on this recording: 8 of 26 frames occluded, labels
    // right, the cap 1.9 / 4.0 mm and 2.9° at the 95th percentile. Before the slide joint's
    // held orientation (`ObjectTracker::hold_orientation`) the cap was re-detected lying on its
    // side as the fingers left it: 23.4 mm and 88.9°.
    let task = "press_button";
    let cap = noisy_evaluation(task, "seen").0.objects["button"].clone();
    assert!(cap.translation_mm.count >= 10, "{task}: {cap:?}");
    assert!(cap.translation_mm.p95 <= 15.0, "{task}: {cap:?}");
    assert!(cap.rotation_deg.p95 <= 10.0, "{task}: {cap:?}");
}

#[test]
fn a_noisy_pressed_cap_is_kept_out_of_the_fingers() {
    // Measured with `fmimic ground --eval` on this recording: the cap 2.4 mm at the 95th
    // percentile. The fingers hide the pressed cap's top and the base most of its sides; the
    // strip left fits the cap at rest as well, and two frames were tracked there, 14–15 mm
    // up the slide (15.5 mm), until a pose that would hold the fingertips was ruled out
    // (`ObjectTracker::hold_orientation`).
    let cap = noisy_evaluation("press_button", "unseen").0.objects["button"].clone();
    assert!(cap.translation_mm.count >= 8, "{cap:?}");
    assert!(cap.translation_mm.p95 <= 15.0, "{cap:?}");
}

#[test]
fn a_noisy_cup_poured_into_is_not_re_detected_upside_down() {
    // Measured with `fmimic ground --eval` on this recording: the target cup 2.7 / 4.4 mm
    // (median / p95). While the pouring cup hides most of it, its view fits a cup upside down
    // 4–7 cm off; before a free body nothing holds kept its tilt through re-detections, 8 of
    // its frames were tracked so (52.6 mm at p95).
    let cup = noisy_evaluation("pour_cup_to_cup", "seen").0.objects["target_cup"].clone();
    assert!(cup.translation_mm.count >= 30, "{cup:?}");
    assert!(cup.translation_mm.p95 <= 15.0, "{cup:?}");
}
