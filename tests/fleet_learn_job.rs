//! Learn jobs over Zenoh on an in-process cloud service: a demo by path and the same demo sent
//! in chunks both end with the task's skills in the bank as candidates; a corrupted upload fails
//! its job naming the demo and the hash; a chunk out of order is refused, and the service keeps
//! serving.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::Arc;
use std::time::Duration;

use fmimic::fleet_cli::DemoLearner;
use fmimic::learn_job::{DemoTransport, LearnJob, submit};
use fmimic_cloud::bank::Bank;
use fmimic_cloud::service::{CloudOptions, CloudService};
use fmimic_shared::model::{ContentHash, SkillStatus};
use fmimic_shared::protocol::{
    DemoSource, JobState, Keys, LearnChunk, LearnRequest, decode, encode,
};
use fmimic_shared::validate::SCHEMA_VERSION;
use zenoh::Wait;

fn session() -> zenoh::Session {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    c.insert_json5("listen/endpoints", "[]").unwrap();
    zenoh::open(c).wait().unwrap()
}

#[test]
fn demos_by_path_and_in_chunks_are_learned_and_bad_uploads_refused() {
    let dir = std::env::temp_dir().join(format!("fmimic-learn-job-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let demo = dir.join("put_fruit_on_plate-0.mcap");
    let request = fmimic::sim::RecordRequest {
        task: "put_fruit_on_plate",
        variant: "seen",
        seed: 0,
        width: 320,
        height: 240,
        fps: 10.0,
        extra: &[],
    };
    assert!(fmimic::sim::record(&request, &demo).unwrap());
    let bytes = std::fs::read(&demo).unwrap();

    // One session for the service and the client: queries reach the session's own queryables.
    let s = session();
    let keys = Keys::default();
    let options = CloudOptions {
        learner: Some(Arc::new(DemoLearner)),
        upload_dir: dir.join("uploads"),
        ..CloudOptions::default()
    };
    let cloud = CloudService::start(s.clone(), Bank::open_in_memory().unwrap(), options).unwrap();
    let timeout = Duration::from_secs(300);

    let demos = [demo.clone()];
    let job = |job_id, transport| LearnJob {
        job_id,
        demos: &demos,
        task_text: None,
        transport,
    };
    let by_path = submit(
        &s,
        &keys,
        job("by-path", DemoTransport::Path),
        timeout,
        &mut |_| {},
    )
    .unwrap();
    let JobState::Done { skill_ids } = by_path.state else {
        panic!("{by_path:?}");
    };
    assert_eq!(
        skill_ids.len(),
        2,
        "a grasp and a placing skill: {skill_ids:?}"
    );

    // In chunks of 64 KiB (the demo is several of them).
    let mut stages = Vec::new();
    let uploaded = submit(
        &s,
        &keys,
        job(
            "uploaded",
            DemoTransport::Upload {
                chunk_bytes: 64 * 1024,
            },
        ),
        timeout,
        &mut |p| stages.push(p.stage.clone()),
    )
    .unwrap();
    let JobState::Done {
        skill_ids: uploaded_ids,
    } = uploaded.state
    else {
        panic!("{uploaded:?}");
    };
    assert_eq!(
        uploaded_ids, skill_ids,
        "the same demo learns the same skills"
    );
    assert!(bytes.len() > 2 * 64 * 1024);
    assert!(
        stages.iter().filter(|s| *s == "receiving_demos").count() >= 3,
        "{stages:?}"
    );
    cloud.with_bank(|b| {
        for id in &skill_ids {
            let skill = b.skill(id, None).unwrap();
            assert_eq!(skill.status, SkillStatus::Candidate);
            // Two jobs, at most two versions (identical content is stored once; grounding's
            // RANSAC is not bit-reproducible across runs, so the two may differ slightly).
            assert!(
                (1..=2).contains(&skill.version),
                "{id}: version {}",
                skill.version
            );
        }
    });

    // A corrupted upload: the announced hash is not the bytes'.
    let bad = LearnRequest {
        schema_version: SCHEMA_VERSION,
        job_id: "corrupt".into(),
        task_text: None,
        demos: vec![DemoSource::Chunked {
            name: "demo.mcap".into(),
            total_bytes: 10,
            chunk_count: 2,
            content_hash: ContentHash::of_bytes(b"other data"),
        }],
    };
    let ask = |key: String, payload: Vec<u8>| {
        let replies = s
            .get(&key)
            .payload(payload)
            .timeout(Duration::from_secs(10))
            .wait()
            .unwrap();
        replies.recv().unwrap().into_result()
    };
    ask(keys.learn_job("corrupt").unwrap(), encode(&bad).unwrap()).unwrap();
    let chunk = |i: u32, data: &[u8]| LearnChunk {
        schema_version: SCHEMA_VERSION,
        job_id: "corrupt".into(),
        demo_index: 0,
        chunk_index: i,
        data: data.to_vec(),
    };
    let key = keys.learn_chunk("corrupt").unwrap();
    // Out of order: refused, the upload stays open.
    let refused = ask(key.clone(), encode(&chunk(1, b"56789")).unwrap()).unwrap_err();
    assert!(String::from_utf8_lossy(&refused.payload().to_bytes()).contains("out of order"));
    ask(key.clone(), encode(&chunk(0, b"01234")).unwrap()).unwrap();
    let last = ask(key, encode(&chunk(1, b"56789")).unwrap()).unwrap();
    let progress: fmimic_shared::protocol::LearnProgress =
        decode(&last.payload().to_bytes()).unwrap();
    match progress.state {
        JobState::Failed { error } => assert!(error.contains("content hash"), "{error}"),
        other => panic!("{other:?}"),
    }
    assert!(cloud.refused_count() >= 1);
    cloud.stop();
    std::fs::remove_dir_all(&dir).ok();
}
