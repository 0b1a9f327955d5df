//! `fmimic demo`'s path on one task: a demo recorded and learned, the skills validated on CPU
//! MuJoCo and published, synced to the in-process edge agent over Zenoh, run on fresh seeds by
//! the edge when asked over the bus, and every run's report stored by the cloud.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use fmimic::demo::{DemoOptions, run};

#[test]
fn a_task_goes_from_a_demo_to_runs_on_the_fleet_with_reports_at_the_cloud() {
    let data = std::env::temp_dir().join(format!("fmimic-demo-fleet-{}", std::process::id()));
    let options = DemoOptions {
        tasks: vec!["put_fruit_on_plate".into()],
        validation_episodes: 2,
        episodes: 2,
        ..DemoOptions::default()
    };
    let report = run(&data, &options, &mut |line| eprintln!("{line}")).unwrap();
    eprintln!("{report:#?}");
    let row = &report.tasks[0];
    assert_eq!(row.error, None);
    // Validated by the executor on 2 seeded scenes and published (threshold 0.6).
    let validation = row.validation.as_ref().unwrap();
    assert_eq!(validation.episodes, 2);
    assert!(validation.successes >= 2 * 6 / 10, "{validation:?}");
    assert!(row.published);
    assert!(row.to_edge_cache_ms.is_some());
    // Both runs happened on the edge; put_fruit_on_plate succeeds on fresh seeds (1.0 in the
    // 10-seed evaluation), so at least one of two must.
    assert_eq!(row.runs.len(), 2);
    assert!(row.success >= 0.5, "{:?}", row.runs);
    for step in ["plan", "retrieve", "execute"] {
        assert!(
            row.step_timings_s.keys().any(|k| k.starts_with(step)),
            "no {step} timing in {:?}",
            row.step_timings_s
        );
    }
    // Every run's report reached the cloud, none twice.
    assert_eq!(report.reports_at_cloud, 2);
    std::fs::remove_dir_all(&data).ok();
}
