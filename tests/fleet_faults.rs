//! Faults of the fleet over real processes: edges keep running with the cloud killed and their
//! reports reach the cloud after it restarts, none lost, none duplicated; an edge killed
//! mid-sync resumes from its cursor; garbage, wrong-version and oversized messages on every key
//! the services listen on are refused and logged while every service keeps running. Every
//! wait has a timeout; every child is killed on drop.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod fleet_support;

use std::time::Duration;

use fleet_support::*;
use fmimic_cloud::bank::{Bank, synthetic};
use fmimic_shared::model::RunReport;
use fmimic_shared::protocol::{
    Keys, RetrievalRequest, RetrievalResponse, RunRequest, RunResult, SimScene, Variant, decode,
    encode,
};
use zenoh::Wait;

fn run_request(i: u64) -> RunRequest {
    RunRequest {
        schema_version: 1,
        request_id: i,
        instruction: "pick up the cup".into(),
        sim_scene: Some(SimScene {
            task: "pick_up_cup".into(),
            variant: Variant::Seen,
            seed: 2000 + i,
        }),
    }
}

fn bank_reports(data: &std::path::Path) -> Vec<String> {
    Bank::open(&data.join("bank.sqlite"))
        .and_then(|b| b.report_run_ids())
        .unwrap_or_default()
}

#[test]
fn edges_run_without_the_cloud_and_deliver_every_report_once_after_it_restarts() {
    let dir = temp_dir("fleet-offline");
    let data = dir.join("data");
    let learned = learn_pick_up_cup(&dir);
    let skills = store_learned(&data, &learned);
    publish(&data, &skills);

    let port = free_port();
    let _router = router(&dir, port);
    let mut cloud = cloud(&dir, &data, port, &[]);
    let robots = ["off0", "off1"];
    let _bridges: Vec<Proc> = robots.iter().map(|r| bridge(&dir, r, port)).collect();
    let mut edges: Vec<Proc> = robots.iter().map(|r| edge(&dir, &data, r, port)).collect();
    for r in robots {
        // The skills and their task's plan: the executor plans from the cached plan.
        wait_for(&format!("{r} synced"), Duration::from_secs(20), || {
            let cache = edge_cache(&data, r)?;
            let n = cache.published_skills().ok()?.len();
            let has_plan = !cache.plans().ok()?.is_empty();
            (n == skills.len() && has_plan).then_some(())
        });
    }

    cloud.kill();
    let session = client_session(port);
    let keys = Keys::default();
    let mut run_ids = Vec::new();
    for (i, r) in robots.iter().enumerate() {
        for k in 0..2u64 {
            let reply = fmimic::fleet_cli::request_run(
                &session,
                &keys,
                r,
                &run_request(10 * i as u64 + k),
                240.0,
            )
            .unwrap();
            let RunResult::Report(report) = reply.result else {
                panic!("{r} refused with the cloud away: {:?}", reply.result)
            };
            assert!(
                report.subtasks.len() == skills.len(),
                "ran from the cache: {report:?}"
            );
            run_ids.push(report.run_id);
        }
    }
    // Nothing reached the bank; every report waits in its edge's outbox.
    assert!(bank_reports(&data).is_empty());
    for r in robots {
        let queued: Vec<RunReport> = edge_cache(&data, r).unwrap().outbox().unwrap();
        assert_eq!(queued.len(), 2, "{r}'s outbox");
    }

    let mut cloud = fleet_support::cloud(&dir, &data, port, &[]);
    let mut stored = wait_for("every report in the bank", Duration::from_secs(30), || {
        let ids = bank_reports(&data);
        (ids.len() >= run_ids.len()).then_some(ids)
    });
    stored.sort();
    run_ids.sort();
    assert_eq!(stored, run_ids, "none lost, none duplicated");
    for r in robots {
        wait_for(
            &format!("{r}'s outbox emptied"),
            Duration::from_secs(10),
            || {
                edge_cache(&data, r)?
                    .outbox()
                    .ok()?
                    .is_empty()
                    .then_some(())
            },
        );
    }

    // A report delivered again (a crash between the put and the outbox delete) counts once.
    let bank = Bank::open(&data.join("bank.sqlite")).unwrap();
    let again = bank.report(&run_ids[0]).unwrap().unwrap();
    drop(bank);
    let key = keys.fleet_report(&again.robot, &again.run_id).unwrap();
    session.put(&key, encode(&again).unwrap()).wait().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let mut after = bank_reports(&data);
    after.sort();
    assert_eq!(after, run_ids);
    assert!(cloud.alive());
    for e in edges.iter_mut() {
        assert!(e.alive());
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_edge_killed_mid_sync_resumes_from_its_cursor() {
    const N: u64 = 300;
    let dir = temp_dir("fleet-resume");
    let data = dir.join("data");
    // N published synthetic skills: N events for the edge to catch up on.
    {
        let mut bank = Bank::open(&data.join("bank.sqlite")).unwrap();
        for i in 0..N {
            let s = synthetic::generate(7, i);
            let stored = bank
                .insert_skill(&s.skill_id, s.content, &s.meshes, 1)
                .unwrap();
            fmimic_cloud::service::publish_without_validation(
                &mut bank,
                &stored.skill_id,
                stored.version,
                2,
            )
            .unwrap();
        }
    }
    let port = free_port();
    let _router = router(&dir, port);
    let _cloud = cloud(&dir, &data, port, &[]);
    let _bridge = bridge(&dir, "rs0", port);
    let mut edge1 = edge(&dir, &data, "rs0", port);
    let partial = wait_for("a partial sync", Duration::from_secs(30), || {
        let seq = edge_cache(&data, "rs0")?.last_seq().ok()?;
        (seq > 0).then_some(seq)
    });
    edge1.kill();
    let at_kill = edge_cache(&data, "rs0").unwrap().last_seq().unwrap();
    println!("edge killed after {at_kill} of {N} events (first seen at {partial})");
    assert!(at_kill < N, "the edge was killed only after the whole sync");
    let _edge2 = edge(&dir, &data, "rs0", port);
    wait_for(
        "the full sync after the restart",
        Duration::from_secs(60),
        || {
            let cache = edge_cache(&data, "rs0")?;
            (cache.last_seq().ok()? == N && cache.published_skills().ok()?.len() == N as usize)
                .then_some(())
        },
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn garbage_wrong_version_and_oversized_messages_are_refused_and_services_keep_running() {
    let dir = temp_dir("fleet-garbage");
    let data = dir.join("data");
    {
        let mut bank = Bank::open(&data.join("bank.sqlite")).unwrap();
        let s = synthetic::generate(1, 0);
        let stored = bank
            .insert_skill(&s.skill_id, s.content, &s.meshes, 1)
            .unwrap();
        fmimic_cloud::service::publish_without_validation(
            &mut bank,
            &stored.skill_id,
            stored.version,
            2,
        )
        .unwrap();
    }
    let port = free_port();
    let _router = router(&dir, port);
    let mut cloud = cloud(&dir, &data, port, &[]);
    let mut bridge = bridge(&dir, "g0", port);
    let mut edge = edge(&dir, &data, "g0", port);
    wait_for("the edge synced", Duration::from_secs(20), || {
        let n = edge_cache(&data, "g0")?.published_skills().ok()?.len();
        (n == 1).then_some(())
    });

    let session = client_session(port);
    let keys = Keys::default();
    let good = RetrievalRequest {
        schema_version: 1,
        request_id: 5,
        task_text: "pick up".into(),
        subtask_text: String::new(),
        phase: None,
        master: None,
        slave: None,
        top_text: 5,
        top_semantic: 3,
    };
    let mut wrong_version = good.clone();
    wrong_version.schema_version = 9;
    let mut wrong_version_bytes = Vec::new();
    ciborium::into_writer(&wrong_version, &mut wrong_version_bytes).unwrap();
    let garbage = b"\xff\x00\x13 not a message".to_vec();
    let oversized = vec![0x41u8; fmimic_shared::protocol::MAX_MESSAGE_BYTES + 1024];
    let payloads = [garbage, wrong_version_bytes, oversized];

    let queried = [
        keys.bank_query(),
        keys.learn_job("job-g").unwrap(),
        keys.fleet_report("g0", "run-g").unwrap(),
        keys.edge_run("g0").unwrap(),
    ];
    for key in &queried {
        for p in &payloads {
            let replies = session
                .get(key)
                .payload(p.clone())
                .timeout(Duration::from_secs(10))
                .wait()
                .unwrap();
            let mut answered = false;
            while let Ok(reply) = replies.recv() {
                assert!(reply.result().is_err(), "{key} accepted a bad message");
                answered = true;
            }
            assert!(answered, "{key}: a bad message got no error reply");
        }
    }
    let published = [
        keys.bank_events(),
        keys.fleet_report("g0", "run-h").unwrap(),
    ];
    for key in &published {
        for p in &payloads {
            session.put(key, p.clone()).wait().unwrap();
        }
    }
    // Keys that carry their argument in the key itself.
    for key in [
        format!("{}/bank/events/since/not-a-number", keys.prefix()),
        format!("{}/learn/job-unknown", keys.prefix()),
    ] {
        let replies = session
            .get(&key)
            .timeout(Duration::from_secs(10))
            .wait()
            .unwrap();
        while let Ok(reply) = replies.recv() {
            assert!(reply.result().is_err(), "{key}");
        }
    }
    std::thread::sleep(Duration::from_millis(500));

    // Every service is up and still answers a good message.
    assert!(cloud.alive() && edge.alive() && bridge.alive());
    let replies = session
        .get(keys.bank_query())
        .payload(encode(&good).unwrap())
        .timeout(Duration::from_secs(10))
        .wait()
        .unwrap();
    let reply = replies.recv().unwrap();
    let response: RetrievalResponse =
        decode(&reply.result().unwrap().payload().to_bytes()).unwrap();
    assert_eq!(response.request_id, 5);
    assert_eq!(response.ranked.len(), 1);
    // Refusals are logged by the service that refused.
    let cloud_log = cloud.log_text();
    let edge_log = edge.log_text();
    assert!(
        cloud_log.matches("refused a message").count() >= 3 * 3,
        "{cloud_log}"
    );
    assert!(edge_log.contains("refused a message"), "{edge_log}");
    assert!(cloud_log.contains("wrong schema_version") || cloud_log.contains("schema_version"));
    assert!(
        cloud_log.contains("at most"),
        "oversized is named: {cloud_log}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
