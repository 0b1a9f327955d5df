//! `ground` on a sim demo: segments with the right phases and roles, tracks over each segment,
//! a record that validates and survives JSON; broken recordings give errors, not panics.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use fmimic_cloud::grounding::{GroundingParams, ground};
use fmimic_cloud::reasoner::OfflineReasoner;
use fmimic_shared::model::{GroundedDemo, Phase};
use fmimic_shared::validate::Validate;

/// A seen-variant demo of `task` at 320×240, recorded by the scripted demonstrator.
fn record(task: &str, seed: u64, fps: f64) -> std::path::PathBuf {
    record_variant(task, "seen", seed, fps)
}

/// A demo of `task`'s `variant` at 320×240, recorded by the scripted demonstrator.
fn record_variant(task: &str, variant: &str, seed: u64, fps: f64) -> std::path::PathBuf {
    let path = std::env::temp_dir().join(format!(
        "fmimic-ground-{}-{task}-{variant}.mcap",
        std::process::id()
    ));
    let request = fmimic::sim::RecordRequest {
        task,
        variant,
        seed,
        width: 320,
        height: 240,
        fps,
        extra: &[],
    };
    assert!(
        fmimic::sim::record(&request, &path).unwrap(),
        "{task}: demonstrator failed"
    );
    path
}

/// Grounds a recording with the default parameters and the offline reasoner.
fn ground_offline(
    path: &std::path::Path,
) -> Result<
    (GroundedDemo, fmimic_cloud::grounding::GroundingTimings),
    fmimic_cloud::grounding::GroundingError,
> {
    ground(
        path,
        None,
        &GroundingParams::default(),
        &OfflineReasoner::default(),
    )
}

/// Scores a grounded demo against its recording's ground truth (`fmimic ground --eval`).
fn evaluated(
    path: &std::path::Path,
    demo: &GroundedDemo,
    timings: fmimic_cloud::grounding::GroundingTimings,
) -> fmimic_cloud::grounding::GroundingEvaluation {
    let metadata = fmimic_cloud::grounding::demo_metadata(path).unwrap();
    let hand =
        fmimic_cloud::grounding::demonstrator_entity(&metadata, &GroundingParams::default().video)
            .unwrap();
    assert_eq!(hand, "gripper");
    fmimic_cloud::grounding::evaluate(
        path,
        demo,
        timings,
        &hand,
        &fmimic_cloud::ingest::ChannelMap::default(),
    )
    .unwrap()
}

#[test]
fn grounds_a_pick_and_place_demo() {
    let path = record("put_fruit_on_plate", 3, 10.0);
    let (demo, timings) = ground_offline(&path).unwrap();
    assert_eq!(
        demo.task_text.as_deref(),
        Some("put the fruit on the plate")
    );
    let roles: Vec<_> = demo
        .segments
        .iter()
        .map(|s| (s.phase, s.master.as_str(), s.slave.as_str()))
        .collect();
    assert_eq!(
        roles,
        [
            (Phase::Grasp, "fruit", "gripper"),
            (Phase::Manipulation, "plate", "fruit")
        ]
    );
    for s in &demo.segments {
        let span = (s.end_frame - s.begin_frame + 1) as usize;
        // A robot demo has the gripper pose in every frame; the fruit is tracked through each
        // segment (a few frames may be occluded by the fingers).
        assert_eq!(s.gripper_in_camera.len(), span, "segment {}", s.index);
        assert!(
            s.master_in_camera.len() as f64 >= 0.8 * span as f64,
            "segment {}",
            s.index
        );
    }
    assert!(
        demo.segments[1].slave_in_camera.len() as f64
            >= 0.8 * (demo.segments[1].end_frame - demo.segments[1].begin_frame + 1) as f64
    );
    assert!(timings.total >= timings.video_parsing + timings.interaction_estimation);
    let json = serde_json::to_string(&demo).unwrap();
    let back: GroundedDemo = serde_json::from_str(&json).unwrap();
    back.validate().unwrap();
    assert_eq!(back.segments.len(), 2);

    // Scored against the recording's ground truth.
    let e = evaluated(&path, &demo, timings);
    assert!(
        e.segments.labels_correct && e.segments.expected_count == 2,
        "{:?}",
        e.segments
    );
    // Begins lead the true contact (fingers within ε = 2 cm before they touch): measured 3–7
    // frames at 10 Hz; ends within a few frames.
    assert!(
        e.segments.boundary_error_frames_max <= 10,
        "{:?}",
        e.segments
    );
    assert!(
        e.gripper.translation_mm.median < 1e-6,
        "robot demo: the gripper channel is exact"
    );
    assert!(e.tracking.translation_mm.median < 3.0, "{:?}", e.tracking);

    // A truncated copy and a file that is no recording at all are errors.
    let bytes = std::fs::read(&path).unwrap();
    let cut = path.with_extension("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    assert!(ground_offline(&cut).is_err());
    std::fs::write(&cut, b"no recording here").unwrap();
    assert!(ground_offline(&cut).is_err());
    std::fs::remove_file(&cut).ok();
    std::fs::remove_file(&path).ok();
}

/// Records `task`'s `variant` at `seed` (10 Hz), grounds it, and checks the track of `object`
/// against the accuracy targets: median ≤ 3 mm / 1.5°, p95 ≤ 8 mm / 4°, over more than 10
/// frames.
fn assert_tracked_within_targets(task: &str, variant: &str, seed: u64, object: &str) {
    let path = record_variant(task, variant, seed, 10.0);
    let (demo, timings) = ground_offline(&path).unwrap();
    let e = evaluated(&path, &demo, timings);
    let track = &e.objects[object];
    assert!(track.rotation_deg.count > 10, "{track:?}");
    assert!(
        track.rotation_deg.median <= 1.5 && track.rotation_deg.p95 <= 4.0,
        "{track:?}"
    );
    assert!(
        track.translation_mm.median <= 3.0 && track.translation_mm.p95 <= 8.0,
        "{track:?}"
    );
    std::fs::remove_file(&path).ok();
}

#[test]
fn a_mug_whose_handle_no_view_shows_is_tracked_with_it_hidden() {
    // pick_up_cup unseen, seed 0: the mug's handle faces away from the camera in every frame,
    // so its body's points fit it turned any way about its axis. Until the free-space test
    // took in the whole depth image (`SceneDepth`), the track kept the first detection's
    // handle turned out sideways over the table: 90.1° off. Measured since: 0.1 / 0.2° and
    // 1.0 / 1.4 mm median / p95.
    assert_tracked_within_targets("pick_up_cup", "unseen", 0, "cup");
}

#[test]
fn a_closed_drawer_is_tracked_the_right_way_up() {
    // open_drawer seen, seed 1: the closed drawer shows its front and the tops of its walls,
    // which fit it turned upside down about its front, and registration proposed no start near
    // the true pose. The flipped start fits 92 % of the view but would hide 24 % of its model
    // behind what the camera saw, so the search goes on from the cube group's rotations.
    // Before: 180° and 109 mm off in every frame; measured since: 0.1° and 0.2 mm.
    assert_tracked_within_targets("open_drawer", "seen", 1, "drawer");
}

#[test]
fn a_board_with_a_star_hole_is_tracked_the_right_way_round() {
    // peg_insertion seen, seed 1: the board's hole is a five-pointed star. Its plate is cut
    // into strips around the hole, and the sim once dropped one strip's material beside it (a
    // 3.4 × 16 mm wedge, `geometry2d._material_between`). On that board the track was turned
    // half about x, 24.9 mm and 180° off in every frame. With the plate whole: 0.1 / 0.3 mm and
    // 0.2 / 0.2° median / p95.
    assert_tracked_within_targets("peg_insertion", "seen", 1, "board");
}

#[test]
fn task_recognition_finds_the_lid_on_the_saucepan() {
    use fmimic_shared::model::RelationKind;
    let path = record("take_lid_off_saucepan", 1, 5.0);
    let (demo, _) = ground_offline(&path).unwrap();
    assert_eq!(
        demo.task_text.as_deref(),
        Some("take the lid off the saucepan")
    );
    let lid = demo
        .objects
        .iter()
        .find(|o| o.name == "lid")
        .expect("lid detected");
    assert!(
        lid.relations
            .iter()
            .any(|r| r.kind == RelationKind::On && r.other == "saucepan"),
        "{lid:?}"
    );
    // The offline reasoner will not invent an instruction it was not given.
    let (with_task, _) = ground(
        &path,
        Some("lift the lid"),
        &GroundingParams::default(),
        &OfflineReasoner::default(),
    )
    .unwrap();
    assert_eq!(with_task.task_text.as_deref(), Some("lift the lid"));
    std::fs::remove_file(&path).ok();
}

#[test]
fn a_sweeps_strokes_begin_when_the_hidden_bristles_reach_the_crumbs() {
    // The bristles under the brush head face away from the camera: the visible brush comes
    // within ε of a crumb 6 frames (10 Hz) after the true shapes do. The tracked brush's model
    // completes the contact (`ground`'s contact completion).
    let path = record("sweep_table", 0, 10.0);
    let (demo, timings) = ground_offline(&path).unwrap();
    let e = evaluated(&path, &demo, timings);
    std::fs::remove_file(&path).ok();
    assert!(
        e.segments.labels_correct && e.segments.expected_count == 3,
        "{:?}",
        e.segments
    );
    // The target: every boundary within ±3 frames of the true contact events.
    assert!(
        e.segments.boundary_error_frames_max <= 3,
        "{:?}",
        e.segments
    );
}
