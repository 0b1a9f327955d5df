//! The OpenAI-compatible reasoner against a local chat-completions server that replays
//! recorded replies (`tests/fixtures/reasoner/`): good answers for every call, malformed
//! answers retried with the reason fed back, HTTP failures retried with backoff or failing
//! fast, timeouts, the answer cache replaying with the server gone and ignoring tampered
//! entries. The recorded replies are hand-written in the shape of real server responses; no
//! VLM produced them.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod chat_server;

use std::path::PathBuf;
use std::time::Duration;

use chat_server::{ChatServer, Received, dead_base_url, delayed, reply};
use fmimic_cloud::reasoner::openai::{OpenAiConfig, OpenAiReasoner};
use fmimic_shared::model::{
    KeypointFrame, ObjectProperties, Phase, Plan, ProgramLanguage, RelationKind,
    SemanticConstraint, SkillProgram, TaskObject, Waypoint,
};
use fmimic_shared::reasoner::{
    ComparisonRequest, ContactSummary, CorrectionAction, CorrectionRequest, Detection,
    GraspGroupingRequest, ManipulationConstraintRequest, PlanningRequest, Reasoner, ReasonerError,
    SemanticFilterRequest, SkillCandidate, SubtaskRecognitionRequest, TaskRecognitionRequest,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde_json::Value;

/// A tiny but real PNG (1×1, RGBA).
const PNG: &[u8] = &[
    0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x48, 0x44, 0x52,
    0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01, 0x08, 0x06, 0x00, 0x00, 0x00, 0x1f, 0x15, 0xc4,
    0x89, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x44, 0x41, 0x54, 0x78, 0x9c, 0x63, 0xf8, 0xcf, 0xc0, 0xf0,
    0x1f, 0x00, 0x05, 0x00, 0x01, 0xff, 0x89, 0x99, 0x3d, 0x1d, 0x00, 0x00, 0x00, 0x00, 0x49, 0x45,
    0x4e, 0x44, 0xae, 0x42, 0x60, 0x82,
];

const MODEL: &str = "qwen2.5-vl-test";

fn config(base_url: &str) -> OpenAiConfig {
    OpenAiConfig {
        base_url: base_url.to_owned(),
        model: MODEL.into(),
        timeout_s: 5.0,
        max_retries: 2,
        max_http_retries: 2,
        backoff_initial_ms: 5,
        backoff_max_ms: 20,
        ..OpenAiConfig::default()
    }
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fmimic-openai-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn without_cache(server: &ChatServer) -> OpenAiReasoner {
    OpenAiReasoner::new(config(&server.base_url), None).unwrap()
}

fn object(name: &str, size: [f64; 3]) -> ObjectProperties {
    ObjectProperties {
        name: name.into(),
        category: name.into(),
        bbox_size_m: size,
        object_from_bbox: Isometry3::identity(),
        mesh: None,
        perceived_symmetry: None,
    }
}

fn pose(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
    )
}

fn detection(label: &str, min: [f64; 3], max: [f64; 3]) -> Detection {
    Detection {
        label: label.into(),
        min,
        max,
        points: 500,
    }
}

fn grouping_request() -> GraspGroupingRequest {
    GraspGroupingRequest {
        subtask_text: "grasp the mug".into(),
        object: object("mug", [0.12, 0.09, 0.1]),
        grasps: (0..3)
            .map(|i| KeypointFrame {
                index: i,
                object: "mug".into(),
                object_from_keypoint: pose(0.05, 0.0, 0.02 * f64::from(i)),
            })
            .collect(),
        image_png: Some(PNG.to_vec()),
    }
}

fn program() -> SkillProgram {
    SkillProgram {
        language: ProgramLanguage::Rhai,
        source: "fn f_s(p) { [] }".into(),
        family: "line".into(),
    }
}

fn semantic(text: &str) -> SemanticConstraint {
    SemanticConstraint {
        text: text.into(),
        groups: vec![],
    }
}

fn waypoints() -> Vec<Waypoint> {
    (0..4)
        .map(|i| Waypoint {
            t_s: 0.5 * f64::from(i),
            master_keypoint_from_slave_keypoint: pose(0.0, 0.0, 0.1 - 0.02 * f64::from(i)),
        })
        .collect()
}

fn task_request() -> TaskRecognitionRequest {
    TaskRecognitionRequest {
        keyframes: vec![0, 30, 60, 90, 120],
        detections: vec![
            detection("cup", [0.0, 0.0, 0.02], [0.06, 0.06, 0.12]),
            detection("plate", [0.2, 0.0, 0.0], [0.4, 0.2, 0.02]),
        ],
        world_frame: true,
        task_hint: None,
    }
}

fn subtask_request() -> SubtaskRecognitionRequest {
    let contact = |a: &str, b: &str, begin, end| ContactSummary {
        a: a.into(),
        b: b.into(),
        begin_frame: begin,
        end_frame: end,
        hand_path_m: 0.3,
    };
    SubtaskRecognitionRequest {
        task_text: "put the cup on the plate".into(),
        hand: "hand".into(),
        fps: 30.0,
        contacts: vec![
            contact("hand", "cup", 20, 140),
            contact("cup", "plate", 110, 140),
        ],
        keyframe_png: Some(PNG.to_vec()),
    }
}

fn manipulation_request() -> ManipulationConstraintRequest {
    let peg = object("peg", [0.02, 0.02, 0.08]);
    let board = object("board", [0.2, 0.2, 0.03]);
    ManipulationConstraintRequest {
        subtask_text: "insert the peg into the hole".into(),
        master: board.clone(),
        slave: peg.clone(),
        master_keypoint: KeypointFrame {
            index: 0,
            object: "board".into(),
            object_from_keypoint: pose(0.0, 0.0, 0.015),
        },
        slave_keypoint: KeypointFrame {
            index: 1,
            object: "peg".into(),
            object_from_keypoint: pose(0.0, 0.0, -0.04),
        },
        demos: vec![waypoints()],
        demo_objects: vec![(board, peg)],
        image_png: Some(PNG.to_vec()),
        feedback: None,
    }
}

fn planning_request() -> PlanningRequest {
    PlanningRequest {
        instruction: "put the cup on the plate".into(),
        scene: task_request().detections,
        example: Some(Plan::new(
            "plan-bowl".into(),
            "put the bowl on the tray".into(),
            vec![TaskObject {
                name: "bowl".into(),
                relations: vec![],
            }],
            vec!["grasp the bowl".into(), "put the bowl on the tray".into()],
        )),
    }
}

fn filter_request() -> SemanticFilterRequest {
    let candidate = |id: &str, text: &str| SkillCandidate {
        skill_id: id.into(),
        version: 1,
        subtask_text: text.into(),
        semantic: semantic(text),
    };
    SemanticFilterRequest {
        subtask_text: "spread the sauce on the pizza".into(),
        candidates: vec![
            candidate("spread", "spread the sauce on the pie"),
            candidate("wipe", "wipe the table"),
            candidate("brush", "brush the pan"),
        ],
        keep: 2,
    }
}

fn comparison_request() -> ComparisonRequest {
    ComparisonRequest {
        subtask_text: "brush the pan".into(),
        iteration: 1,
        reference_master: object("pie", [0.2, 0.2, 0.03]),
        reference_slave: object("brush", [0.03, 0.03, 0.2]),
        reference_semantic: semantic("spread the sauce over the whole pie"),
        reference_waypoints: waypoints(),
        master: object("pan", [0.25, 0.4, 0.05]),
        slave: object("brush", [0.03, 0.03, 0.2]),
        semantic: semantic("spread the sauce over the whole pan"),
        program: program(),
        waypoints: waypoints(),
        image_png: Some(PNG.to_vec()),
    }
}

fn correction_request() -> CorrectionRequest {
    CorrectionRequest {
        subtask_text: "put the cup on the plate".into(),
        phase: Phase::Manipulation,
        attempt: 1,
        expected_object_in_world: pose(0.3, 0.1, 0.05),
        observed_object_in_world: pose(0.3, 0.088, 0.05),
        gripper_in_world: pose(0.3, 0.088, 0.15),
        holding: false,
    }
}

fn user_content(r: &Received) -> &Value {
    let messages = r.body["messages"].as_array().unwrap();
    &messages.iter().find(|m| m["role"] == "user").unwrap()["content"]
}

fn image_parts(r: &Received) -> usize {
    match user_content(r) {
        Value::Array(parts) => parts
            .iter()
            .filter(|p| {
                p["type"] == "image_url"
                    && p["image_url"]["url"]
                        .as_str()
                        .unwrap()
                        .starts_with("data:image/png;base64,iVBORw0KGgo")
            })
            .count(),
        _ => 0,
    }
}

#[test]
fn every_call_answers_from_recorded_replies() {
    let calls = [
        "recognize_task",
        "recognize_subtasks",
        "group_grasps",
        "manipulation_constraint",
        "plan",
        "filter_semantic",
        "compare",
        "correct",
    ];
    let server = ChatServer::start(calls.iter().map(|c| reply(&format!("good_{c}"))).collect());
    let r = without_cache(&server);
    assert_eq!(r.name(), format!("openai:{MODEL}"));

    let task = r.recognize_task(&task_request()).unwrap();
    assert_eq!(task.task_text, "put the cup on the plate");
    assert_eq!(task.objects[0].relations[0].kind, RelationKind::On);
    assert_eq!(task.objects[0].relations[0].other, "plate");

    let subtasks = r.recognize_subtasks(&subtask_request()).unwrap();
    assert_eq!(subtasks.segments.len(), 2);
    assert_eq!(subtasks.segments[0].phase, Phase::Grasp);
    assert_eq!(subtasks.segments[1].master, "plate");

    let grouping = r.group_grasps(&grouping_request()).unwrap();
    assert_eq!(grouping.groups[0].part, "handle");
    assert_eq!(grouping.groups[0].members, vec![0, 1]);
    assert_eq!(grouping.groups[1].members, vec![2]);

    let manipulation = r.manipulation_constraint(&manipulation_request()).unwrap();
    assert!(manipulation.high_precision);
    assert_eq!(manipulation.program.language, ProgramLanguage::Rhai);
    assert_eq!(manipulation.program.family, "line");

    let plan = r.plan(&planning_request()).unwrap();
    assert_eq!(
        plan.subtasks,
        vec!["grasp the cup", "put the cup on the plate"]
    );

    let filter = r.filter_semantic(&filter_request()).unwrap();
    assert_eq!(filter.keep, vec![2, 0]);

    let comparison = r.compare(&comparison_request()).unwrap();
    assert!(!comparison.converged);
    assert!(comparison.note.contains("handle"));

    let correction = r.correct(&correction_request()).unwrap();
    match correction.action {
        CorrectionAction::Offset { offset_m } => assert_eq!(offset_m, [0.0, 0.012, 0.0]),
        other => panic!("{other:?}"),
    }

    let received = server.received();
    assert_eq!(received.len(), calls.len());
    let with_png = [
        "recognize_subtasks",
        "group_grasps",
        "manipulation_constraint",
        "compare",
    ];
    for (r, call) in received.iter().zip(calls) {
        assert_eq!(r.method, "POST");
        assert_eq!(r.path, "/v1/chat/completions");
        assert_eq!(r.header("content-type"), Some("application/json"));
        assert_eq!(r.header("authorization"), None, "no key configured");
        assert_eq!(r.body["model"], MODEL);
        assert_eq!(r.body["temperature"], 0.0);
        assert_eq!(r.body["seed"], 0);
        let format = &r.body["response_format"];
        assert_eq!(format["type"], "json_schema", "{call}");
        assert_eq!(format["json_schema"]["name"], call);
        assert_eq!(format["json_schema"]["strict"], true);
        assert_eq!(format["json_schema"]["schema"]["type"], "object");
        assert_eq!(r.body["messages"][0]["role"], "system");
        let expected_images = usize::from(with_png.contains(&call));
        assert_eq!(image_parts(r), expected_images, "{call}");
    }
    // The inputs travel as values: the grasp frames' poses are in the text.
    let text = user_content(&received[2])[0]["text"].as_str().unwrap();
    assert!(text.contains("object_from_keypoint") && text.contains("rotation_xyzw"));
    assert!(
        !text.contains("image_png"),
        "image bytes stay out of the text"
    );
}

#[test]
fn the_api_key_comes_from_the_named_variable() {
    // CARGO_MANIFEST_DIR is set for every test run by cargo; it stands in for a key variable.
    let key = std::env::var("CARGO_MANIFEST_DIR").unwrap();
    let server = ChatServer::start(vec![reply("good_filter_semantic")]);
    let r = OpenAiReasoner::new(
        OpenAiConfig {
            api_key_env: Some("CARGO_MANIFEST_DIR".into()),
            ..config(&server.base_url)
        },
        None,
    )
    .unwrap();
    r.filter_semantic(&filter_request()).unwrap();
    let auth = server.received()[0]
        .header("authorization")
        .map(str::to_owned);
    assert_eq!(auth, Some(format!("Bearer {key}")));
    assert!(
        !format!("{r:?}").contains(&key),
        "the key stays out of Debug output"
    );
}

#[test]
fn fenced_answers_are_accepted() {
    let server = ChatServer::start(vec![reply("fenced_group_grasps")]);
    let grouping = without_cache(&server)
        .group_grasps(&grouping_request())
        .unwrap();
    assert_eq!(grouping.groups.len(), 2);
}

#[test]
fn each_bad_answer_is_retried_with_its_reason_and_then_succeeds() {
    let cases = [
        (
            "bad_invalid_json",
            "groups[0].members",
            "cut off at max_tokens",
        ),
        ("bad_missing_field", "groups", "missing field"),
        ("bad_wrong_type", "groups[0].members", "invalid type"),
        ("bad_two_groups", "groups", "grasp T1 is in 2 groups"),
        ("bad_refusal", "answer", "refused"),
    ];
    for (bad, field, reason) in cases {
        let server = ChatServer::start(vec![reply(bad), reply("good_group_grasps")]);
        let grouping = without_cache(&server)
            .group_grasps(&grouping_request())
            .unwrap_or_else(|e| panic!("{bad}: {e}"));
        assert_eq!(grouping.groups[1].members, vec![2], "{bad}");
        let received = server.received();
        assert_eq!(received.len(), 2, "{bad}");
        // The retry carries the conversation: the bad answer, then why it was refused.
        let messages = received[1].body["messages"].as_array().unwrap();
        assert_eq!(messages.len(), 4, "{bad}");
        assert_eq!(messages[2]["role"], "assistant");
        assert_eq!(messages[3]["role"], "user");
        let feedback = messages[3]["content"].as_str().unwrap();
        assert!(
            feedback.starts_with(&format!("Your answer was invalid because {field}: ")),
            "{bad}: {feedback}"
        );
        assert!(feedback.contains(reason), "{bad}: {feedback}");
        // The image goes along again with the first user message.
        assert_eq!(image_parts(&received[1]), 1);
    }
}

#[test]
fn bad_answers_every_time_fail_naming_call_field_and_attempts() {
    let server = ChatServer::start(vec![
        reply("bad_invalid_json"),
        reply("bad_missing_field"),
        reply("bad_wrong_type"),
        reply("good_group_grasps"),
    ]);
    let e = without_cache(&server)
        .group_grasps(&grouping_request())
        .unwrap_err();
    assert_eq!(server.received().len(), 3, "1 answer + max_retries = 2");
    match &e {
        ReasonerError::InvalidAnswer { call, reason } => {
            assert_eq!(*call, "grasp grouping");
            assert!(
                reason.starts_with("groups[0].members: invalid type"),
                "{reason}"
            );
            assert!(reason.ends_with("(after 3 attempts)"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    assert!(
        e.to_string()
            .starts_with("grasp grouping: invalid answer: groups[0].members")
    );

    let server = ChatServer::start(vec![reply("bad_two_groups"); 2]);
    let r = OpenAiReasoner::new(
        OpenAiConfig {
            max_retries: 1,
            ..config(&server.base_url)
        },
        None,
    )
    .unwrap();
    let e = r.group_grasps(&grouping_request()).unwrap_err();
    assert_eq!(
        e,
        ReasonerError::InvalidAnswer {
            call: "grasp grouping",
            reason: "groups: grasp T1 is in 2 groups (must be in exactly one) (after 2 attempts)"
                .into(),
        }
    );
}

#[test]
fn server_errors_and_rate_limits_are_retried_with_backoff() {
    let server = ChatServer::start(vec![
        reply("http_500"),
        reply("http_429"),
        reply("good_correct"),
    ]);
    let correction = without_cache(&server)
        .correct(&correction_request())
        .unwrap();
    assert!(matches!(correction.action, CorrectionAction::Offset { .. }));
    let received = server.received();
    assert_eq!(received.len(), 3);
    assert_eq!(received[0].body, received[2].body, "the same request again");

    let server = ChatServer::start(vec![reply("http_500"); 4]);
    let e = without_cache(&server)
        .correct(&correction_request())
        .unwrap_err();
    assert_eq!(server.received().len(), 3, "1 try + max_http_retries = 2");
    match e {
        ReasonerError::Unavailable { call, reason } => {
            assert_eq!(call, "failure correction");
            assert!(reason.contains("after 3 attempts"), "{reason}");
            assert!(
                reason.contains("HTTP 500: The server had an error"),
                "{reason}"
            );
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_refused_key_fails_at_once_with_the_servers_message() {
    let server = ChatServer::start(vec![reply("http_401"), reply("good_plan")]);
    let e = without_cache(&server)
        .plan(&planning_request())
        .unwrap_err();
    assert_eq!(server.received().len(), 1, "4xx is not retried");
    match e {
        ReasonerError::Unavailable { call, reason } => {
            assert_eq!(call, "planning");
            assert!(
                reason.starts_with("HTTP 401 from http://127.0.0.1:"),
                "{reason}"
            );
            assert!(reason.contains("Incorrect API key provided"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn timeouts_are_retried_then_reported() {
    let slow = Duration::from_millis(1500);
    let quick = |base_url: &str| OpenAiConfig {
        timeout_s: 0.3,
        max_http_retries: 1,
        ..config(base_url)
    };
    let server = ChatServer::start(vec![delayed("good_plan", slow), reply("good_plan")]);
    let r = OpenAiReasoner::new(quick(&server.base_url), None).unwrap();
    let plan = r.plan(&planning_request()).unwrap();
    assert_eq!(plan.subtasks.len(), 2);
    assert_eq!(server.received().len(), 2);

    let server = ChatServer::start(vec![delayed("good_plan", slow); 2]);
    let r = OpenAiReasoner::new(quick(&server.base_url), None).unwrap();
    match r.plan(&planning_request()).unwrap_err() {
        ReasonerError::Unavailable { reason, .. } => {
            assert!(reason.contains("after 2 attempts"), "{reason}");
            assert!(reason.contains("timed out"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_server_without_json_schema_gets_json_object() {
    let server = ChatServer::start(vec![
        reply("http_400_json_schema"),
        reply("good_filter_semantic"),
        reply("good_filter_semantic"),
    ]);
    let r = without_cache(&server);
    assert_eq!(
        r.filter_semantic(&filter_request()).unwrap().keep,
        vec![2, 0]
    );
    r.filter_semantic(&filter_request()).unwrap();
    let received = server.received();
    assert_eq!(received.len(), 3);
    assert_eq!(received[0].body["response_format"]["type"], "json_schema");
    for later in &received[1..] {
        assert_eq!(
            later.body["response_format"],
            serde_json::json!({"type": "json_object"})
        );
        // The schema is still in the prompt.
        let text = user_content(later).as_str().unwrap();
        assert!(text.contains("Answer schema (JSON Schema)") && text.contains("\"keep\""));
    }
}

#[test]
fn cached_answers_replay_with_the_server_gone() {
    let data = temp_dir("replay");
    let cache_dir = data.join("reasoner-cache");
    let server = ChatServer::start(vec![reply("good_group_grasps"), reply("good_plan")]);
    let first = OpenAiReasoner::new(config(&server.base_url), Some(&cache_dir)).unwrap();
    let grouping = first.group_grasps(&grouping_request()).unwrap();
    let plan = first.plan(&planning_request()).unwrap();
    assert_eq!(first.cache_stats().stored, 2);
    assert_eq!(std::fs::read_dir(&cache_dir).unwrap().count(), 2);

    let offline = OpenAiReasoner::new(
        OpenAiConfig {
            max_http_retries: 0,
            ..config(&dead_base_url())
        },
        Some(&cache_dir),
    )
    .unwrap();
    assert_eq!(offline.group_grasps(&grouping_request()).unwrap(), grouping);
    assert_eq!(offline.plan(&planning_request()).unwrap(), plan);
    let stats = offline.cache_stats();
    assert_eq!((stats.hits, stats.misses), (2, 0));
    assert_eq!(server.received().len(), 2, "the replay asked no server");

    // Another image is another request: not in the cache, and the server is gone.
    let mut other = grouping_request();
    other.image_png = Some([PNG, b"trailing"].concat());
    assert!(matches!(
        offline.group_grasps(&other),
        Err(ReasonerError::Unavailable { .. })
    ));
    // So is another model.
    let other_model = OpenAiReasoner::new(
        OpenAiConfig {
            model: "another-model".into(),
            max_http_retries: 0,
            ..config(&dead_base_url())
        },
        Some(&cache_dir),
    )
    .unwrap();
    assert!(other_model.plan(&planning_request()).is_err());
    std::fs::remove_dir_all(&data).unwrap();
}

#[test]
fn tampered_cache_entries_are_ignored_and_reported() {
    let data = temp_dir("tamper");
    let cache_dir = data.join("reasoner-cache");
    let server = ChatServer::start(vec![
        reply("good_group_grasps"),
        reply("good_group_grasps"),
        reply("good_group_grasps"),
    ]);
    let r = OpenAiReasoner::new(config(&server.base_url), Some(&cache_dir)).unwrap();
    let grouping = r.group_grasps(&grouping_request()).unwrap();
    let entry = std::fs::read_dir(&cache_dir)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();

    // An answer edited to put grasp 1 in both groups: well-formed, but it fails `check`.
    let mut stored: Value =
        serde_json::from_str(&std::fs::read_to_string(&entry).unwrap()).unwrap();
    stored["answer"]["groups"][1]["members"] = serde_json::json!([1, 2]);
    std::fs::write(&entry, serde_json::to_string(&stored).unwrap()).unwrap();
    let again = OpenAiReasoner::new(config(&server.base_url), Some(&cache_dir)).unwrap();
    assert_eq!(again.group_grasps(&grouping_request()).unwrap(), grouping);
    let stats = again.cache_stats();
    assert_eq!((stats.hits, stats.misses, stats.stored), (0, 1, 1));
    assert_eq!(stats.rejected.len(), 1);
    assert!(
        stats.rejected[0].contains("grasp T1 is in 2 groups"),
        "{:?}",
        stats.rejected
    );
    assert_eq!(server.received().len(), 2, "asked the server again");

    // A truncated file is ignored the same way; the fresh answer replaces it.
    let text = std::fs::read_to_string(&entry).unwrap();
    std::fs::write(&entry, &text[..text.len() / 2]).unwrap();
    let third = OpenAiReasoner::new(config(&server.base_url), Some(&cache_dir)).unwrap();
    assert_eq!(third.group_grasps(&grouping_request()).unwrap(), grouping);
    assert!(third.cache_stats().rejected[0].contains("not a cache entry"));
    assert_eq!(server.received().len(), 3);
    let replay = OpenAiReasoner::new(config(&dead_base_url()), Some(&cache_dir)).unwrap();
    assert_eq!(replay.group_grasps(&grouping_request()).unwrap(), grouping);
    std::fs::remove_dir_all(&data).unwrap();
}

#[test]
fn cache_off_writes_nothing() {
    let data = temp_dir("off");
    let cache_dir = data.join("reasoner-cache");
    let server = ChatServer::start(vec![reply("good_plan"), reply("good_plan")]);
    let r = OpenAiReasoner::new(
        OpenAiConfig {
            cache: false,
            ..config(&server.base_url)
        },
        Some(&cache_dir),
    )
    .unwrap();
    r.plan(&planning_request()).unwrap();
    r.plan(&planning_request()).unwrap();
    assert_eq!(server.received().len(), 2, "every call asks the server");
    assert!(!cache_dir.exists());
}

#[test]
fn answers_that_break_the_request_are_refused() {
    // The recorded plan names `cup` and `plate`; a scene without a plate makes it invalid.
    let server = ChatServer::start(vec![reply("good_plan"); 3]);
    let mut request = planning_request();
    request.scene.retain(|d| d.label != "plate");
    let e = without_cache(&server).plan(&request).unwrap_err();
    match e {
        ReasonerError::InvalidAnswer { reason, .. } => {
            assert!(reason.contains("plate is not in the scene"), "{reason}")
        }
        other => panic!("{other:?}"),
    }
    // Task objects must come from the detections.
    let server = ChatServer::start(vec![reply("good_recognize_task"); 3]);
    let mut request = task_request();
    request.detections[1].label = "tray".into();
    assert!(matches!(
        without_cache(&server).recognize_task(&request),
        Err(ReasonerError::InvalidAnswer { .. })
    ));
}
