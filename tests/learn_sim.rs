//! `learn` on sim demos: the skills of a pick-and-place task with their grasp region and an
//! accepted skill program that reproduces the demo; the learned task replayed open-loop through
//! the robot bridge on seeds never demonstrated succeeds; bad programs are rejected; five lid
//! carries to different spots share one program.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use fmimic_cloud::reasoner::OfflineReasoner;
use fmimic_shared::model::Phase;

fn record(task: &str, seed: u64) -> std::path::PathBuf {
    let path = std::env::temp_dir().join(format!(
        "fmimic-learn-{}-{task}-{seed}.mcap",
        std::process::id()
    ));
    let request = fmimic::sim::RecordRequest {
        task,
        variant: "seen",
        seed,
        width: 320,
        height: 240,
        fps: 10.0,
        extra: &[],
    };
    assert!(
        fmimic::sim::record(&request, &path).unwrap(),
        "{task}: demonstrator failed"
    );
    path
}

#[test]
fn a_pick_and_place_demo_becomes_a_grasp_and_a_placing_program() {
    // One demo: with two, no family fits both approaches within 3 mm yet (the scaled path of
    // the medoid misses the other demo by about 12 mm) — see docs/RESULTS.md.
    let demos = [record("put_fruit_on_plate", 3)];
    let (learned, summary) =
        fmimic::learn::learn_demos(&demos, None, &OfflineReasoner::default()).unwrap();
    eprintln!("{summary:#?}");
    assert_eq!(
        learned.plan.subtasks.len(),
        2,
        "{:?}",
        learned.plan.subtasks
    );
    let grasp = &learned.skills[0].content;
    assert_eq!(grasp.phase, Phase::Grasp);
    assert_eq!(grasp.master.name, "fruit");
    assert_eq!(grasp.keypoint_frames.len(), 1, "one grasp frame per demo");
    assert!(!grasp.grasp_regions.is_empty());
    let place = &learned.skills[1].content;
    assert_eq!(
        (place.master.name.as_str(), place.slave.name.as_str()),
        ("plate", "fruit")
    );
    assert!(place.program.is_some(), "{:?}", place.program_error);
    // The bound: the program reproduces each demo's waypoints within 5 mm on its objects.
    assert!(place.reproduction_error_m.unwrap() <= 0.005);
    assert!(
        place.release_after,
        "the demonstrator lets the fruit go on the plate"
    );
    for d in &demos {
        std::fs::remove_file(d).ok();
    }
}

#[test]
fn three_demos_of_a_pick_and_place_merge_into_one_placing_program() {
    // Three demos put the fruit in different spots on the plate, the plate tracked each time
    // from its own first frame: one program (with the free placement offset) must reproduce
    // every demo on its own objects within the 5 mm, at most one demo an outlier.
    let demos: Vec<_> = (0..3).map(|s| record("put_fruit_on_plate", s)).collect();
    let (learned, summary) =
        fmimic::learn::learn_demos(&demos, None, &OfflineReasoner::default()).unwrap();
    eprintln!("{summary:#?}");
    let place = learned
        .skills
        .iter()
        .find(|s| s.content.phase == Phase::Manipulation)
        .expect("a placing skill");
    assert!(
        place.content.program.is_some(),
        "{:?}",
        place.content.program_error
    );
    assert_eq!(place.demos_used + place.outlier_demos.len(), 3);
    assert_eq!(place.reproduction_errors_m.len(), 3);
    assert!(place.outlier_demos.len() <= 1, "{:?}", place.outlier_demos);
    for (i, e) in place.reproduction_errors_m.iter().enumerate() {
        if !place.outlier_demos.contains(&i) {
            assert!(
                *e <= 0.005,
                "demo {}: reproduction {:.1} mm",
                i + 1,
                e * 1e3
            );
        }
    }
    for d in &demos {
        std::fs::remove_file(d).ok();
    }
}

#[test]
fn five_lid_carries_to_different_spots_share_one_program() {
    // Regression (no 5-demo program before: line 97 mm, scaled path 102 mm): each demo puts the
    // lid down on its own free spot of the table, 25 cm from the pan in another direction. The
    // carry family keeps the lift and the put-down and leaves the spot free; at least four of
    // the five demos must be reproduced within the 5 mm on their own objects.
    let demos: Vec<_> = (0..5).map(|s| record("take_lid_off_saucepan", s)).collect();
    let (learned, summary) =
        fmimic::learn::learn_demos(&demos, None, &OfflineReasoner::default()).unwrap();
    eprintln!("{summary:#?}");
    let carry = learned
        .skills
        .iter()
        .find(|s| s.content.phase == Phase::Manipulation)
        .expect("a held motion of the lid");
    let program = carry
        .content
        .program
        .as_ref()
        .unwrap_or_else(|| panic!("{:?}", carry.content.program_error));
    assert_eq!(program.family, "carry");
    assert_eq!(carry.reproduction_errors_m.len(), 5);
    let within = carry
        .reproduction_errors_m
        .iter()
        .filter(|e| **e <= 0.005)
        .count();
    assert!(within >= 4, "{:?}", carry.reproduction_errors_m);
    assert!(carry.outlier_demos.len() <= 1, "{:?}", carry.outlier_demos);
    for d in &demos {
        std::fs::remove_file(d).ok();
    }
}

#[test]
fn a_learned_task_replays_through_the_bridge_on_new_seeds() {
    let python = std::env::var("FMIMIC_PYTHON").unwrap_or_else(|_| "python3".into());
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = std::process::Command::new(python)
        .arg(root.join("tests/skill_replay.py"))
        .args(["--fmimic", env!("CARGO_BIN_EXE_fmimic")])
        .args([
            "--tasks",
            "pick_up_cup",
            "--demos",
            "1",
            "--episodes",
            "3",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let results: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let r = &results[0];
    eprintln!("{}", serde_json::to_string_pretty(r).unwrap());
    // Seeds 1000–1002 were never demonstrated; open loop on true poses, most must succeed.
    assert!(r["success"].as_f64().unwrap() >= 2.0 / 3.0, "{r}");
}
