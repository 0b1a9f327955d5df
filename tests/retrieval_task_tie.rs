//! Retrieval among skills of several tasks: two "grasp the brush" skills on the same objects,
//! learned for a sweep and for a spread, tie on the subtask text and on the objects; the one
//! learned for the task asked for is chosen.

use std::collections::BTreeMap;

use nalgebra::Isometry3;

use fmimic_cloud::reasoner::OfflineReasoner;
use fmimic_edge::adapter::SceneObject;
use fmimic_edge::executor::{RetrievalParams, SkillRecord, retrieve_skill};
use fmimic_shared::model::{
    ObjectProperties, Phase, SemanticConstraint, SkillContent, SkillStatus,
};

fn brush() -> ObjectProperties {
    ObjectProperties {
        name: "brush".into(),
        category: "brush".into(),
        bbox_size_m: [0.07, 0.024, 0.06],
        object_from_bbox: Isometry3::translation(0.0, 0.0, 0.03),
        mesh: None,
        perceived_symmetry: None,
    }
}

fn grasp(skill_id: &str, task: &str) -> SkillRecord {
    SkillRecord {
        skill_id: skill_id.into(),
        version: 1,
        status: SkillStatus::Published,
        content: SkillContent {
            task_text: task.into(),
            subtask_text: "grasp the brush".into(),
            phase: Phase::Grasp,
            master: brush(),
            slave: ObjectProperties {
                name: "gripper".into(),
                category: "gripper".into(),
                bbox_size_m: [0.02, 0.08, 0.05],
                object_from_bbox: Isometry3::identity(),
                mesh: None,
                perceived_symmetry: None,
            },
            keypoint_frames: vec![],
            demo_waypoints: vec![],
            semantic: SemanticConstraint {
                text: "grasp the brush by its post".into(),
                groups: vec![],
            },
            grasp_regions: vec![],
            program: None,
            high_precision: false,
            source_demos: vec![],
            release_after: false,
            reproduction_error_m: None,
            program_error: None,
            open_width_m: None,
            symmetries: BTreeMap::new(),
            mating_turns: BTreeMap::new(),
            gathered: vec![],
            goal: None,
        },
    }
}

#[test]
fn of_two_equal_skills_the_one_learned_for_the_task_asked_for_is_retrieved() {
    // The spread's skill sorts first by id, so a plain tie would give it to both tasks.
    let skills = vec![
        grasp(
            "spread-the-sauce-on-the-pizza.0-grasp-the-brush",
            "spread the sauce on the pizza",
        ),
        grasp(
            "sweep-the-crumbs-into-the-dustpan-area.0-grasp-the-brush",
            "sweep the crumbs into the dustpan area",
        ),
    ];
    let scene = vec![SceneObject {
        name: "brush".into(),
        world_from_object: Isometry3::identity(),
        properties: None,
        symmetry_turn_rad: 0.0,
    }];
    let reasoner = OfflineReasoner::default();
    let params = RetrievalParams::default();
    for (instruction, want) in [
        ("sweep the crumbs into the dustpan area", "sweep-the-crumbs"),
        ("spread the sauce on the pizza", "spread-the-sauce"),
    ] {
        let r = retrieve_skill(
            "grasp the brush",
            instruction,
            &scene,
            &skills,
            None,
            &reasoner,
            &params,
        )
        .unwrap();
        assert!(
            r.skill.skill_id.starts_with(want),
            "{instruction}: {}",
            r.skill.skill_id
        );
    }
}
