//! Offline subtask recognition on sim demos: the contact intervals of video parsing, labelled
//! with phase, master and slave, give the task's grasp and manipulation segments.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use fmimic_cloud::grounding::{VideoParsingParams, parse_video, recognize_subtasks};
use fmimic_cloud::reasoner::OfflineReasoner;
use fmimic_shared::model::Phase;

/// (phase, master, slave) of one expected segment.
type Expected = (Phase, &'static str, &'static str);

#[test]
fn segments_of_sim_demos_have_the_right_phase_master_and_slave() {
    let cases: [(&str, &str, &[Expected]); 3] = [
        (
            "pick_up_cup",
            "pick up the cup",
            &[(Phase::Grasp, "cup", "gripper")],
        ),
        (
            "put_fruit_on_plate",
            "put the fruit on the plate",
            &[
                (Phase::Grasp, "fruit", "gripper"),
                (Phase::Manipulation, "plate", "fruit"),
            ],
        ),
        (
            "stack_block",
            "stack the small block on the large block",
            &[
                (Phase::Grasp, "block", "gripper"),
                (Phase::Manipulation, "base_block", "block"),
            ],
        ),
    ];
    for (task, text, expected) in cases {
        let path = std::env::temp_dir().join(format!(
            "fmimic-subtasks-{}-{task}.mcap",
            std::process::id()
        ));
        let request = fmimic::sim::RecordRequest {
            task,
            variant: "seen",
            seed: 3,
            width: 320,
            height: 240,
            fps: 10.0,
            extra: &[],
        };
        assert!(fmimic::sim::record(&request, &path).unwrap());
        let intervals = parse_video(&path, VideoParsingParams::default()).unwrap();
        let labels = recognize_subtasks(
            &intervals,
            "gripper",
            Some(text),
            10.0,
            &OfflineReasoner::default(),
        )
        .unwrap();
        let got: Vec<(Phase, &str, &str)> = labels
            .iter()
            .map(|l| (l.phase, l.master.as_str(), l.slave.as_str()))
            .collect();
        eprintln!("{task}: {labels:?}");
        assert_eq!(got, expected, "{task}");
        std::fs::remove_file(&path).ok();
    }
}
