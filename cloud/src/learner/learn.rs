//! Learning a task from its grounded demos: the first demo's segments define the skills
//! (matched in order by phase, master and slave in the other demos), every segment is turned
//! into keypoints and waypoints, constraints are learned, and the skills and the task's plan
//! (T_t → T_τ) come out ready for the knowledge bank. Several demos of one task merge into one
//! skill per segment.

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::Isometry3;

use fmimic_shared::model::{
    GroundedDemo, KeypointFrame, ObjectMesh, ObjectProperties, Phase, Plan, Segment, SkillContent,
    SubtaskGoal, Symmetry,
};
use fmimic_shared::reasoner::{GraspGroupingRequest, Reasoner, ReasonerError};
use fmimic_shared::validate::Validate;

use super::LearnError;
use super::grasp_constraints::grasp_region;
use super::grasp_opening::grasp_opening_m;
use super::grasp_seating::seated;
use super::hand_opening::OpeningTrack;
use super::held_object::prepare_demo;
use super::keypoint_waypoint_extraction::{
    ExtractionParams, GraspInteraction, SegmentView, grasp_interaction, held_motion,
    manipulation_keypoints, manipulation_waypoints,
};
use super::manipulation_constraints::{
    ManipulationDemo, ProgramCheckParams, learn_manipulation_constraints,
};
use super::object_properties::{gripper_properties, properties};
use super::object_symmetry::{
    common_symmetry, model_flip, model_symmetry, model_yaw_copies, model_yaw_copy,
};
use super::reach::{ReachParams, with_reach_segment};
use super::subtask_goal::manipulation_goal;
use super::symmetric_turn::{
    align_copies, align_to_first, lone_half_turn, mating_turn, turns_about_z,
};
use crate::grounding::ObjectModel;
use crate::reasoner::offline::{mentions, release_gap_frames};

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LearnerParams {
    pub extraction: ExtractionParams,
    pub program: ProgramCheckParams,
}

/// One grounded demo with the object models it was grounded with.
#[derive(Debug, Clone, Copy)]
pub struct DemoInput<'a> {
    pub demo: &'a GroundedDemo,
    pub models: &'a BTreeMap<String, ObjectModel>,
    /// The demonstrator entity (`gripper`, `hand`).
    pub hand: &'a str,
    /// The demonstrator's finger opening, when the recording gives it: held objects are let
    /// go where the fingers open.
    pub opening: Option<&'a OpeningTrack>,
}

/// A learned skill, before the bank gives it a version.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedSkill {
    pub skill_id: String,
    pub content: SkillContent,
    pub meshes: Vec<ObjectMesh>,
    pub demos_used: usize,
    /// Reasoner rounds the manipulation program took (0 for a grasp).
    pub program_attempts: usize,
    /// Each demo's reproduction error of the program (m); empty without one.
    pub reproduction_errors_m: Vec<f64>,
    /// Demos (0-based) the program does not reproduce, left out by the consensus.
    pub outlier_demos: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct LearnedTask {
    pub plan: Plan,
    pub skills: Vec<LearnedSkill>,
    pub timing_s: f64,
}

/// A key-safe slug: lowercase words joined by `-`.
pub fn skill_slug(text: &str) -> String {
    let mut out = String::new();
    for c in text.to_lowercase().chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c);
        } else if !out.ends_with('-') && !out.is_empty() {
            out.push('-');
        }
    }
    out.trim_end_matches('-').chars().take(60).collect()
}

/// The segments of `demo` matching those of the first demo in order, by phase and roles.
fn match_segments<'a>(first: &[Segment], demo: &'a GroundedDemo) -> Vec<Option<&'a Segment>> {
    let mut next = 0;
    first
        .iter()
        .map(|s| {
            let found = demo.segments[next..]
                .iter()
                .position(|o| (o.phase, &o.master, &o.slave) == (s.phase, &s.master, &s.slave))
                .map(|k| next + k);
            found.map(|k| {
                next = k + 1;
                &demo.segments[k]
            })
        })
        .collect()
}

struct Objects {
    properties: Vec<BTreeMap<String, ObjectProperties>>,
    meshes: BTreeMap<String, ObjectMesh>,
}

impl Objects {
    fn of(demos: &[DemoInput<'_>]) -> Self {
        let mut meshes = BTreeMap::new();
        let properties = demos
            .iter()
            .map(|d| {
                d.models
                    .iter()
                    .map(|(name, model)| {
                        let (p, mesh) = properties(model);
                        meshes.insert(mesh.content_hash().to_string(), mesh);
                        (name.clone(), p)
                    })
                    .collect()
            })
            .collect();
        Self { properties, meshes }
    }

    fn get(&self, demo: usize, name: &str, hand: &str) -> Result<ObjectProperties, LearnError> {
        if name == hand {
            return Ok(gripper_properties(hand));
        }
        self.properties[demo]
            .get(name)
            .cloned()
            .ok_or_else(|| LearnError::MissingModel {
                demo,
                object: name.to_owned(),
            })
    }

    fn meshes_of(&self, props: &[&ObjectProperties]) -> Vec<ObjectMesh> {
        props
            .iter()
            .filter_map(|p| p.mesh.as_ref())
            .filter_map(|h| self.meshes.get(&h.to_string()).cloned())
            .collect()
    }
}

/// Whether the demonstrator let go after the interaction that held until `grasp_end`.
fn releases(demo: &GroundedDemo, grasp_end: u32) -> bool {
    let gap = release_gap_frames(demo.fps) as u32;
    u64::from(grasp_end + gap) < demo.frames.saturating_sub(1)
}

/// Whether the demonstrator lets go of the tool of the manipulation `segment` after it: the
/// grasp holding the tool ends, the recording goes on past it, and no other manipulation with
/// the tool comes before.
fn releases_tool(demo: &GroundedDemo, segment: &Segment) -> bool {
    let grasp_end = demo
        .segments
        .iter()
        .filter(|s| s.phase == Phase::Grasp && s.master == segment.slave)
        .filter(|s| s.begin_frame <= segment.end_frame)
        .map(|s| s.end_frame)
        .max()
        .unwrap_or(segment.end_frame);
    // Another manipulation with the tool before the grasp ends comes first (a second stroke).
    let used_again = demo.segments.iter().any(|s| {
        s.phase == Phase::Manipulation
            && s.slave == segment.slave
            && s.begin_frame > segment.end_frame
            && s.begin_frame <= grasp_end
    });
    !used_again && releases(demo, grasp_end)
}

/// The symmetric objects among a demo's models.
fn symmetries(models: &BTreeMap<String, ObjectModel>) -> Vec<(String, Symmetry)> {
    models
        .iter()
        .filter_map(|(name, m)| model_symmetry(&m.points_in_object).map(|s| (name.clone(), s)))
        .collect()
}

/// The models among a demo's that may be tracked upside down, with their flip.
fn flips(models: &BTreeMap<String, ObjectModel>) -> Vec<(String, Isometry3<f64>)> {
    models
        .iter()
        .filter_map(|(name, m)| model_flip(&m.points_in_object).map(|f| (name.clone(), f)))
        .collect()
}

pub fn learn(
    demos: &[DemoInput<'_>],
    reasoner: &dyn Reasoner,
    params: &LearnerParams,
) -> Result<LearnedTask, LearnError> {
    let started = Instant::now();
    // Each demo's tracks are made canonical under its own models' symmetries (the tracker may
    // have returned any of the equal poses of a symmetric model); the skill keeps, per object,
    // the turns every demo's model of it keeps (none when some demo's model has none): those
    // are the only turns it may take the object's pose modulo on a scene it has not seen.
    let per_demo: Vec<Vec<(String, Symmetry)>> =
        demos.iter().map(|d| symmetries(d.models)).collect();
    let common: Vec<(String, Symmetry)> = per_demo
        .first()
        .map(|first| {
            first
                .iter()
                .filter_map(|(name, s)| {
                    per_demo[1..]
                        .iter()
                        .try_fold(s.clone(), |shared, other| {
                            let theirs = other.iter().find(|(n, _)| n == name)?;
                            common_symmetry(&shared, &theirs.1)
                        })
                        .map(|s| (name.clone(), s))
                })
                .collect()
        })
        .unwrap_or_default();
    let flips: Vec<Vec<(String, Isometry3<f64>)>> = demos.iter().map(|d| flips(d.models)).collect();
    // Demos without contact that end with the hand at rest on an object: one reach segment.
    let reached: Vec<Option<GroundedDemo>> = demos
        .iter()
        .map(|d| with_reach_segment(d.demo, d.hand, &ReachParams::default()))
        .collect();
    let prepared: Vec<GroundedDemo> = demos
        .iter()
        .zip(&reached)
        .zip(per_demo.iter().zip(&flips))
        .enumerate()
        .map(|(i, ((d, r), (s, f)))| {
            let demo = r.as_ref().unwrap_or(d.demo);
            prepare_demo(i, demo, d.hand, d.opening, s, f, &params.extraction)
        })
        .collect::<Result<_, _>>()?;
    let inputs: Vec<DemoInput<'_>> = demos
        .iter()
        .zip(&prepared)
        .map(|(d, demo)| DemoInput { demo, ..*d })
        .collect();
    let common: BTreeMap<String, Symmetry> = common.into_iter().collect();
    let mut learned = learn_prepared(&inputs, &common, reasoner, params)?;
    learned.timing_s = started.elapsed().as_secs_f64();
    Ok(learned)
}

fn learn_prepared(
    demos: &[DemoInput<'_>],
    symmetric: &BTreeMap<String, Symmetry>,
    reasoner: &dyn Reasoner,
    params: &LearnerParams,
) -> Result<LearnedTask, LearnError> {
    let started = Instant::now();
    let first = demos.first().ok_or(LearnError::NoDemos)?;
    let symmetries_of = |names: &[&str]| -> BTreeMap<String, Symmetry> {
        names
            .iter()
            .filter_map(|n| symmetric.get(*n).map(|s| ((*n).to_owned(), s.clone())))
            .collect()
    };
    let task_text = first.demo.task_text.clone().unwrap_or_default();
    for (i, d) in demos.iter().enumerate().skip(1) {
        if d.demo.task_text != first.demo.task_text {
            return Err(LearnError::OtherTask {
                demo: i,
                found: d.demo.task_text.clone(),
                expected: first.demo.task_text.clone(),
            });
        }
    }
    let objects = Objects::of(demos);
    let matched: Vec<Vec<Option<&Segment>>> = demos
        .iter()
        .map(|d| match_segments(&first.demo.segments, d.demo))
        .collect();
    let task_slug = skill_slug(&task_text);
    let sources: Vec<_> = demos.iter().map(|d| d.demo.source.clone()).collect();
    let mut skills: Vec<LearnedSkill> = Vec::new();
    let ex = &params.extraction;
    // A manipulation done again within the task (the same text, phase and objects: the
    // sweep's second stroke) is one skill, learned from every occurrence in every demo; its
    // keypoint frames are the first occurrence's (one uniform set across the demos, paper
    // "Keypoint-waypoint extraction").
    let occurrence_of = repeated_manipulations(&first.demo.segments);
    let mut skill_of_segment: BTreeMap<usize, usize> = BTreeMap::new();

    for (i, segment) in first.demo.segments.iter().enumerate() {
        if let Some(&k) = skill_of_segment.get(&occurrence_of[i])
            && occurrence_of[i] != i
        {
            let mut again = skills[k].clone();
            again.content.release_after = releases_tool(first.demo, segment);
            again.skill_id = format!("{task_slug}.{}-{}", skills.len(), skill_slug(&segment.text));
            skills.push(again);
            continue;
        }
        // (demo index, view) of every demo that has this segment (or, for a repeated
        // manipulation, any occurrence of it: the first occurrences first).
        let occurrences: Vec<usize> = if occurrence_of[i] == i {
            (i..first.demo.segments.len())
                .filter(|&j| occurrence_of[j] == i)
                .collect()
        } else {
            // A repeat whose occurrences together fit no program: its own.
            vec![i]
        };
        let matched = &matched;
        let views_of = |occurrences: &[usize]| -> Vec<(usize, SegmentView<'_>)> {
            occurrences
                .iter()
                .flat_map(|&j| {
                    demos.iter().enumerate().filter_map(move |(d, input)| {
                        matched[d][j].map(|s| {
                            (
                                d,
                                SegmentView {
                                    demo_index: d,
                                    demo: input.demo,
                                    segment: s,
                                },
                            )
                        })
                    })
                })
                .collect()
        };
        let views = views_of(&occurrences);
        let id = |text: &str, k: usize| format!("{task_slug}.{k}-{}", skill_slug(text));
        match segment.phase {
            Phase::Grasp => {
                // Each demo's grasp seated for the robot's fingers on that demo's model.
                let grasps: Vec<(usize, GraspInteraction)> = views
                    .iter()
                    .map(|(d, v)| {
                        grasp_interaction(v, ex).map(|g| {
                            let g = match demos[*d].models.get(&segment.master) {
                                Some(m) => seated(g, &m.points_in_object.points).0,
                                None => g,
                            };
                            (*d, g)
                        })
                    })
                    .collect::<Result<_, _>>()?;
                let master = objects.get(0, &segment.master, first.hand)?;
                let frames: Vec<KeypointFrame> = grasps
                    .iter()
                    .map(|(d, g)| KeypointFrame {
                        index: *d as u32 + 1,
                        object: segment.master.clone(),
                        object_from_keypoint: g.object_from_gripper,
                    })
                    .collect();
                let request = GraspGroupingRequest {
                    subtask_text: segment.text.clone(),
                    object: master.clone(),
                    grasps: frames.clone(),
                    image_png: None,
                };
                let grouping = reasoner.group_grasps(&request)?;
                grouping
                    .check(&request)
                    .map_err(|e| ReasonerError::InvalidAnswer {
                        call: "grasp grouping",
                        reason: e.to_string(),
                    })?;
                let regions = grouping
                    .groups
                    .iter()
                    .enumerate()
                    .map(|(k, g)| grasp_region(g, k as u32, &frames, &master))
                    .collect::<Result<Vec<_>, _>>()?;
                let content = SkillContent {
                    task_text: task_text.clone(),
                    subtask_text: segment.text.clone(),
                    phase: Phase::Grasp,
                    master: master.clone(),
                    slave: gripper_properties(first.hand),
                    keypoint_frames: frames,
                    demo_waypoints: grasps.iter().map(|(_, g)| g.approach.clone()).collect(),
                    semantic: grouping.semantic,
                    grasp_regions: regions,
                    program: None,
                    high_precision: false,
                    source_demos: sources.clone(),
                    release_after: false,
                    reproduction_error_m: None,
                    program_error: None,
                    open_width_m: first
                        .models
                        .get(&segment.master)
                        .zip(grasps.first())
                        .and_then(|(m, (_, g))| {
                            grasp_opening_m(&m.points_in_object.points, &g.object_from_gripper)
                        }),
                    symmetries: symmetries_of(&[&segment.master]),
                    mating_turns: BTreeMap::new(),
                    gathered: vec![],
                    goal: Some(SubtaskGoal::holding(grasps.len() as u32)),
                };
                skills.push(LearnedSkill {
                    skill_id: id(&segment.text, skills.len()),
                    meshes: objects.meshes_of(&[&master]),
                    content,
                    demos_used: grasps.len(),
                    program_attempts: 0,
                    reproduction_errors_m: vec![],
                    outlier_demos: vec![],
                });
                // A held motion when no manipulation of the first demo uses the grasped object
                // as its tool.
                let used_as_tool = first.demo.segments.iter().any(|s| {
                    s.phase == Phase::Manipulation
                        && s.slave == segment.master
                        && s.begin_frame >= segment.begin_frame
                });
                if used_as_tool {
                    continue;
                }
                let mut held = Vec::new();
                for ((d, view), (_, grasp)) in views.iter().zip(&grasps) {
                    if let Some(interaction) = held_motion(view, grasp, ex)? {
                        held.push(ManipulationDemo {
                            interaction,
                            master: objects.get(*d, &segment.master, first.hand)?,
                            slave: gripper_properties(first.hand),
                        });
                    }
                }
                if held.is_empty() {
                    continue;
                }
                let text = if mentions(&task_text, &segment.master) {
                    task_text.clone()
                } else {
                    format!("move the {}", segment.master.replace('_', " "))
                };
                skills.push(manipulation_skill(
                    id(&text, skills.len()),
                    &text,
                    &task_text,
                    &held,
                    reasoner,
                    params,
                    &sources,
                    releases(first.demo, segment.end_frame),
                    objects.meshes_of(&[&held[0].master]),
                    symmetries_of(&[&segment.master]),
                    vec![],
                )?);
            }
            Phase::Manipulation => {
                let k = skills.len();
                let learn_from =
                    |views: &[(usize, SegmentView<'_>)]| -> Result<LearnedSkill, LearnError> {
                        let (_, view0) = &views[0];
                        let model = |name: &str| {
                            first
                                .models
                                .get(name)
                                .ok_or_else(|| LearnError::MissingModel {
                                    demo: 0,
                                    object: name.to_owned(),
                                })
                        };
                        let (master_keypoint, slave_keypoint) = manipulation_keypoints(
                            view0,
                            &model(&segment.master)?.points_in_object.points,
                            &model(&segment.slave)?.points_in_object.points,
                            ex,
                        )?;
                        let mut interactions = Vec::new();
                        for (_, view) in views {
                            interactions.push(manipulation_waypoints(
                                view,
                                &master_keypoint,
                                &slave_keypoint,
                                ex,
                            )?);
                        }
                        // The uniform ℱ of the first demo, turned about the axis of a symmetric master
                        // or slave onto where each demo's motion went (`symmetric_turn`) …
                        let half_turn = |name: &str| symmetric.get(name).and_then(lone_half_turn);
                        let about_z = |name: &str| {
                            half_turn(name).is_none()
                                && symmetric.get(name).is_some_and(turns_about_z)
                        };
                        let interactions = align_to_first(
                            interactions,
                            about_z(&segment.master),
                            about_z(&segment.slave),
                        );
                        // … or put on the copy of a master or slave that a half turn keeps (its own,
                        // `symmetric_turn::lone_half_turn`, or one about its box's centre the tracker may
                        // have fitted, `object_symmetry::model_yaw_copy`) where the motion says so.
                        // (An object with no symmetry of its own: each turn about its box's
                        // vertical that keeps its model, `object_symmetry::model_yaw_copies` — a
                        // square board's quarter turns too.)
                        let copies = |name: &str| -> Vec<Vec<Isometry3<f64>>> {
                            views
                                .iter()
                                .map(|(d, _)| {
                                    if about_z(name) {
                                        return vec![];
                                    }
                                    if let Some(h) = half_turn(name) {
                                        return vec![h];
                                    }
                                    let model = demos[*d].models.get(name);
                                    if symmetric.contains_key(name) {
                                        return model
                                            .and_then(|m| model_yaw_copy(&m.points_in_object))
                                            .into_iter()
                                            .collect();
                                    }
                                    model
                                        .map(|m| model_yaw_copies(&m.points_in_object))
                                        .unwrap_or_default()
                                })
                                .collect()
                        };
                        let interactions = align_copies(
                            interactions,
                            &copies(&segment.master),
                            &copies(&segment.slave),
                        );
                        // Of the equal frames of a slave, then a master, with a finite symmetry
                        // about z, the one nearest the other's at the end of the first demo's
                        // motion (`symmetric_turn::mating_turn`), from its last waypoint:
                        // master_from_slave = ℱ_m · χ · ℱ_s⁻¹.
                        let (slave_turn, master_turn) = match interactions
                            .first()
                            .and_then(|i| Some((i, i.waypoints.last()?)))
                        {
                            Some((i, last)) => {
                                let master_from_slave = (i.master_keypoint
                                    * last.master_keypoint_from_slave_keypoint
                                    * i.slave_keypoint.inverse())
                                .rotation;
                                let slave_turn = symmetric
                                    .get(&segment.slave)
                                    .and_then(|sym| mating_turn(sym, &master_from_slave));
                                let master_from_slave =
                                    slave_turn.map_or(master_from_slave, |t| master_from_slave * t);
                                let master_turn = symmetric
                                    .get(&segment.master)
                                    .and_then(|sym| mating_turn(sym, &master_from_slave.inverse()));
                                (slave_turn, master_turn)
                            }
                            None => (None, None),
                        };
                        let mating_turns: BTreeMap<String, [f64; 4]> =
                            [(&segment.master, master_turn), (&segment.slave, slave_turn)]
                                .into_iter()
                                .filter_map(|(name, turn)| {
                                    let c = turn?.quaternion().coords;
                                    Some((name.clone(), [c.x, c.y, c.z, c.w]))
                                })
                                .collect();
                        let mut demos_m = Vec::new();
                        for ((d, _), interaction) in views.iter().zip(interactions) {
                            demos_m.push(ManipulationDemo {
                                interaction,
                                master: objects.get(*d, &segment.master, first.hand)?,
                                slave: objects.get(*d, &segment.slave, first.hand)?,
                            });
                        }
                        let meshes = objects.meshes_of(&[&demos_m[0].master, &demos_m[0].slave]);
                        // A sweep's goal: every small object the demos' strokes gathered.
                        let mut gathered: Vec<String> = views
                            .iter()
                            .flat_map(|(_, v)| v.segment.gathered.iter().cloned())
                            .collect();
                        gathered.sort();
                        gathered.dedup();
                        let mut skill = manipulation_skill(
                            id(&segment.text, k),
                            &segment.text,
                            &task_text,
                            &demos_m,
                            reasoner,
                            params,
                            &sources,
                            releases_tool(first.demo, segment),
                            meshes,
                            symmetries_of(&[&segment.master, &segment.slave]),
                            gathered,
                        )?;
                        skill.content.mating_turns = mating_turns;
                        Ok(skill)
                    };
                let skill = learn_from(&views)?;
                let skill = if skill.content.program.is_none() && occurrences.len() > 1 {
                    // The occurrences together fit no program: each is learned on its own.
                    learn_from(&views_of(&[i]))?
                } else {
                    skill_of_segment.insert(i, k);
                    skill
                };
                skills.push(skill);
            }
        }
    }
    // An object's mating turn holds for every skill of the task that has it symmetric: their
    // keypoint frames are all in the frame the demo's grasp took it in (a held object's track
    // is the hand's, `held_object`), and the executor meets the object in one frame.
    // The first skill's turn for an object holds.
    let mut mating: BTreeMap<String, [f64; 4]> = BTreeMap::new();
    for (name, turn) in skills.iter().flat_map(|s| &s.content.mating_turns) {
        mating.entry(name.clone()).or_insert(*turn);
    }
    for s in &mut skills {
        for (name, turn) in &mating {
            if s.content.symmetries.contains_key(name) {
                s.content.mating_turns.entry(name.clone()).or_insert(*turn);
            }
        }
    }
    let plan = Plan::new(
        if task_slug.is_empty() {
            "task".into()
        } else {
            task_slug
        },
        task_text,
        first.demo.objects.clone(),
        skills
            .iter()
            .map(|s| s.content.subtask_text.clone())
            .collect(),
    );
    plan.validate().map_err(|source| LearnError::Invalid {
        what: "plan".into(),
        source,
    })?;
    for s in &skills {
        s.content.validate().map_err(|source| LearnError::Invalid {
            what: format!("skill {}", s.skill_id),
            source,
        })?;
    }
    Ok(LearnedTask {
        plan,
        skills,
        timing_s: started.elapsed().as_secs_f64(),
    })
}

/// For each segment, the index of the first segment that is the same manipulation (the same
/// text, phase, master and slave); a grasp or a first occurrence is its own.
fn repeated_manipulations(segments: &[Segment]) -> Vec<usize> {
    fn key(s: &Segment) -> (Phase, &str, &str, &str) {
        (s.phase, &s.master, &s.slave, &s.text)
    }
    segments
        .iter()
        .enumerate()
        .map(|(i, s)| {
            if s.phase != Phase::Manipulation {
                return i;
            }
            segments[..i]
                .iter()
                .position(|o| key(o) == key(s))
                .unwrap_or(i)
        })
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn manipulation_skill(
    skill_id: String,
    text: &str,
    task_text: &str,
    demos: &[ManipulationDemo],
    reasoner: &dyn Reasoner,
    params: &LearnerParams,
    sources: &[fmimic_shared::model::ContentHash],
    release_after: bool,
    meshes: Vec<ObjectMesh>,
    symmetries: BTreeMap<String, Symmetry>,
    gathered: Vec<String>,
) -> Result<LearnedSkill, LearnError> {
    let mut learned = learn_manipulation_constraints(text, demos, reasoner, &params.program)?;
    let reproduction_errors_m = std::mem::take(&mut learned.reproduction_errors_m);
    let outlier_demos = std::mem::take(&mut learned.outlier_demos);
    let first = &demos[0];
    let keypoint = |object: &ObjectProperties, index: u32, pose| KeypointFrame {
        index,
        object: object.name.clone(),
        object_from_keypoint: pose,
    };
    let goal = manipulation_goal(demos, &outlier_demos, &symmetries, release_after);
    let content = SkillContent {
        task_text: task_text.to_owned(),
        subtask_text: text.to_owned(),
        phase: Phase::Manipulation,
        master: first.master.clone(),
        slave: first.slave.clone(),
        keypoint_frames: vec![
            keypoint(&first.master, 1, first.interaction.master_keypoint),
            keypoint(&first.slave, 2, first.interaction.slave_keypoint),
        ],
        demo_waypoints: demos
            .iter()
            .map(|d| d.interaction.waypoints.clone())
            .collect(),
        semantic: learned.semantic,
        grasp_regions: vec![],
        program: learned.program,
        high_precision: learned.high_precision,
        source_demos: sources.to_vec(),
        release_after,
        reproduction_error_m: learned.reproduction_error_m,
        program_error: learned.program_error,
        open_width_m: None,
        symmetries,
        mating_turns: BTreeMap::new(),
        gathered,
        goal,
    };
    Ok(LearnedSkill {
        skill_id,
        content,
        meshes,
        demos_used: demos.len() - outlier_demos.len(),
        program_attempts: learned.attempts,
        reproduction_errors_m,
        outlier_demos,
    })
}
