//! One filled-in example of every message type, and [`AnyMessage`] to handle a message whose
//! type is known only by name (interop tests with the Python side, wire debugging).

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Vector3};

use super::codec::{Message, ProtocolError, decode, encode};
use super::messages::bank::*;
use super::messages::learn::*;
use super::messages::robot::*;
use super::messages::sim::*;
use crate::model::*;
use crate::validate::SCHEMA_VERSION;

macro_rules! any_message {
    ($($ty:ident),* $(,)?) => {
        /// A message of any protocol type.
        // Messages are handled one at a time, not stored in bulk: size differences do not matter.
        #[allow(clippy::large_enum_variant)]
        #[derive(Debug, Clone, PartialEq)]
        pub enum AnyMessage { $($ty($ty)),* }

        impl AnyMessage {
            /// Every message type name.
            pub const NAMES: &'static [&'static str] = &[$(<$ty as Message>::NAME),*];

            pub fn name(&self) -> &'static str {
                match self { $(AnyMessage::$ty(_) => <$ty as Message>::NAME),* }
            }

            pub fn encode(&self) -> Result<Vec<u8>, ProtocolError> {
                match self { $(AnyMessage::$ty(m) => encode(m)),* }
            }

            /// Decodes `bytes` as the message type called `name`; `None` for an unknown name.
            pub fn decode(name: &str, bytes: &[u8]) -> Option<Result<Self, ProtocolError>> {
                $(if name == <$ty as Message>::NAME {
                    return Some(decode::<$ty>(bytes).map(AnyMessage::$ty));
                })*
                None
            }

            /// The message as JSON (poses readable), for people and logs.
            pub fn to_json(&self) -> serde_json::Result<serde_json::Value> {
                match self { $(AnyMessage::$ty(m) => serde_json::to_value(m)),* }
            }
        }
    };
}

any_message!(
    RobotRequest,
    RobotReply,
    RobotState,
    Skill,
    Plan,
    RunReport,
    RetrievalRequest,
    RetrievalResponse,
    BankEvent,
    LearnRequest,
    LearnChunk,
    LearnProgress,
    SimResetRequest,
    SimResetReply,
    RolloutRequest,
    RolloutReply,
);

fn pose(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::new(Vector3::new(x, y, z), Vector3::new(0.1, -0.05, yaw))
}

fn cup() -> ObjectProperties {
    ObjectProperties {
        name: "cup".into(),
        category: "cup".into(),
        bbox_size_m: [0.08, 0.08, 0.1],
        object_from_bbox: pose(0.0, 0.0, 0.05, 0.0),
        mesh: Some(ContentHash::of_bytes(b"cup mesh")),
        perceived_symmetry: None,
    }
}

fn observation() -> Observation {
    Observation {
        time_s: 1.25,
        objects: vec![ObservedObject {
            name: "cup".into(),
            world_from_object: pose(0.5, 0.1, 0.02, 0.7),
        }],
        gripper: GripperState {
            world_from_gripper: pose(0.4, 0.0, 0.3, -0.2),
            width_m: 0.04,
            finger_force_n: [1.5, 1.25],
            wrist_force_n: [0.1, -0.2, 3.0],
            wrist_torque_nm: [0.0, 0.01, -0.02],
            in_contact: true,
        },
    }
}

fn skill() -> Skill {
    let content = SkillContent {
        task_text: "pour the water into the bowl".into(),
        subtask_text: "pour from the cup into the bowl".into(),
        phase: Phase::Manipulation,
        master: cup(),
        slave: ObjectProperties {
            name: "bowl".into(),
            category: "bowl".into(),
            mesh: None,
            ..cup()
        },
        keypoint_frames: vec![KeypointFrame {
            index: 0,
            object: "cup".into(),
            object_from_keypoint: pose(0.0, 0.04, 0.1, 0.0),
        }],
        demo_waypoints: vec![vec![
            Waypoint {
                t_s: 0.0,
                master_keypoint_from_slave_keypoint: pose(0.0, 0.0, 0.1, 0.0),
            },
            Waypoint {
                t_s: 0.5,
                master_keypoint_from_slave_keypoint: pose(0.0, 0.0, 0.05, 0.3),
            },
        ]],
        semantic: SemanticConstraint {
            text: "tilt the cup over the bowl".into(),
            groups: vec!["rim".into()],
        },
        grasp_regions: vec![GraspRegion {
            group: 0,
            part: "handle".into(),
            object_from_region: pose(0.05, 0.0, 0.05, 0.0),
            region_from_grasp: pose(0.0, 0.0, 0.01, 0.0),
            translation_bounds_m: [[-0.01, 0.01], [0.0, 0.0], [-0.02, 0.02]],
            rotation_bounds_rad: [[0.0, 0.0], [-0.2, 0.2], [0.0, 0.0]],
        }],
        program: Some(SkillProgram {
            language: ProgramLanguage::Starlark,
            source: "def f_s(p):\n    return []\n".into(),
            family: "rotation_about_axis".into(),
        }),
        high_precision: false,
        source_demos: vec![ContentHash::of_bytes(b"demo")],
        release_after: true,
        reproduction_error_m: Some(0.0012),
        program_error: None,
        open_width_m: None,
        symmetries: Default::default(),
        mating_turns: BTreeMap::new(),
        gathered: Vec::new(),
        goal: None,
    };
    let mut s = Skill::new_candidate("pour_cup_to_bowl".into(), 2, 1_700_000_000_000, content);
    s.validation = Some(ValidationSummary {
        episodes: 100,
        successes: 93,
        first_seed: 1000,
        backend: "mjx-gpu".into(),
    });
    s
}

/// One example of every message type, in [`AnyMessage::NAMES`] order.
pub fn all() -> Vec<AnyMessage> {
    let hash = ContentHash::of_bytes(b"x");
    vec![
        AnyMessage::RobotRequest(RobotRequest {
            schema_version: SCHEMA_VERSION,
            request_id: 7,
            command: RobotCommand::MoveTo {
                world_from_gripper: pose(0.4, 0.1, 0.2, 1.0),
                max_linear_speed_m_s: 0.25,
                max_angular_speed_rad_s: 1.0,
            },
        }),
        AnyMessage::RobotReply(RobotReply {
            schema_version: SCHEMA_VERSION,
            request_id: 7,
            response: RobotResponse::Motion {
                reached: true,
                in_contact: false,
                observation: observation(),
            },
        }),
        AnyMessage::RobotState(RobotState {
            schema_version: SCHEMA_VERSION,
            robot: "r1".into(),
            observation: observation(),
        }),
        AnyMessage::Skill(skill()),
        AnyMessage::Plan(Plan::new(
            "plan-fruit".into(),
            "put the fruit on the plate".into(),
            vec![
                TaskObject {
                    name: "apple".into(),
                    relations: vec![Relation {
                        kind: RelationKind::Near,
                        other: "plate".into(),
                    }],
                },
                TaskObject {
                    name: "plate".into(),
                    relations: vec![],
                },
            ],
            vec![
                "grasp the apple".into(),
                "place the apple on the plate".into(),
            ],
        )),
        AnyMessage::RunReport(RunReport {
            schema_version: SCHEMA_VERSION,
            run_id: "run-42".into(),
            robot: "r1".into(),
            task_text: "put the fruit on the plate".into(),
            started_unix_ms: 1_700_000_000_123,
            duration_s: 12.5,
            outcome: RunOutcome::Failure {
                reason: "apple slipped".into(),
            },
            subtasks: vec![SubtaskReport {
                subtask_text: "grasp the apple".into(),
                skill_id: "grasp_apple".into(),
                skill_version: 1,
                outcome: RunOutcome::Success,
                corrections: 1,
            }],
            step_timings_s: BTreeMap::from([
                ("plan".to_owned(), 0.25),
                ("execute".to_owned(), 11.0),
            ]),
            log: Some(hash.clone()),
            sim_success: None,
        }),
        AnyMessage::RetrievalRequest(RetrievalRequest {
            schema_version: SCHEMA_VERSION,
            request_id: 9,
            task_text: "pour the water into the bowl".into(),
            subtask_text: "pour from the cup".into(),
            phase: Some(Phase::Manipulation),
            master: Some(cup()),
            slave: None,
            top_text: 10,
            top_semantic: 4,
        }),
        AnyMessage::RetrievalResponse(RetrievalResponse {
            schema_version: SCHEMA_VERSION,
            request_id: 9,
            ranked: vec![RankedSkill {
                skill_id: "pour_cup_to_bowl".into(),
                version: 2,
                content_hash: hash.clone(),
                text_score: 0.875,
                shape_score: 0.5,
            }],
        }),
        AnyMessage::BankEvent(BankEvent {
            schema_version: SCHEMA_VERSION,
            seq: 12,
            kind: BankEventKind::Published,
            skill_id: "pour_cup_to_bowl".into(),
            version: 2,
            content_hash: hash.clone(),
            unix_ms: 1_700_000_000_999,
        }),
        AnyMessage::LearnRequest(LearnRequest {
            schema_version: SCHEMA_VERSION,
            job_id: "job-1".into(),
            task_text: None,
            demos: vec![
                DemoSource::Path {
                    path: "/data/demos/a.mcap".into(),
                },
                DemoSource::Chunked {
                    name: "b.mcap".into(),
                    total_bytes: 10,
                    chunk_count: 1,
                    content_hash: hash.clone(),
                },
            ],
        }),
        AnyMessage::LearnChunk(LearnChunk {
            schema_version: SCHEMA_VERSION,
            job_id: "job-1".into(),
            demo_index: 1,
            chunk_index: 0,
            data: vec![0, 1, 2, 253, 254, 255],
        }),
        AnyMessage::LearnProgress(LearnProgress {
            schema_version: SCHEMA_VERSION,
            job_id: "job-1".into(),
            stage: "interaction_estimation".into(),
            fraction: 0.5,
            state: JobState::Done {
                skill_ids: vec!["pour_cup_to_bowl".into()],
            },
        }),
        AnyMessage::SimResetRequest(SimResetRequest {
            schema_version: SCHEMA_VERSION,
            job_id: "val-3".into(),
            task: "pick_up_cup".into(),
            variant: Variant::Unseen,
            seeds: vec![1, 2, u64::MAX],
            noise_translation_m: 0.005,
            noise_rotation_rad: 0.035,
        }),
        AnyMessage::SimResetReply(SimResetReply {
            schema_version: SCHEMA_VERSION,
            job_id: "val-3".into(),
            scenes: vec![observation()],
        }),
        AnyMessage::RolloutRequest(RolloutRequest {
            schema_version: SCHEMA_VERSION,
            job_id: "val-3".into(),
            task: "pick_up_cup".into(),
            variant: Variant::Seen,
            trajectories: vec![RolloutTrajectory {
                seed: 1,
                dt_s: 0.02,
                world_from_gripper: vec![pose(0.4, 0.0, 0.3, 0.0), pose(0.5, 0.1, 0.05, 0.4)],
                gripper_width_m: PackedF64(vec![0.08, 0.0]),
            }],
        }),
        AnyMessage::RolloutReply(RolloutReply {
            schema_version: SCHEMA_VERSION,
            job_id: "val-3".into(),
            successes: vec![true, false],
            backend: "mujoco-cpu".into(),
            wall_s: 3.5,
        }),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::validate::ValidationError;

    #[test]
    fn samples_cover_every_type_and_round_trip() {
        let samples = all();
        let names: Vec<_> = samples.iter().map(AnyMessage::name).collect();
        assert_eq!(names, AnyMessage::NAMES);
        for m in samples {
            let bytes = m.encode().unwrap();
            let back = AnyMessage::decode(m.name(), &bytes).unwrap().unwrap();
            assert_eq!(back, m, "{}", m.name());
            m.to_json().unwrap();
        }
    }

    fn cbor_value(m: &AnyMessage) -> ciborium::Value {
        ciborium::from_reader(m.encode().unwrap().as_slice()).unwrap()
    }

    fn reencode(v: &ciborium::Value) -> Vec<u8> {
        let mut b = Vec::new();
        ciborium::into_writer(v, &mut b).unwrap();
        b
    }

    fn set_field(v: &mut ciborium::Value, key: &str, new: ciborium::Value) {
        for (k, val) in v.as_map_mut().unwrap() {
            if k.as_text() == Some(key) {
                *val = new;
                return;
            }
        }
        panic!("no field {key}");
    }

    #[test]
    fn wrong_version_is_refused() {
        for m in all().iter().filter(|m| m.name() != "Skill") {
            let mut v = cbor_value(m);
            set_field(
                &mut v,
                "schema_version",
                ciborium::Value::Integer(99.into()),
            );
            match AnyMessage::decode(m.name(), &reencode(&v)).unwrap() {
                Err(ProtocolError::Invalid {
                    source: ValidationError::WrongVersion { found: 99, .. },
                    ..
                }) => {}
                other => panic!("{}: {other:?}", m.name()),
            }
        }
    }

    #[test]
    fn nan_pose_is_refused() {
        let mut req = match &all()[0] {
            AnyMessage::RobotRequest(r) => r.clone(),
            _ => unreachable!(),
        };
        if let RobotCommand::MoveTo {
            world_from_gripper, ..
        } = &mut req.command
        {
            world_from_gripper.translation.vector.x = f64::NAN;
        }
        assert!(matches!(encode(&req), Err(ProtocolError::Invalid { .. })));
        // Bypass encode's own check: a foreign sender writes the NaN anyway.
        let mut bytes = Vec::new();
        ciborium::into_writer(&req, &mut bytes).unwrap();
        let e = decode::<RobotRequest>(&bytes).unwrap_err();
        assert!(e.to_string().contains("command.world_from_gripper"), "{e}");
    }

    #[test]
    fn unknown_enum_value_and_unknown_field_are_refused() {
        let mut v = cbor_value(&all()[12]); // SimResetRequest
        set_field(&mut v, "variant", ciborium::Value::Text("sideways".into()));
        assert!(matches!(
            decode::<SimResetRequest>(&reencode(&v)),
            Err(ProtocolError::Decode { .. })
        ));

        let mut v = cbor_value(&all()[12]);
        v.as_map_mut().unwrap().push((
            ciborium::Value::Text("extra".into()),
            ciborium::Value::Bool(true),
        ));
        assert!(matches!(
            decode::<SimResetRequest>(&reencode(&v)),
            Err(ProtocolError::Decode { .. })
        ));
    }

    #[test]
    fn garbage_truncated_and_oversized_input_is_refused() {
        for bytes in [&b""[..], b"\xff\xff\xff", b"hello world", &[0xbf; 1000][..]] {
            assert!(decode::<RobotRequest>(bytes).is_err());
        }
        let good = all()[3].encode().unwrap();
        for cut in [1, good.len() / 2, good.len() - 1] {
            assert!(decode::<Skill>(&good[..cut]).is_err());
        }
        // A byte-string header claiming 2^62 bytes must not allocate them.
        let mut huge = vec![0xa1, 0x64];
        huge.extend_from_slice(b"data");
        huge.extend_from_slice(&[0x5b, 0x40, 0, 0, 0, 0, 0, 0, 0]);
        assert!(decode::<LearnChunk>(&huge).is_err());
        let big = vec![0u8; crate::protocol::MAX_MESSAGE_BYTES + 1];
        assert!(matches!(
            decode::<LearnChunk>(&big),
            Err(ProtocolError::TooLarge { .. })
        ));
    }

    #[test]
    fn absurd_sizes_and_names_are_refused() {
        let mut req = match &all()[12] {
            AnyMessage::SimResetRequest(r) => r.clone(),
            _ => unreachable!(),
        };
        req.seeds = vec![0; super::MAX_BATCH + 1];
        assert!(encode(&req).is_err());
        req.seeds = vec![1];
        req.task = "../../etc".into();
        assert!(encode(&req).is_err());
    }

    #[test]
    fn tampered_skill_hash_is_refused() {
        let mut s = skill();
        s.content.subtask_text.push('!');
        let e = encode(&s).unwrap_err();
        assert!(e.to_string().contains("content_hash"), "{e}");
    }
}
