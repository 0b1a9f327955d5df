//! An open-loop plan for a task: its skills in plan order, each adapted to the perceived
//! scene, as robot steps (gripper commands and gripper poses in the world frame).
//!
//! - **Grasp** (master = object): the grasp at the region's centre — `world_from_object ·
//!   grasp` —, reached along the demo's approach (its waypoints in the grasp frame), then the
//!   fingers close. The grasp is remembered as object_from_gripper of the held object.
//! - **Held motion** (slave = the gripper): the program's waypoints χ in the grasp frame frozen
//!   at the grasp: `world_from_gripper = world_from_object · grasp · χ`.
//! - **Manipulation** (slave = the held tool, master = its target): `world_from_gripper =
//!   world_from_master · ℱ_m · χ · ℱ_s⁻¹ · object_from_gripper` — reached by lifting, moving
//!   above the first waypoint and descending to it.
//!
//! After a skill whose demonstrator let go, the fingers open and the gripper backs off upward.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use fmimic_shared::model::model_symmetry::applicable_symmetry;
use fmimic_shared::model::{
    ObjectProperties, Phase, SkillContent, Symmetry, Waypoint, canonical_pose, pose, z_turns,
};
use fmimic_shared::program::{ProgramInputs, ProgramLimits, free_parameters, run_program};

use super::AdaptError;
use super::gathering::Gathering;

/// A perceived object: its pose in the world frame and, when perception measured them, its
/// properties (else the skill's own are used).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneObject {
    pub name: String,
    #[serde(with = "pose")]
    pub world_from_object: Isometry3<f64>,
    #[serde(default)]
    pub properties: Option<ObjectProperties>,
    /// A turn about the canonical frame's z axis (rad), for an object the skill found
    /// rotationally symmetric about z or about every axis: its canonical frame fixes the
    /// unobservable rotation by a convention (x towards the world's x), and every turn about
    /// the axis is an equally valid frame for the skill; the executor tries others when the
    /// convention's is infeasible (`executor::pose_variants::symmetry_turn_variants`).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub symmetry_turn_rad: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotStep {
    SetGripper {
        width_m: f64,
        max_force_n: f64,
    },
    MoveTo {
        #[serde(with = "pose")]
        world_from_gripper: Isometry3<f64>,
        label: String,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OpenLoopPlan {
    pub steps: Vec<RobotStep>,
    /// The index in `steps` of each skill's first step, in plan order (a skill's steps run to
    /// the next one's first).
    #[serde(default)]
    pub skill_starts: Vec<usize>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptParams {
    /// Finger opening before a grasp and after a release (m).
    pub open_width_m: f64,
    pub grasp_force_n: f64,
    /// Lift after a grasp before moving elsewhere, and back-off after a release (m).
    pub lift_m: f64,
    /// Clearance of the transit above the first waypoint of a manipulation (m).
    pub transit_clearance_m: f64,
    /// Consecutive poses closer than this (m, rad) are merged into one step.
    pub min_step_m: f64,
    pub min_step_rad: f64,
    /// Where in each grasp region the grasp is taken (normalised, 0.5 = centre).
    pub grasp_u: [f64; 6],
    /// Choose a sweep's free values for the scene (`gathering.rs`); else its program runs on
    /// its defaults.
    pub choose_free_values: bool,
}

impl Default for AdaptParams {
    fn default() -> Self {
        Self {
            open_width_m: 0.08,
            grasp_force_n: 20.0,
            lift_m: 0.12,
            transit_clearance_m: 0.05,
            min_step_m: 0.004,
            min_step_rad: 0.05,
            grasp_u: [0.5; 6],
            choose_free_values: true,
        }
    }
}

struct Held {
    object: String,
    object_from_gripper: Isometry3<f64>,
    open_width_m: f64,
}

/// The scene object `name` as `skill` sees it: in its canonical frame when the skill's learner
/// found the object rotationally symmetric (its keypoint frames are in that frame).
pub fn skill_frame(
    scene: &[SceneObject],
    skill_id: &str,
    skill: &SkillContent,
    name: &str,
) -> Result<SceneObject, AdaptError> {
    let o = find_raw(scene, skill_id, name)?;
    let mut o = o.clone();
    let symmetry = scene_symmetry(skill, &o);
    if symmetry.is_none()
        && let Some([x, y, z, w]) = skill.mating_turns.get(name)
    {
        // A symmetry of the demos' models that the perceived model keeps none of: the object
        // is met in the frame its partner's matches, `mating_turns` (an arch peg where the
        // demo's was hexagonal), `F = P · S⁻¹`.
        let turn = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(*w, *x, *y, *z));
        o.world_from_object *= turn.inverse();
    }
    if let Some(symmetry) = symmetry {
        let symmetry = &symmetry;
        o.world_from_object = canonical_pose(&o.world_from_object, symmetry);
        // Every turn about the axis for a continuous symmetry; one of its turns for a finite
        // one about z alone (a cup of wall panels).
        let allowed = matches!(symmetry, Symmetry::AboutZ | Symmetry::Spherical)
            || z_turns(symmetry)
                .is_some_and(|t| t.iter().any(|a| (a - o.symmetry_turn_rad).abs() < 1e-9));
        if o.symmetry_turn_rad != 0.0 && allowed {
            o.world_from_object *=
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), o.symmetry_turn_rad);
        }
    }
    Ok(o)
}

/// The symmetry `skill` may take the scene object `o`'s pose modulo: the skill's own (its
/// demos' models'), narrowed to the turns the model the robot perceives `o` with keeps, when it
/// perceives one (`applicable_symmetry`).
pub fn scene_symmetry(skill: &SkillContent, o: &SceneObject) -> Option<Symmetry> {
    let learned = skill.symmetries.get(&o.name)?;
    let perceived = o
        .properties
        .as_ref()
        .and_then(|p| p.perceived_symmetry.as_ref());
    applicable_symmetry(learned, perceived)
}

fn find_raw<'a>(
    scene: &'a [SceneObject],
    skill_id: &str,
    name: &str,
) -> Result<&'a SceneObject, AdaptError> {
    let o = scene
        .iter()
        .find(|o| o.name == name)
        .ok_or_else(|| AdaptError::MissingObject {
            skill_id: skill_id.to_owned(),
            object: name.to_owned(),
        })?;
    if !fmimic_shared::model::pose::pose_is_finite(&o.world_from_object) {
        return Err(AdaptError::BadPose {
            name: o.name.clone(),
        });
    }
    Ok(o)
}

/// The program's waypoints for a manipulation skill on the scene's objects, with the grasp
/// that holds the slave (for a held motion, the slave keypoint is the gripper and the master
/// keypoint is the grasp), and `values` for its free parameters (the others at their defaults).
pub fn skill_trajectory(
    skill_id: &str,
    skill: &SkillContent,
    master: &ObjectProperties,
    slave: &ObjectProperties,
    master_keypoint: Isometry3<f64>,
    slave_keypoint: Isometry3<f64>,
    values: &BTreeMap<String, f64>,
) -> Result<Vec<Waypoint>, AdaptError> {
    let program = skill
        .program
        .as_ref()
        .ok_or_else(|| AdaptError::NoProgram {
            skill_id: skill_id.to_owned(),
            reason: skill
                .program_error
                .clone()
                .unwrap_or_else(|| "none learned".into()),
        })?;
    let inputs = ProgramInputs {
        master: master.clone(),
        slave: slave.clone(),
        master_keypoint,
        slave_keypoint,
        params: values.clone(),
    };
    run_program(program, &inputs, &ProgramLimits::default()).map_err(|source| AdaptError::Program {
        skill_id: skill_id.to_owned(),
        source,
    })
}

struct Steps<'p> {
    steps: Vec<RobotStep>,
    last: Option<Isometry3<f64>>,
    params: &'p AdaptParams,
}

impl Steps<'_> {
    fn gripper(&mut self, width_m: f64, max_force_n: f64) {
        self.steps.push(RobotStep::SetGripper {
            width_m,
            max_force_n,
        });
    }

    /// A pose, merged away when it is within the step thresholds of the last one (unless `keep`).
    fn move_to(&mut self, p: Isometry3<f64>, label: &str, keep: bool) {
        if !keep
            && let Some(l) = self.last
            && (p.translation.vector - l.translation.vector).norm() < self.params.min_step_m
            && p.rotation.angle_to(&l.rotation) < self.params.min_step_rad
        {
            return;
        }
        self.last = Some(p);
        self.steps.push(RobotStep::MoveTo {
            world_from_gripper: p,
            label: label.to_owned(),
        });
    }

    fn path(&mut self, poses: &[Isometry3<f64>], label: &str) {
        for (i, p) in poses.iter().enumerate() {
            self.move_to(*p, label, i + 1 == poses.len());
        }
    }

    fn raised(p: &Isometry3<f64>, dz: f64) -> Isometry3<f64> {
        Translation3::from(Vector3::new(0.0, 0.0, dz)) * p
    }
}

/// The open-loop plan of `skills` (in plan order, `(skill_id, content)`) on `scene`.
pub fn plan_open_loop(
    skills: &[(String, SkillContent)],
    scene: &[SceneObject],
    params: &AdaptParams,
) -> Result<OpenLoopPlan, AdaptError> {
    let mut out = Steps {
        steps: Vec::new(),
        last: None,
        params,
    };
    let mut held: Option<Held> = None;
    // Where a sweep's objects are, as predicted after the plan's strokes so far.
    let mut gathered_at: BTreeMap<String, Point3<f64>> = BTreeMap::new();
    let mut skill_starts = Vec::with_capacity(skills.len());
    for (skill_id, skill) in skills {
        skill_starts.push(out.steps.len());
        match skill.phase {
            Phase::Grasp => {
                let object = skill_frame(scene, skill_id, skill, &skill.master.name)?;
                let region =
                    skill
                        .grasp_regions
                        .first()
                        .ok_or_else(|| AdaptError::NoGraspRegion {
                            skill_id: skill_id.clone(),
                        })?;
                let grasp = region.grasp_at(params.grasp_u);
                let world_from_grasp = object.world_from_object * grasp;
                let approach: Vec<Isometry3<f64>> = skill
                    .demo_waypoints
                    .first()
                    .map(|w| {
                        w.iter()
                            .map(|w| world_from_grasp * w.master_keypoint_from_slave_keypoint)
                            .collect()
                    })
                    .unwrap_or_default();
                let start = approach.first().copied().unwrap_or(world_from_grasp);
                let open_width_m = skill.open_width_m.unwrap_or(params.open_width_m);
                out.gripper(open_width_m, params.grasp_force_n);
                if let Some(l) = out.last {
                    // Up from wherever the gripper is, across above the approach start.
                    let z = l.translation.z.max(start.translation.z) + params.transit_clearance_m;
                    out.move_to(Steps::raised(&l, z - l.translation.z), "transit", true);
                    out.move_to(
                        Steps::raised(&start, z - start.translation.z),
                        "transit",
                        true,
                    );
                }
                out.move_to(start, "approach", true);
                out.path(&approach, "approach");
                out.move_to(world_from_grasp, "grasp", true);
                out.gripper(0.0, params.grasp_force_n);
                held = Some(Held {
                    object: object.name.clone(),
                    object_from_gripper: grasp,
                    open_width_m,
                });
            }
            Phase::Manipulation if skill.slave.category == "gripper" => {
                let h = held
                    .as_ref()
                    .filter(|h| h.object == skill.master.name)
                    .ok_or_else(|| AdaptError::NotHeld {
                        skill_id: skill_id.clone(),
                        slave: skill.master.name.clone(),
                    })?;
                let object = skill_frame(scene, skill_id, skill, &skill.master.name)?;
                let master = object
                    .properties
                    .clone()
                    .unwrap_or_else(|| skill.master.clone());
                let chi = skill_trajectory(
                    skill_id,
                    skill,
                    &master,
                    &skill.slave,
                    h.object_from_gripper,
                    Isometry3::identity(),
                    &BTreeMap::new(),
                )?;
                let world_from_grasp = object.world_from_object * h.object_from_gripper;
                let poses: Vec<Isometry3<f64>> = chi
                    .iter()
                    .map(|w| world_from_grasp * w.master_keypoint_from_slave_keypoint)
                    .collect();
                out.path(&poses, "held motion");
                if skill.release_after {
                    release(&mut out, params, h.open_width_m);
                    held = None;
                }
            }
            Phase::Manipulation => {
                let h = held
                    .as_ref()
                    .filter(|h| h.object == skill.slave.name)
                    .ok_or_else(|| AdaptError::NotHeld {
                        skill_id: skill_id.clone(),
                        slave: skill.slave.name.clone(),
                    })?;
                let target = skill_frame(scene, skill_id, skill, &skill.master.name)?;
                let tool = skill_frame(scene, skill_id, skill, &skill.slave.name)?;
                let keypoint = |i: u32| {
                    skill
                        .keypoint_frames
                        .iter()
                        .find(|k| k.index == i)
                        .map(|k| k.object_from_keypoint)
                        .ok_or_else(|| AdaptError::MissingKeypoint {
                            skill_id: skill_id.clone(),
                            index: i,
                        })
                };
                let (mkp, skp) = (keypoint(1)?, keypoint(2)?);
                let master = target
                    .properties
                    .clone()
                    .unwrap_or_else(|| skill.master.clone());
                let slave = tool
                    .properties
                    .clone()
                    .unwrap_or_else(|| skill.slave.clone());
                let world_from_mkp = target.world_from_object * mkp;
                let values = if params.choose_free_values && !skill.gathered.is_empty() {
                    gather_values(
                        skill_id,
                        skill,
                        scene,
                        (&master, &slave),
                        (mkp, skp),
                        (&world_from_mkp, &tool),
                        &mut gathered_at,
                    )?
                } else {
                    BTreeMap::new()
                };
                let chi = skill_trajectory(skill_id, skill, &master, &slave, mkp, skp, &values)?;
                let slave_kp_from_gripper = skp.inverse() * h.object_from_gripper;
                let poses: Vec<Isometry3<f64>> = chi
                    .iter()
                    .map(|w| {
                        world_from_mkp
                            * w.master_keypoint_from_slave_keypoint
                            * slave_kp_from_gripper
                    })
                    .collect();
                if let (Some(l), Some(first)) = (out.last, poses.first()) {
                    let lifted = Steps::raised(&l, params.lift_m);
                    let z = lifted
                        .translation
                        .z
                        .max(first.translation.z + params.transit_clearance_m);
                    out.move_to(Steps::raised(&l, z - l.translation.z), "lift", true);
                    out.move_to(
                        Steps::raised(first, z - first.translation.z),
                        "transit",
                        true,
                    );
                }
                out.path(&poses, "manipulation");
                if skill.release_after {
                    release(&mut out, params, h.open_width_m);
                    held = None;
                }
            }
        }
    }
    Ok(OpenLoopPlan {
        steps: out.steps,
        skill_starts,
    })
}

/// The free values of a sweep's stroke for the scene (`gathering.rs`), from the objects'
/// positions in `gathered_at` (else as perceived), which it updates to the predicted ones;
/// empty when nothing is free or nothing left to gather.
fn gather_values(
    skill_id: &str,
    skill: &SkillContent,
    scene: &[SceneObject],
    (master, slave): (&ObjectProperties, &ObjectProperties),
    (mkp, skp): (Isometry3<f64>, Isometry3<f64>),
    (world_from_mkp, tool): (&Isometry3<f64>, &SceneObject),
    gathered_at: &mut BTreeMap<String, Point3<f64>>,
) -> Result<BTreeMap<String, f64>, AdaptError> {
    let Some(program) = &skill.program else {
        return Ok(BTreeMap::new());
    };
    let free = free_parameters(&program.source);
    if free.is_empty() {
        return Ok(BTreeMap::new());
    }
    let region = find_raw(scene, skill_id, &skill.master.name)?;
    let tool_raw = find_raw(scene, skill_id, &skill.slave.name)?;
    // The tool's own frame (its box's) from the skill's frame for it (canonical if symmetric).
    let skill_from_own = tool.world_from_object.inverse() * tool_raw.world_from_object;
    let objects: Vec<(String, Point3<f64>)> = skill
        .gathered
        .iter()
        .filter_map(|name| {
            let perceived = || {
                scene
                    .iter()
                    .find(|o| &o.name == name)
                    .map(|o| Point3::from(o.world_from_object.translation.vector))
                    .filter(|p| p.coords.iter().all(|x| x.is_finite()))
            };
            let p = gathered_at.get(name).copied().or_else(perceived)?;
            Some((name.clone(), p))
        })
        .collect();
    let gathering = Gathering {
        region: master,
        world_from_region: region.world_from_object,
        tool: slave,
        objects,
    };
    let choice = gathering.choose(&free, |values| {
        let chi = skill_trajectory(skill_id, skill, master, slave, mkp, skp, values).ok()?;
        Some(
            chi.iter()
                .map(|w| {
                    world_from_mkp
                        * w.master_keypoint_from_slave_keypoint
                        * skp.inverse()
                        * skill_from_own
                })
                .collect(),
        )
    });
    Ok(choice
        .map(|c| {
            gathered_at.extend(c.objects_after);
            c.values
        })
        .unwrap_or_default())
}

/// Opens the fingers at least as wide as for the grasp (wider frees an object the fingers
/// press on) and backs off upward.
fn release(out: &mut Steps<'_>, params: &AdaptParams, grasp_width_m: f64) {
    out.gripper(grasp_width_m.max(params.open_width_m), params.grasp_force_n);
    if let Some(l) = out.last {
        out.move_to(Steps::raised(&l, params.lift_m * 0.5), "retreat", true);
    }
}
