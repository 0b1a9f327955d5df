//! `run_task`: one instruction on one robot, start to end (DESIGN.md "Run"). Retrieval is done
//! for every subtask before anything moves (the paper retrieves, then executes the subtasks in
//! order); each subtask is then adapted to a fresh observation, checked, executed and
//! monitored. Errors about the inputs (an empty instruction, a non-finite perceived pose, the
//! skill source) are errors; everything the robot or the method fails at is a report with a
//! failure outcome.

use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use nalgebra::{Isometry3, Translation3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use fmimic_shared::model::{
    GoalRelation, ObjectProperties, Phase, RunOutcome, RunReport, SkillContent, SubtaskReport, pose,
};
use fmimic_shared::reasoner::Reasoner;
use fmimic_shared::text::TextEmbedder;
use fmimic_shared::validate::SCHEMA_VERSION;

use super::collision_shapes::scene_shapes;
use super::contact_search::{ContactSearchParams, offset_pose, shortfall, spiral_offsets};
use super::execute::{
    MonitorParams, execute_steps, follow_check, grasp_encloses, holding, observed_pose,
};
use super::failure_correction::{Failure, Recovery, back_off, correct};
use super::feasibility::{Carried, Feasibility, FeasibilityParams, feasibility_approaching, rank};
use super::gather_check::{gather_check, half_width_across, stroke_lane};
use super::goal_check::{GoalCheckParams, goal_check};
use super::grasp_candidates::{GraspPad, grasp_candidates};
use super::high_level_plan::high_level_plan;
use super::pose_filter::{PoseFilterParams, filtered};
use super::pose_variants::{
    apply_to_observation, scene_variants, symmetric_about_axis, symmetry_turn_variants,
};
use super::retrieval::{RetrievalParams, Retrieved, retrieve_skill};
use super::run_log::{RunLog, Topic};
use super::trajectory_candidates::{shifted, trajectory_candidates, with_fixed_grasp};
use super::{ExecutorError, SkillSource};
use crate::adapter::{AdaptParams, RobotStep, SceneObject};
use crate::robot::{Observation, Robot, RobotError};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExecutorParams {
    pub retrieval: RetrievalParams,
    /// Grasp candidates sampled per grasp subtask.
    pub grasp_candidates: usize,
    /// The least extent grasp regions are sampled over (a one-demo region is a single pose).
    pub grasp_pad: GraspPad,
    /// Scenes with symmetric objects half-turned tried when no candidate on the perceived
    /// poses is feasible (`pose_variants.rs`); 0: never.
    pub max_pose_variants: usize,
    /// Turns about the axis tried for an object symmetric about it, when no candidate on the
    /// perceived poses is feasible: k·2π/n (`pose_variants::symmetry_turn_variants`).
    pub symmetry_turns: usize,
    /// Seeds the grasp sampling.
    pub seed: u64,
    /// Corrections per subtask (paper: 2).
    pub max_corrections: u32,
    pub adapt: AdaptParams,
    pub feasibility: FeasibilityParams,
    pub monitor: MonitorParams,
    /// Observations averaged into each planning observation (`pose_filter.rs`).
    pub pose_filter: PoseFilterParams,
    /// The search where a high-precision skill's motion is blocked (`contact_search.rs`).
    pub contact_search: ContactSearchParams,
    /// End-state checks after each subtask (`goal_check.rs`).
    pub goal_check: GoalCheckParams,
}

impl Default for ExecutorParams {
    fn default() -> Self {
        Self {
            retrieval: RetrievalParams::default(),
            grasp_candidates: 8,
            grasp_pad: GraspPad::default(),
            max_pose_variants: 64,
            symmetry_turns: 8,
            seed: 0,
            max_corrections: 2,
            // The executor checks a sweep after each stroke and corrects its lane from what it
            // observes (`gather_check.rs`); a stroke re-chosen for the scene after that would
            // take the correction's shift twice, and the strokes already run would be chosen
            // again on a scene they changed. Its strokes run on their defaults.
            adapt: AdaptParams {
                choose_free_values: false,
                ..AdaptParams::default()
            },
            feasibility: FeasibilityParams::default(),
            monitor: MonitorParams::default(),
            pose_filter: PoseFilterParams::default(),
            contact_search: ContactSearchParams::default(),
            goal_check: GoalCheckParams::default(),
        }
    }
}

/// What a run needs besides the robot.
#[derive(Clone, Copy)]
pub struct RunInputs<'a> {
    pub instruction: &'a str,
    pub source: &'a dyn SkillSource,
    pub reasoner: &'a dyn Reasoner,
    /// The text encoder of retrieval step I (BM25 when None).
    pub embedder: Option<&'a dyn TextEmbedder>,
    /// Object properties from perception, by object name, where known.
    pub perceived_properties: &'a BTreeMap<String, ObjectProperties>,
    /// The report's run id (a key segment).
    pub run_id: &'a str,
}

impl std::fmt::Debug for RunInputs<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunInputs")
            .field("instruction", &self.instruction)
            .field("reasoner", &self.reasoner.name())
            .field("run_id", &self.run_id)
            .finish_non_exhaustive()
    }
}

#[derive(Debug, Clone)]
pub struct RunResult {
    pub report: RunReport,
    /// The MCAP log; its content hash is `report.log`.
    pub log_mcap: Vec<u8>,
}

/// The perceived scene of an observation, with the properties known for each object.
pub fn scene_from_observation(
    observation: &Observation,
    properties: &BTreeMap<String, ObjectProperties>,
) -> Result<Vec<SceneObject>, ExecutorError> {
    if observation.objects.is_empty() {
        return Err(ExecutorError::EmptyScene);
    }
    observation
        .objects
        .iter()
        .map(|o| {
            if !pose::pose_is_finite(&o.world_from_object) {
                return Err(ExecutorError::BadPerceivedPose {
                    name: o.name.clone(),
                    pose: format!("{:?}", o.world_from_object),
                });
            }
            Ok(SceneObject {
                name: o.name.clone(),
                world_from_object: o.world_from_object,
                properties: properties.get(&o.name).cloned(),
                symmetry_turn_rad: 0.0,
            })
        })
        .collect()
}

/// Object properties to plan and check with: those of the skills' objects, which their programs
/// and keypoint frames were learned with (the first skill naming an object gives them);
/// perceived ones for the other objects present (obstacles to the gripper and to what it puts
/// down). The symmetry of the model the robot perceives an object with is the robot's in
/// either case (`ObjectProperties::perceived_symmetry`).
pub fn planning_properties<'s>(
    skills: impl IntoIterator<Item = &'s SkillContent>,
    perceived: &BTreeMap<String, ObjectProperties>,
) -> BTreeMap<String, ObjectProperties> {
    let mut properties: BTreeMap<String, ObjectProperties> = BTreeMap::new();
    for skill in skills {
        for o in [&skill.master, &skill.slave] {
            properties
                .entry(o.name.clone())
                .or_insert_with(|| o.clone());
        }
    }
    for (name, p) in perceived {
        // The skills' box for their objects, but the robot's word on the model it perceives.
        let known = properties.entry(name.clone()).or_insert_with(|| p.clone());
        if p.perceived_symmetry.is_some() {
            known.perceived_symmetry = p.perceived_symmetry.clone();
        }
    }
    properties
}

/// The gripper pose commanded where the fingers first close (the last move before the first
/// gripper command that narrows them below the opening before it).
fn pose_at_close(steps: &[RobotStep]) -> Option<Isometry3<f64>> {
    let mut width = f64::INFINITY;
    let mut at = None;
    for s in steps {
        match s {
            RobotStep::MoveTo {
                world_from_gripper, ..
            } => at = Some(*world_from_gripper),
            RobotStep::SetGripper { width_m, .. } => {
                if *width_m < width - 1e-3 && width.is_finite() {
                    return at;
                }
                width = *width_m;
            }
        }
    }
    None
}

/// A grasp that was made: the held object and where the gripper holds it.
#[derive(Debug, Clone)]
struct Held {
    object: String,
    object_from_gripper: Isometry3<f64>,
    /// The object's pose the grasp was planned on: held motions are relative to it.
    world_from_object_at_grasp: Isometry3<f64>,
    /// Whether the grasp encloses the object (else it is a closed-finger push).
    encloses: bool,
    /// Where the gripper took it: gripper_from_object, from the gripper's measured pose after
    /// closing and the object's pose the grasp was planned on.
    gripper_from_object: Isometry3<f64>,
}

#[derive(Debug, Serialize)]
struct CandidateRecord<'a> {
    subtask: &'a str,
    skill_id: &'a str,
    index: usize,
    #[serde(skip_serializing_if = "Option::is_none", with = "opt_pose")]
    object_from_gripper: Option<Isometry3<f64>>,
    feasibility_fraction: f64,
    collisions: usize,
    hard_violation: bool,
    first_problem: Option<&'a str>,
    rank: usize,
    chosen: bool,
}

mod opt_pose {
    use nalgebra::Isometry3;
    use serde::Serializer;

    pub fn serialize<S: Serializer>(p: &Option<Isometry3<f64>>, s: S) -> Result<S::Ok, S::Error> {
        match p {
            Some(p) => fmimic_shared::model::pose::serialize(p, s),
            None => s.serialize_none(),
        }
    }
}

/// Adds the time until it is dropped to its step's total.
struct Timer<'t>(&'t RefCell<BTreeMap<String, f64>>, &'static str, Instant);

impl Drop for Timer<'_> {
    fn drop(&mut self) {
        *self.0.borrow_mut().entry(self.1.into()).or_default() += self.2.elapsed().as_secs_f64();
    }
}

fn timed<'t>(t: &'t RefCell<BTreeMap<String, f64>>, step: &'static str) -> Timer<'t> {
    Timer(t, step, Instant::now())
}

/// Whether an error is about the run's inputs (returned as an error) rather than a failure of
/// the run (reported).
fn is_input_error(e: &ExecutorError) -> bool {
    matches!(
        e,
        ExecutorError::EmptyInstruction
            | ExecutorError::BadPerceivedPose { .. }
            | ExecutorError::Source { .. }
            | ExecutorError::BadParameter { .. }
            | ExecutorError::Log { .. }
    )
}

struct Run<'a> {
    robot: &'a mut dyn Robot,
    inputs: RunInputs<'a>,
    params: &'a ExecutorParams,
    log: RunLog,
    timings: &'a RefCell<BTreeMap<String, f64>>,
    reports: Vec<SubtaskReport>,
    /// object_from_variant of the objects seen in a half-turned frame (`pose_variants.rs`),
    /// applied to every observation once chosen.
    variants: BTreeMap<String, Isometry3<f64>>,
    /// Turns about the symmetry axis chosen for symmetric objects (`pose_variants.rs`),
    /// applied to every scene once chosen.
    turns: BTreeMap<String, f64>,
}

/// Runs `inputs.instruction` on `robot`.
pub fn run_task(
    robot: &mut dyn Robot,
    inputs: RunInputs<'_>,
    params: &ExecutorParams,
) -> Result<RunResult, ExecutorError> {
    if params.grasp_candidates == 0 {
        return Err(ExecutorError::BadParameter {
            name: "grasp_candidates",
            value: "0".into(),
            reason: "at least one grasp candidate is needed",
        });
    }
    let started = Instant::now();
    let started_unix_ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64);
    let metadata = BTreeMap::from([
        ("instruction".to_owned(), inputs.instruction.to_owned()),
        ("robot".to_owned(), robot.name().to_owned()),
        ("reasoner".to_owned(), inputs.reasoner.name()),
        ("seed".to_owned(), params.seed.to_string()),
    ]);
    let robot_name = robot.name().to_owned();
    let timings = RefCell::new(BTreeMap::new());
    let mut run = Run {
        robot,
        inputs,
        params,
        log: RunLog::new(metadata),
        timings: &timings,
        reports: Vec::new(),
        variants: BTreeMap::new(),
        turns: BTreeMap::new(),
    };
    let outcome = match run.run() {
        // A subtask reported failed whose run went on (a sweep's stroke its corrections left
        // short) fails the run: the report says what the robot saw, never more.
        Ok(()) => match run.reports.iter().find_map(|r| match &r.outcome {
            RunOutcome::Failure { reason } => Some(format!("{}: {reason}", r.subtask_text)),
            RunOutcome::Success => None,
        }) {
            Some(reason) => RunOutcome::Failure { reason },
            None => RunOutcome::Success,
        },
        Err(e) if is_input_error(&e) => return Err(e),
        Err(e) => {
            run.log.put(
                Topic::Events,
                &serde_json::json!({ "failure": e.to_string() }),
            );
            RunOutcome::Failure {
                reason: e.to_string(),
            }
        }
    };
    let (log_mcap, hash) = run.log.finish()?;
    let report = RunReport {
        schema_version: SCHEMA_VERSION,
        run_id: inputs.run_id.to_owned(),
        robot: robot_name,
        task_text: inputs.instruction.to_owned(),
        started_unix_ms,
        duration_s: started.elapsed().as_secs_f64(),
        outcome,
        subtasks: run.reports,
        step_timings_s: timings.take(),
        log: Some(hash),
        sim_success: None,
    };
    Ok(RunResult { report, log_mcap })
}

impl Run<'_> {
    fn robot_err(subtask: &str) -> impl Fn(RobotError) -> ExecutorError + '_ {
        move |source| ExecutorError::Robot {
            subtask: subtask.to_owned(),
            source,
        }
    }

    /// A fresh observation of the (static) scene, object poses filtered over
    /// `params.pose_filter.observations` replies (`pose_filter.rs`).
    fn observe(&mut self, subtask: &str) -> Result<Observation, ExecutorError> {
        let n = self.params.pose_filter.observations.max(1);
        let mut samples = Vec::with_capacity(n);
        for _ in 0..n {
            samples.push(self.robot.observe().map_err(Self::robot_err(subtask))?);
        }
        let mut o =
            filtered(&samples, self.params.pose_filter.gate_m).ok_or(ExecutorError::EmptyScene)?;
        self.log.put(
            Topic::Observations,
            &serde_json::json!({ "subtask": subtask, "observe": &o, "averaged": n }),
        );
        apply_to_observation(&mut o, &self.variants);
        Ok(o)
    }

    /// Runs `steps` one by one; the first motion that stops short of its pose along its
    /// direction (`contact_search::shortfall`) is followed by a spiral search across it, and
    /// the steps after it run shifted by the offset where the TCP moved on. Returns the last
    /// observation and that offset (zero when nothing was blocked or nothing found).
    fn execute_searching(
        &mut self,
        subtask: &str,
        steps: &[RobotStep],
    ) -> Result<(Observation, [f64; 3]), ExecutorError> {
        let p = self.params.contact_search;
        let (v, w) = (
            self.params.feasibility.linear_speed_m_s,
            self.params.feasibility.angular_speed_rad_s,
        );
        let mut offset = Vector3::zeros();
        let mut searched = false;
        let mut last = self.robot.observe().map_err(Self::robot_err(subtask))?;
        let mut from = last.gripper.world_from_gripper;
        for step in steps {
            let step = shifted(std::slice::from_ref(step), offset.into())
                .pop()
                .unwrap_or_else(|| step.clone());
            last = execute_steps(
                &mut *self.robot,
                subtask,
                std::slice::from_ref(&step),
                v,
                w,
                &mut self.log,
            )
            .map_err(Self::robot_err(subtask))?;
            let RobotStep::MoveTo {
                world_from_gripper: goal,
                ..
            } = &step
            else {
                continue;
            };
            let reached = last.gripper.world_from_gripper;
            let blocked =
                shortfall(&from, goal, &reached).filter(|(short, _)| *short > p.blocked_m);
            from = *goal;
            let (false, Some((short, dir))) = (searched, blocked) else {
                continue;
            };
            searched = true;
            let contact = reached.translation.vector;
            let press =
                Isometry3::from_parts(Translation3::from(contact + dir * p.press_m), goal.rotation);
            let probes = spiral_offsets(&dir, &p);
            let mut found = None;
            for (k, o) in probes.iter().enumerate() {
                let probe = RobotStep::MoveTo {
                    world_from_gripper: offset_pose(&press, o),
                    label: "contact search".into(),
                };
                let obs = execute_steps(&mut *self.robot, subtask, &[probe], v, w, &mut self.log)
                    .map_err(Self::robot_err(subtask))?;
                let moved_on =
                    (obs.gripper.world_from_gripper.translation.vector - contact).dot(&dir);
                last = obs;
                if moved_on >= p.entered_m {
                    found = Some((k, *o));
                    break;
                }
            }
            self.log.put(
                Topic::Events,
                &serde_json::json!({ "subtask": subtask, "contact_search": {
                    "short_m": short, "probes": found.map_or(probes.len(), |(k, _)| k + 1),
                    "found_offset_m": found.map(|(_, o)| [o.x, o.y, o.z]) } }),
            );
            if let Some((_, o)) = found {
                offset += o;
                last = execute_steps(
                    &mut *self.robot,
                    subtask,
                    &[RobotStep::MoveTo {
                        world_from_gripper: offset_pose(goal, &o),
                        label: "insert".into(),
                    }],
                    v,
                    w,
                    &mut self.log,
                )
                .map_err(Self::robot_err(subtask))?;
            }
        }
        apply_to_observation(&mut last, &self.variants);
        Ok((last, offset.into()))
    }

    /// The end-state check of a subtask that ran (`goal_check.rs`): a fresh observation
    /// against the skill's goal; a miss is a failure whose object no longer follows the plan
    /// (failure correction grasps it again from where it is).
    fn check_goal(
        &mut self,
        subtask: &str,
        (skill_id, content): &(String, SkillContent),
        properties: &BTreeMap<String, ObjectProperties>,
        master_at_grasp: Option<&SceneObject>,
    ) -> Result<Option<Failure>, ExecutorError> {
        if content.goal.is_none() || !self.params.goal_check.enabled {
            return Ok(None);
        }
        let _t = timed(self.timings, "goal_check");
        let after = self.observe(subtask)?;
        let mut scene = scene_from_observation(&after, properties)?;
        for o in &mut scene {
            if let Some(t) = self.turns.get(&o.name) {
                o.symmetry_turn_rad = *t;
            }
        }
        let Some(check) = goal_check(
            skill_id,
            content,
            &scene,
            master_at_grasp,
            &self.params.goal_check,
        )?
        else {
            return Ok(None);
        };
        self.log.put(
            Topic::Events,
            &serde_json::json!({ "subtask": subtask, "goal_check": &check }),
        );
        if check.reached {
            return Ok(None);
        }
        let object = match check.relation {
            GoalRelation::HeldDisplacement => &content.master.name,
            _ => &content.slave.name,
        };
        // Still in the fingers: the subtask runs again shifted by the error; let go (or never
        // held): it is grasped again from where it is.
        let holding = holding(&after, &self.params.monitor);
        Ok(Some(Failure {
            subtask: subtask.to_owned(),
            phase: content.phase,
            what: check.describe(content),
            expected_world_from_object: check.expected_world_from_object,
            observed_world_from_object: observed_pose(&after, object)?,
            world_from_gripper: after.gripper.world_from_gripper,
            holding,
            object_follows: holding && !content.release_after,
        }))
    }

    fn run(&mut self) -> Result<(), ExecutorError> {
        let skills = self.inputs.source.skills()?;
        let plans = self.inputs.source.plans()?;
        let first = self.observe("plan")?;
        // Planning and retrieval see the objects' presence only: retrieval's shape similarity
        // on perceived boxes preferred "grasp the brush" for "brush the pan" (the grasp's brush
        // matched its box exactly, the skill's pan less so) over the text score's choice.
        let scene = scene_from_observation(&first, &BTreeMap::new())?;
        let plan = {
            let _t = timed(self.timings, "plan");
            high_level_plan(
                self.inputs.instruction,
                &scene,
                &plans,
                self.inputs.embedder,
                self.inputs.reasoner,
            )?
        };
        self.log.put(
            Topic::Events,
            &serde_json::json!({ "plan": &plan.subtasks, "example_plan": &plan.example_plan_id }),
        );
        let mut retrieved: Vec<Retrieved> = Vec::with_capacity(plan.subtasks.len());
        {
            let _t = timed(self.timings, "retrieve");
            for subtask in &plan.subtasks {
                let r = retrieve_skill(
                    subtask,
                    self.inputs.instruction,
                    &scene,
                    &skills,
                    self.inputs.embedder,
                    self.inputs.reasoner,
                    &self.params.retrieval,
                )?;
                retrieved.push(r);
            }
        }
        for (subtask, r) in plan.subtasks.iter().zip(&retrieved) {
            self.log.put(
                Topic::Events,
                &serde_json::json!({
                    "retrieved": { "subtask": subtask, "skill_id": &r.skill.skill_id,
                        "version": r.skill.version, "text_score": r.text_score,
                        "shape_similarity": r.shape_similarity, "kept": r.kept }
                }),
            );
        }
        let properties = planning_properties(
            retrieved.iter().map(|r| &r.skill.content),
            self.inputs.perceived_properties,
        );
        let result = self.execute_all(&plan.subtasks, &retrieved, &properties);
        // Subtasks never reached are reported as not run.
        for (k, r) in retrieved.iter().enumerate().skip(self.reports.len()) {
            self.reports.push(SubtaskReport {
                subtask_text: plan.subtasks[k].clone(),
                skill_id: r.skill.skill_id.clone(),
                skill_version: r.skill.version,
                outcome: RunOutcome::Failure {
                    reason: "not run: an earlier subtask failed".into(),
                },
                corrections: 0,
            });
        }
        result
    }

    fn execute_all(
        &mut self,
        subtasks: &[String],
        retrieved: &[Retrieved],
        properties: &BTreeMap<String, ObjectProperties>,
    ) -> Result<(), ExecutorError> {
        let n = subtasks.len();
        let skill_of = |k: usize| {
            (
                retrieved[k].skill.skill_id.clone(),
                retrieved[k].skill.content.clone(),
            )
        };
        let mut done: Vec<(String, SkillContent)> = Vec::new();
        let mut held: Option<Held> = None;
        let mut corrections = vec![0u32; n];
        let mut tried: Vec<Vec<usize>> = vec![Vec::new(); n];
        let mut offset: Option<[f64; 3]> = None;
        let mut i = 0;
        while i < n {
            // Whether this round's failure is a sweep's object left short of its region.
            let mut short_of_goal = false;
            let subtask = subtasks[i].as_str();
            let current = skill_of(i);
            let content = &current.1;
            let failed = |s: &mut Self, reason: String, corrections: u32| {
                s.reports.truncate(i);
                s.reports.push(SubtaskReport {
                    subtask_text: subtask.to_owned(),
                    skill_id: current.0.clone(),
                    skill_version: retrieved[i].skill.version,
                    outcome: RunOutcome::Failure { reason },
                    corrections,
                });
            };
            let observation = self.observe(subtask)?;
            let mut scene = scene_from_observation(&observation, properties)?;
            for o in &mut scene {
                if let Some(t) = self.turns.get(&o.name) {
                    o.symmetry_turn_rad = *t;
                }
            }
            if let Some(h) = &held
                && let Some(o) = scene.iter_mut().find(|o| o.name == h.object)
            {
                o.world_from_object = h.world_from_object_at_grasp;
            }
            // Adapt: grasp candidates and trajectory candidates.
            let (mut candidates, following, grasps) = {
                let _t = timed(self.timings, "adapt");
                let mut following = Vec::new();
                if content.phase == Phase::Grasp {
                    for k in i + 1..n {
                        let s = skill_of(k);
                        if s.1.phase == Phase::Grasp {
                            break;
                        }
                        let release = s.1.release_after;
                        following.push(s);
                        if release {
                            break;
                        }
                    }
                }
                let mut rng = ChaCha8Rng::seed_from_u64(
                    self.params.seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
                );
                let grasps = if content.phase == Phase::Grasp {
                    grasp_candidates(
                        content,
                        self.params.grasp_candidates,
                        &self.params.grasp_pad,
                        &mut rng,
                    )
                } else {
                    Vec::new()
                };
                let r = trajectory_candidates(
                    subtask,
                    &done,
                    &current,
                    &following,
                    &scene,
                    &grasps,
                    &self.params.adapt,
                );
                match r {
                    Ok(c) => (c, following, grasps),
                    Err(e) => {
                        failed(self, e.to_string(), corrections[i]);
                        return Err(e);
                    }
                }
            };
            // Feasibility: rank, take the best not tried yet.
            let (pick, steps) = {
                let _t = timed(self.timings, "feasibility");
                let mut excluded = BTreeSet::new();
                for s in std::iter::once(&current).chain(&following) {
                    excluded.insert(s.1.master.name.clone());
                    excluded.insert(s.1.slave.name.clone());
                }
                if let Some(h) = &held {
                    excluded.insert(h.object.clone());
                }
                let mut fp = self.params.feasibility;
                fp.initial_width_m = observation.gripper.width_m;
                let monitor = self.params.monitor;
                let score = |scene: &[SceneObject], candidates: &[_]| -> Vec<_> {
                    let shapes = scene_shapes(scene, fp.table_z_m);
                    let shape_of = |name: &str| shapes.iter().find(|s| s.name == name).cloned();
                    // What the candidate carries: a grasp's object once the fingers close on
                    // it (a grasp that encloses it), or the object already held.
                    let held_carried = held.as_ref().filter(|h| h.encloses).and_then(|h| {
                        let p = properties.get(&h.object)?;
                        Some(Carried {
                            shape: shape_of(&h.object)?,
                            gripper_from_box: Some(h.gripper_from_object * p.object_from_bbox),
                        })
                    });
                    candidates
                        .iter()
                        .map(|c: &super::TrajectoryCandidate| {
                            let all: Vec<RobotStep> =
                                c.steps.iter().chain(&c.lookahead).cloned().collect();
                            let carried = match &c.grasp {
                                Some(g) => {
                                    let object = &content.master.name;
                                    let props = properties.get(object).unwrap_or(&content.master);
                                    grasp_encloses(
                                        props,
                                        &g.object_from_gripper,
                                        monitor.enclose_margin_m,
                                    )
                                    .then(|| shape_of(object))
                                    .flatten()
                                    .map(|shape| Carried {
                                        shape,
                                        gripper_from_box: None,
                                    })
                                }
                                None => held_carried.clone(),
                            };
                            feasibility_approaching(
                                &observation.gripper.world_from_gripper,
                                &all,
                                &shapes,
                                &excluded,
                                c.grasp.as_ref().map(|_| content.master.name.as_str()),
                                carried.as_ref(),
                                &fp,
                            )
                        })
                        .collect()
                };
                let mut feas = score(&scene, &candidates);
                // Which scene each candidate was planned on: 0 the perceived one, k > 0 the
                // (k−1)-th half-turned variant.
                let mut on_variant = vec![0usize; candidates.len()];
                let mut variants = Vec::new();
                if !feas.iter().any(Feasibility::fully_feasible) {
                    // The objects this subtask and its look-ahead touch, not yet fixed.
                    let objects: Vec<String> = excluded
                        .iter()
                        .filter(|o| !self.variants.contains_key(*o))
                        .cloned()
                        .collect();
                    // Of those, the ones a skill here found symmetric about an axis.
                    let symmetric = symmetric_about_axis(
                        objects.iter().filter(|o| !self.turns.contains_key(*o)),
                        std::iter::once(&current).chain(&following).map(|s| &s.1),
                        &scene,
                    );
                    let tried_variants =
                        scene_variants(&scene, &objects, self.params.max_pose_variants)
                            .into_iter()
                            .chain(symmetry_turn_variants(
                                &scene,
                                &symmetric,
                                self.params.symmetry_turns,
                                self.params.max_pose_variants,
                            ));
                    for v in tried_variants {
                        // A variant the adapter cannot plan on is no candidate.
                        let Ok(c) = trajectory_candidates(
                            subtask,
                            &done,
                            &current,
                            &following,
                            &v.scene,
                            &grasps,
                            &self.params.adapt,
                        ) else {
                            continue;
                        };
                        feas.extend(score(&v.scene, &c));
                        variants.push(v);
                        on_variant.extend(std::iter::repeat_n(variants.len(), c.len()));
                        candidates.extend(c);
                    }
                }
                let order = rank(&feas);
                let pick = order
                    .iter()
                    .copied()
                    .find(|k| !tried[i].contains(k))
                    .unwrap_or(order[0]);
                for (r, &k) in order.iter().enumerate() {
                    self.log.put(
                        Topic::Candidates,
                        &CandidateRecord {
                            subtask,
                            skill_id: &current.0,
                            index: k,
                            object_from_gripper: candidates[k]
                                .grasp
                                .as_ref()
                                .map(|g| g.object_from_gripper),
                            feasibility_fraction: feas[k].fraction,
                            collisions: feas[k].collisions,
                            hard_violation: feas[k].hard_violation(),
                            first_problem: feas[k].first_problem.as_deref(),
                            rank: r,
                            chosen: k == pick,
                        },
                    );
                }
                if feas[pick].hard_violation() {
                    let e = ExecutorError::NoFeasibleCandidate {
                        subtask: subtask.to_owned(),
                        candidates: candidates.len(),
                        best: feas[pick].first_problem.clone().unwrap_or_default(),
                    };
                    failed(self, e.to_string(), corrections[i]);
                    return Err(e);
                }
                tried[i].push(pick);
                if on_variant[pick] > 0 {
                    let v = variants.swap_remove(on_variant[pick] - 1);
                    self.log.put(
                        Topic::Events,
                        &serde_json::json!({ "subtask": subtask,
                            "half_turned": v.object_from_variant.keys().collect::<Vec<_>>(),
                            "turned_about_symmetry_axis": &v.symmetry_turns }),
                    );
                    self.variants.extend(v.object_from_variant);
                    self.turns.extend(v.symmetry_turns);
                    scene = v.scene;
                }
                let steps = match offset.take() {
                    Some(o) => shifted(&candidates[pick].steps, o),
                    None => candidates[pick].steps.clone(),
                };
                (pick, steps)
            };
            // A held master's pose at its grasp: the reference of a displacement goal. Only an
            // enclosing grasp carries the object with the fingers; a closed-finger push (a
            // button pressed) moves the gripper, not the part, as the demo's χ says.
            let master_at_grasp = held
                .as_ref()
                .filter(|h| h.object == content.master.name && h.encloses)
                .and_then(|h| {
                    let o = scene.iter().find(|o| o.name == h.object)?;
                    Some(SceneObject {
                        world_from_object: h.world_from_object_at_grasp,
                        ..o.clone()
                    })
                });
            // Execute and monitor.
            let failure = {
                let _t = timed(self.timings, "execute");
                let speeds = (
                    self.params.feasibility.linear_speed_m_s,
                    self.params.feasibility.angular_speed_rad_s,
                );
                let exec = |s: &mut Self, steps: &[RobotStep]| {
                    execute_steps(
                        &mut *s.robot,
                        subtask,
                        steps,
                        speeds.0,
                        speeds.1,
                        &mut s.log,
                    )
                    .map(|mut o| {
                        apply_to_observation(&mut o, &s.variants);
                        o
                    })
                    .map_err(Self::robot_err(subtask))
                };
                match content.phase {
                    Phase::Grasp => {
                        let grasp = candidates[pick].grasp.clone().ok_or_else(|| {
                            ExecutorError::NotIncremental {
                                subtask: subtask.to_owned(),
                            }
                        })?;
                        let after = match exec(self, &steps) {
                            Ok(o) => o,
                            Err(e) => {
                                failed(self, e.to_string(), corrections[i]);
                                return Err(e);
                            }
                        };
                        let object = &content.master.name;
                        let props = properties.get(object).unwrap_or(&content.master);
                        let encloses = grasp_encloses(
                            props,
                            &grasp.object_from_gripper,
                            self.params.monitor.enclose_margin_m,
                        );
                        let at_grasp = scene
                            .iter()
                            .find(|o| &o.name == object)
                            .map(|o| o.world_from_object)
                            .unwrap_or_else(Isometry3::identity);
                        if encloses && !holding(&after, &self.params.monitor) {
                            Some(Failure {
                                subtask: subtask.to_owned(),
                                phase: Phase::Grasp,
                                what: format!(
                                    "the fingers closed to {:.1} mm on nothing",
                                    after.gripper.width_m * 1e3
                                ),
                                expected_world_from_object: at_grasp,
                                observed_world_from_object: observed_pose(&after, object)?,
                                world_from_gripper: after.gripper.world_from_gripper,
                                holding: false,
                                object_follows: false,
                            })
                        } else {
                            held = Some(Held {
                                object: object.clone(),
                                object_from_gripper: grasp.object_from_gripper,
                                world_from_object_at_grasp: at_grasp,
                                encloses,
                                gripper_from_object: pose_at_close(&steps)
                                    .unwrap_or(after.gripper.world_from_gripper)
                                    .inverse()
                                    * at_grasp,
                            });
                            done.truncate(i);
                            done.push((
                                current.0.clone(),
                                with_fixed_grasp(content, grasp.object_from_gripper),
                            ));
                            None
                        }
                    }
                    Phase::Manipulation => {
                        // Monitor before the release: split at the first opening of the fingers.
                        let open = self.params.adapt.open_width_m * 0.5;
                        let cut = steps
                            .iter()
                            .position(|s| matches!(s, RobotStep::SetGripper { width_m, .. } if *width_m >= open))
                            .unwrap_or(steps.len());
                        // A high-precision skill searches where its motion is blocked
                        // (`contact_search.rs`); the rest of it runs shifted by what it found.
                        let run_before = if content.high_precision {
                            self.execute_searching(subtask, &steps[..cut])
                        } else {
                            exec(self, &steps[..cut]).map(|o| (o, [0.0; 3]))
                        };
                        let (before, found) = match run_before {
                            Ok(o) => o,
                            Err(e) => {
                                failed(self, e.to_string(), corrections[i]);
                                return Err(e);
                            }
                        };
                        let after_steps = shifted(&steps[cut..], found);
                        let check = match &held {
                            Some(h)
                                if h.encloses
                                    && (h.object == content.master.name
                                        || h.object == content.slave.name) =>
                            {
                                let fc = follow_check(
                                    &before,
                                    &h.object,
                                    &h.object_from_gripper,
                                    &self.params.monitor,
                                )?;
                                self.log.put(
                                    Topic::Events,
                                    &serde_json::json!({ "subtask": subtask, "follow_check": &fc }),
                                );
                                (!fc.following).then(|| Failure {
                                    subtask: subtask.to_owned(),
                                    phase: Phase::Manipulation,
                                    what: format!(
                                        "the {} is {:.0} mm from where the gripper carries it",
                                        h.object,
                                        fc.error_m * 1e3
                                    ),
                                    expected_world_from_object: fc.expected_world_from_object,
                                    observed_world_from_object: fc.observed_world_from_object,
                                    world_from_gripper: before.gripper.world_from_gripper,
                                    holding: holding(&before, &self.params.monitor),
                                    object_follows: false,
                                })
                            }
                            _ => None,
                        };
                        if check.is_none() {
                            if let Err(e) = exec(self, &after_steps) {
                                failed(self, e.to_string(), corrections[i]);
                                return Err(e);
                            }
                            done.truncate(i);
                            done.push(current.clone());
                            if content.release_after {
                                held = None;
                            }
                        }
                        // A sweep: are its objects in the region (`gather_check.rs`)?
                        let lane = stroke_lane(&steps);
                        if check.is_none()
                            && !content.gathered.is_empty()
                            && let Some(lane) = lane
                        {
                            let after = self.observe(subtask)?;
                            let region = &content.master;
                            let world_from_region = observed_pose(&after, &region.name)?;
                            let props = properties.get(&region.name).unwrap_or(region);
                            let tool = properties
                                .get(&content.slave.name)
                                .unwrap_or(&content.slave);
                            let lateral = Vector3::z().cross(&lane.1);
                            let tool_half_width = half_width_across(
                                tool,
                                &observed_pose(&after, &tool.name)?,
                                &lateral,
                            );
                            let g = gather_check(
                                &after,
                                &content.gathered,
                                props,
                                &world_from_region,
                                lane,
                                tool_half_width,
                            );
                            self.log.put(
                                Topic::Events,
                                &serde_json::json!({ "subtask": subtask, "gather_check": {
                                    "inside": &g.inside, "short": &g.short,
                                    "target": g.target.as_ref().map(|t| &t.object) } }),
                            );
                            g.target.map(|t| {
                                short_of_goal = true;
                                Failure {
                                    subtask: subtask.to_owned(),
                                    phase: Phase::Manipulation,
                                    what: format!(
                                        "{} of {} swept objects short of the {} (the {} furthest back)",
                                        g.short.len(),
                                        g.short.len() + g.inside.len(),
                                        region.name,
                                        t.object
                                    ),
                                    expected_world_from_object: t.world_from_object,
                                    observed_world_from_object: t.world_from_lane_point,
                                    world_from_gripper: after.gripper.world_from_gripper,
                                    holding: true,
                                    object_follows: true,
                                }
                            })
                        } else {
                            check
                        }
                    }
                }
            };
            let failure = match failure {
                Some(f) => Some(f),
                None if content.gathered.is_empty() => {
                    self.check_goal(subtask, &current, properties, master_at_grasp.as_ref())?
                }
                None => None,
            };
            let Some(failure) = failure else {
                self.reports.truncate(i);
                self.reports.push(SubtaskReport {
                    subtask_text: subtask.to_owned(),
                    skill_id: current.0.clone(),
                    skill_version: retrieved[i].skill.version,
                    outcome: RunOutcome::Success,
                    corrections: corrections[i],
                });
                i += 1;
                continue;
            };
            // Correct.
            let _t = timed(self.timings, "correct");
            corrections[i] += 1;
            self.log
                .put(Topic::Events, &serde_json::json!({ "failure": &failure }));
            if corrections[i] > self.params.max_corrections && short_of_goal {
                // The stroke itself ran: the subtask is reported failed with what its
                // corrections left short, and the run goes on (the task's own check judges it).
                self.log.put(
                    Topic::Events,
                    &serde_json::json!({ "subtask": subtask, "corrections_exhausted": &failure.what }),
                );
                let reason = format!(
                    "{}; {} corrections left it so",
                    failure.what, self.params.max_corrections
                );
                failed(self, reason, self.params.max_corrections);
                i += 1;
                continue;
            }
            if corrections[i] > self.params.max_corrections {
                let reason = format!(
                    "{}; {} corrections did not help",
                    failure.what, self.params.max_corrections
                );
                failed(self, reason.clone(), corrections[i] - 1);
                return Err(ExecutorError::CorrectionsExhausted {
                    subtask: subtask.to_owned(),
                    what: reason,
                });
            }
            let (correction, recovery) = correct(self.inputs.reasoner, &failure, corrections[i])?;
            self.log.put(
                Topic::Events,
                &serde_json::json!({ "correction": &correction, "recovery": &recovery }),
            );
            match recovery {
                Recovery::Abort { reason } => {
                    failed(self, reason.clone(), corrections[i]);
                    return Err(ExecutorError::Aborted {
                        subtask: subtask.to_owned(),
                        reason,
                    });
                }
                Recovery::Regrasp => {
                    let steps = back_off(&failure.world_from_gripper, &self.params.adapt);
                    let r = execute_steps(
                        &mut *self.robot,
                        subtask,
                        &steps,
                        self.params.feasibility.linear_speed_m_s,
                        self.params.feasibility.angular_speed_rad_s,
                        &mut self.log,
                    );
                    if let Err(e) = r.map_err(Self::robot_err(subtask)) {
                        failed(self, e.to_string(), corrections[i]);
                        return Err(e);
                    }
                    held = None;
                    // Back to the grasp this subtask depends on; its later subtasks run again.
                    let g = (0..=i)
                        .rev()
                        .find(|&k| retrieved[k].skill.content.phase == Phase::Grasp)
                        .unwrap_or(i);
                    if g != i {
                        corrections[g] = corrections[g].max(corrections[i]);
                    }
                    done.truncate(g);
                    self.reports.truncate(g);
                    i = g;
                }
                Recovery::Retry { offset_m } => {
                    offset = Some(offset_m);
                }
            }
        }
        Ok(())
    }
}
