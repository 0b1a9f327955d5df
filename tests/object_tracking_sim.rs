//! Object pose tracks from sim recordings, checked against the recordings' ground truth: every
//! movable object is located on its first visible frame by global registration against its
//! model and then tracked by ICP.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use fmimic::demo::track_objects;

fn record(task: &str, out: &std::path::Path) {
    let request = fmimic::sim::RecordRequest {
        task,
        variant: "seen",
        seed: 5,
        width: 320,
        height: 240,
        fps: 5.0,
        extra: &[],
    };
    assert!(
        fmimic::sim::record(&request, out).unwrap(),
        "{task}: demonstrator failed"
    );
}

#[test]
fn rigid_objects_are_tracked_within_tolerance() {
    for task in ["pick_up_cup", "stack_block"] {
        let path =
            std::env::temp_dir().join(format!("fmimic-track-{}-{task}.mcap", std::process::id()));
        record(task, &path);
        let (frames, objects) = track_objects(&path, task).unwrap();
        eprintln!("{objects:?}");
        assert!(frames > 10);
        assert!(!objects.is_empty(), "{task}: no movable object");
        for o in &objects {
            // Tolerances: ADD-S (surface distance, symmetric-aware) median ≤ 2 mm, p95 ≤ 5 mm;
            // measured ≈ 0.1–0.2 mm median on these tasks.
            // Tracked in every frame it is visible in (occluded frames keep the last pose).
            assert!(o.frames_visible as f64 >= 0.5 * frames as f64, "{o:?}");
            assert!(
                o.frames_tracked as f64 >= 0.95 * o.frames_visible as f64,
                "{o:?}"
            );
            assert!(o.first_frame_add_s_mm <= 3.0, "{o:?}");
            assert!(o.add_s_mm_median <= 2.0 && o.add_s_mm_p95 <= 5.0, "{o:?}");
            // The origin itself, not only the surface (regression: the cup turned over about its
            // middle fitted its walls with 2.5 mm ADD-S and its origin 90 mm off; then 4.5 mm
            // off, its walls on the inner faces of the model's walls). Measured: cup
            // 0.2 / 1.0 mm median / p95, block 0.2 / 8.9 mm (the carried block is lost between
            // 5 Hz frames and re-detected 9 mm off for two frames).
            assert!(
                o.translation_mm_median <= 3.0 && o.translation_mm_p95 <= 10.0,
                "{o:?}"
            );
        }
        std::fs::remove_file(&path).ok();
    }
}
