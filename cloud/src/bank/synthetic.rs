//! Synthetic skills for benchmarks, crash tests and demos of the bank: task texts from the
//! sim task suite's families with random objects, box meshes, random keypoint frames and
//! waypoints. Deterministic in (seed, index). Not learned from anything: never publish them.

use fmimic_shared::model::{
    ContentHash, GraspRegion, KeypointFrame, ObjectMesh, ObjectProperties, Phase, ProgramLanguage,
    SemanticConstraint, SkillContent, SkillProgram, Waypoint,
};
use fmimic_shared::validate::SCHEMA_VERSION;
use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A skill ready for [`super::Bank::insert_skill`].
#[derive(Debug, Clone)]
pub struct SyntheticSkill {
    pub skill_id: String,
    pub content: SkillContent,
    pub meshes: Vec<ObjectMesh>,
}

const COLOURS: &[&str] = &[
    "red", "blue", "green", "yellow", "white", "black", "small", "large",
];
const HOLDABLE: &[&str] = &[
    "cup", "mug", "block", "banana", "apple", "bottle", "lid", "spoon",
];
const CONTAINERS: &[&str] = &["bowl", "plate", "tray", "box", "basket", "saucepan"];
const ARTICULATED: &[&str] = &["drawer", "door", "microwave", "oven", "cabinet"];
const SHAPES: &[&str] = &[
    "star",
    "round",
    "oval",
    "hexagon",
    "arch",
    "rectangle",
    "heart",
];

/// An axis-aligned box mesh of edge lengths `size_m`, centred on the object origin.
pub fn box_mesh(size_m: [f64; 3]) -> ObjectMesh {
    let [hx, hy, hz] = size_m.map(|s| s / 2.0);
    let vertices = (0..8)
        .map(|i| {
            [
                if i & 1 == 0 { -hx } else { hx },
                if i & 2 == 0 { -hy } else { hy },
                if i & 4 == 0 { -hz } else { hz },
            ]
        })
        .collect();
    let triangles = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    ObjectMesh {
        schema_version: SCHEMA_VERSION,
        vertices,
        triangles,
    }
}

fn pick<'a>(rng: &mut ChaCha8Rng, list: &[&'a str]) -> &'a str {
    list[rng.random_range(0..list.len())]
}

fn random_pose(rng: &mut ChaCha8Rng, reach_m: f64) -> Isometry3<f64> {
    Isometry3::new(
        Vector3::from_fn(|_, _| rng.random_range(-reach_m..reach_m)),
        Vector3::from_fn(|_, _| rng.random_range(-0.5..0.5)),
    )
}

fn object(rng: &mut ChaCha8Rng, name: &str, mesh: Option<&ObjectMesh>) -> ObjectProperties {
    let bbox_size_m = [0.0; 3].map(|_: f64| rng.random_range(0.03..0.4));
    ObjectProperties {
        name: name.replace(' ', "_"),
        category: name.rsplit(' ').next().unwrap_or(name).to_owned(),
        bbox_size_m,
        object_from_bbox: random_pose(rng, 0.02),
        mesh: mesh.map(ObjectMesh::content_hash),
        perceived_symmetry: None,
    }
}

/// The synthetic skill number `index` of the series `seed`.
pub fn generate(seed: u64, index: u64) -> SyntheticSkill {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index);
    let a = format!("{} {}", pick(&mut rng, COLOURS), pick(&mut rng, HOLDABLE));
    let b = format!("{} {}", pick(&mut rng, COLOURS), pick(&mut rng, CONTAINERS));
    let (task, subtask, phase, master, slave) = match rng.random_range(0..7) {
        0 => (
            format!("pick up the {a}"),
            format!("grasp the {a}"),
            Phase::Grasp,
            a.clone(),
            "gripper".to_owned(),
        ),
        1 => {
            let o = pick(&mut rng, ARTICULATED);
            (
                format!("open the {o}"),
                format!("pull the {o} handle to open the {o}"),
                Phase::Manipulation,
                o.to_owned(),
                "gripper".to_owned(),
            )
        }
        2 => (
            format!("put the {a} in the {b}"),
            format!("place the {a} into the {b}"),
            Phase::Manipulation,
            b.clone(),
            a.clone(),
        ),
        3 => (
            format!("pour water from the {a} into the {b}"),
            format!("tilt the {a} over the {b} to pour"),
            Phase::Manipulation,
            b.clone(),
            a.clone(),
        ),
        4 => {
            let s = pick(&mut rng, SHAPES);
            (
                format!("insert the {s} peg into the hole"),
                format!("push the {s} peg down into the {s} hole"),
                Phase::Manipulation,
                format!("{s} hole"),
                format!("{s} peg"),
            )
        }
        5 => (
            format!("sweep the table with the {a}"),
            format!("move the {a} across the table in strokes"),
            Phase::Manipulation,
            "table".to_owned(),
            a.clone(),
        ),
        _ => (
            "press the button".to_owned(),
            format!("press the {} button down", pick(&mut rng, COLOURS)),
            Phase::Manipulation,
            "button".to_owned(),
            "gripper".to_owned(),
        ),
    };
    let master_mesh = box_mesh([0.0; 3].map(|_: f64| rng.random_range(0.03..0.4)));
    let master = object(&mut rng, &master, Some(&master_mesh));
    let slave = object(&mut rng, &slave, None);
    let keypoint_frames = (0..rng.random_range(1..3u32))
        .map(|i| KeypointFrame {
            index: i,
            object: if i == 0 {
                master.name.clone()
            } else {
                slave.name.clone()
            },
            object_from_keypoint: random_pose(&mut rng, 0.1),
        })
        .collect();
    let demo_waypoints = (0..rng.random_range(1..4))
        .map(|_| {
            (0..rng.random_range(5..30))
                .map(|k| Waypoint {
                    t_s: f64::from(k) * 0.1,
                    master_keypoint_from_slave_keypoint: random_pose(&mut rng, 0.3),
                })
                .collect()
        })
        .collect();
    let grasp_regions = if phase == Phase::Grasp {
        vec![GraspRegion {
            group: 0,
            part: "body".into(),
            object_from_region: random_pose(&mut rng, 0.05),
            translation_bounds_m: [[-0.01, 0.01], [-0.02, 0.02], [0.0, 0.0]],
            rotation_bounds_rad: [[0.0, 0.0], [0.0, 0.0], [-0.3, 0.3]],
            region_from_grasp: Isometry3::identity(),
        }]
    } else {
        Vec::new()
    };
    let program = (phase == Phase::Manipulation).then(|| SkillProgram {
        language: ProgramLanguage::Rhai,
        source: "[waypoint(0.0, pose(0.0, 0.0, 0.0))]".into(),
        family: "synthetic".into(),
    });
    let content = SkillContent {
        task_text: task,
        semantic: SemanticConstraint {
            text: format!(
                "keep the {} steady relative to the {}",
                slave.name, master.name
            ),
            groups: vec!["body".into()],
        },
        subtask_text: subtask,
        phase,
        master,
        slave,
        keypoint_frames,
        demo_waypoints,
        grasp_regions,
        program,
        high_precision: rng.random_bool(0.2),
        source_demos: vec![ContentHash::of(&(seed, index, "synthetic demo"))],
        release_after: phase == Phase::Manipulation,
        reproduction_error_m: None,
        program_error: None,
        open_width_m: None,
        symmetries: Default::default(),
        mating_turns: Default::default(),
        gathered: Vec::new(),
        goal: None,
    };
    SyntheticSkill {
        skill_id: format!("synth-{seed}-{index}"),
        content,
        meshes: vec![master_mesh],
    }
}
