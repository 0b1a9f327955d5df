//! The multi-robot path over real processes: one `fmimic router`, one `fmimic serve cloud`,
//! four robot bridges (`python -m fmimic_sim.bridge`) and four `fmimic serve edge` agents.
//! A skill learned once is published, reaches every edge's cache (within 1 s: the
//! requirement; the latency is printed), and runs on every robot; the four reports reach the
//! cloud's bank. Every wait has a timeout; every child is killed on drop.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod fleet_support;

use std::time::{Duration, Instant};

use fleet_support::*;
use fmimic_shared::model::RunOutcome;
use fmimic_shared::protocol::{Keys, RunRequest, RunResult, SimScene, Variant};

const ROBOTS: [&str; 4] = ["r0", "r1", "r2", "r3"];

#[test]
fn a_skill_learned_once_reaches_every_edge_and_runs_on_every_robot() {
    let dir = temp_dir("fleet-multi");
    let data = dir.join("data");
    let learned = learn_pick_up_cup(&dir);
    let skills = store_learned(&data, &learned);
    assert!(!skills.is_empty());

    let port = free_port();
    let _router = router(&dir, port);
    let mut cloud = cloud(&dir, &data, port, &[]);
    let mut bridges: Vec<Proc> = ROBOTS.iter().map(|r| bridge(&dir, r, port)).collect();
    let mut edges: Vec<Proc> = ROBOTS.iter().map(|r| edge(&dir, &data, r, port)).collect();

    // Nothing is published yet: the caches are empty.
    std::thread::sleep(Duration::from_millis(300));
    for r in ROBOTS {
        let cache = wait_for("the edge cache file", Duration::from_secs(10), || {
            edge_cache(&data, r)
        });
        assert!(cache.published_skills().unwrap().is_empty());
    }

    // Publish in the bank file (another process than the cloud): the cloud reads its event
    // log and fans the events out; each edge fetches the records.
    let published_at = Instant::now();
    publish(&data, &skills);
    let mut latency = Vec::new();
    for r in ROBOTS {
        let t = wait_for(&format!("{r}'s cache"), Duration::from_secs(10), || {
            let cache = edge_cache(&data, r)?;
            let have = cache.published_skills().ok()?;
            let mut ids: Vec<(String, u32)> = have
                .iter()
                .map(|s| (s.skill_id.clone(), s.version))
                .collect();
            ids.sort();
            let mut want = skills.clone();
            want.sort();
            (ids == want).then(|| published_at.elapsed())
        });
        // The cached records are the bank's, byte for byte (content hash).
        let cache = edge_cache(&data, r).unwrap();
        for s in cache.published_skills().unwrap() {
            let bank_skill = learned
                .skills
                .iter()
                .find(|l| l.skill_id == s.skill_id)
                .unwrap();
            assert_eq!(s.content, bank_skill.content);
        }
        latency.push(t);
    }
    let worst = latency.iter().max().unwrap();
    println!(
        "publish → every edge's cache: {:?} (per edge: {latency:?})",
        worst
    );
    assert!(
        *worst < Duration::from_secs(1),
        "a published skill must be in every edge's cache within 1 s, took {worst:?}"
    );
    // The task's plan follows the skills (the edge refreshes its plans on a new skill).
    for r in ROBOTS {
        wait_for(&format!("{r}'s plans"), Duration::from_secs(10), || {
            (!edge_cache(&data, r)?.plans().ok()?.is_empty()).then_some(())
        });
    }

    // Run the task on every robot, each on a fresh seed.
    let session = client_session(port);
    let keys = Keys::default();
    let mut reports = Vec::new();
    for (i, r) in ROBOTS.iter().enumerate() {
        let request = RunRequest {
            schema_version: 1,
            request_id: i as u64 + 1,
            instruction: "pick up the cup".into(),
            sim_scene: Some(SimScene {
                task: "pick_up_cup".into(),
                variant: Variant::Seen,
                seed: 1000 + i as u64,
            }),
        };
        let reply = fmimic::fleet_cli::request_run(&session, &keys, r, &request, 240.0).unwrap();
        assert_eq!(reply.request_id, request.request_id);
        let RunResult::Report(report) = reply.result else {
            panic!("{r} refused: {:?}", reply.result)
        };
        assert_eq!(report.robot, *r);
        let used: Vec<(String, u32)> = report
            .subtasks
            .iter()
            .map(|s| (s.skill_id.clone(), s.skill_version))
            .collect();
        assert_eq!(used.len(), skills.len(), "{report:?}");
        assert_eq!(report.outcome, RunOutcome::Success, "{r}: {report:?}");
        // The sim's predicate is recorded beside the report's own outcome and agrees.
        assert_eq!(report.sim_success, Some(true), "{r}: {report:?}");
        reports.push(report);
    }

    // Every report reaches the cloud's bank, once.
    let bank_path = data.join("bank.sqlite");
    let stored = wait_for("the reports in the bank", Duration::from_secs(20), || {
        let bank = fmimic_cloud::bank::Bank::open(&bank_path).ok()?;
        let ids = bank.report_run_ids().ok()?;
        (ids.len() == reports.len()).then_some(ids)
    });
    for r in &reports {
        assert!(stored.contains(&r.run_id));
    }
    for p in bridges.iter_mut().chain(edges.iter_mut()) {
        assert!(p.alive(), "{} exited", p.name);
    }
    assert!(cloud.alive());
    let log = cloud.log_text();
    for r in ROBOTS {
        assert!(log.contains(&format!("fleet: {r} joined")), "{log}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
