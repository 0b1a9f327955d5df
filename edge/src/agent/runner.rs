//! How an edge runs a task: the [`TaskRunner`] trait, and its default, [`OpenLoopRunner`]:
//! retrieve the instruction's plan and skills from the cache by text similarity (BM25 over the
//! cached plans' and skills' task / subtask texts, the paper's retrieval step I), adapt them to
//! the observed scene (`adapter::plan_open_loop`), execute the steps on the robot, and ask the
//! sim bridge's success predicate.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use fmimic_shared::model::{
    Phase, Plan, RunOutcome, RunReport, Skill, SkillContent, SubtaskReport,
};
use fmimic_shared::text::Bm25;
use fmimic_shared::validate::SCHEMA_VERSION;

use super::SkillCache;
use crate::adapter::{AdaptParams, RobotStep, SceneObject, plan_open_loop};
use crate::robot::Robot;

/// Runs one instruction on a robot from the skills in the cache. Never fails: what went
/// wrong is the report's outcome.
pub trait TaskRunner: Send + Sync {
    fn run(&self, instruction: &str, cache: &SkillCache, robot: &mut dyn Robot) -> RunReport;
}

/// Settings of [`OpenLoopRunner`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OpenLoopOptions {
    pub max_linear_speed_m_s: f64,
    pub max_angular_speed_rad_s: f64,
    /// Ask the bridge's success predicate at the end (a sim robot only).
    pub query_success: bool,
    pub adapt: AdaptParams,
}

impl Default for OpenLoopOptions {
    fn default() -> Self {
        Self {
            max_linear_speed_m_s: 0.25,
            max_angular_speed_rad_s: 1.5,
            query_success: true,
            adapt: AdaptParams::default(),
        }
    }
}

/// The default runner: the open-loop plan of the best-matching cached skills.
#[derive(Debug, Default)]
pub struct OpenLoopRunner {
    pub options: OpenLoopOptions,
    runs: AtomicU64,
}

impl OpenLoopRunner {
    pub fn new(options: OpenLoopOptions) -> Self {
        Self {
            options,
            runs: AtomicU64::new(0),
        }
    }
}

fn now_unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

fn best(scores: &[f64]) -> Option<usize> {
    scores
        .iter()
        .enumerate()
        .filter(|(_, s)| **s > 0.0)
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| i)
}

/// The skills of an instruction, in execution order: the best cached plan's subtasks each
/// matched to the best skill of that task, else the best-matching task's skills (grasps
/// first).
pub fn select_skills(instruction: &str, plans: &[Plan], skills: &[Skill]) -> Vec<Skill> {
    let plan_index = Bm25::new(
        &plans
            .iter()
            .map(|p| p.task_text.as_str())
            .collect::<Vec<_>>(),
    );
    if let Some(p) = best(&plan_index.scores(instruction)) {
        let plan = &plans[p];
        let of_task: Vec<&Skill> = skills
            .iter()
            .filter(|s| s.content.task_text == plan.task_text)
            .collect();
        if !of_task.is_empty() {
            let index = Bm25::new(
                &of_task
                    .iter()
                    .map(|s| s.content.subtask_text.as_str())
                    .collect::<Vec<_>>(),
            );
            let chosen: Vec<Skill> = plan
                .subtasks
                .iter()
                .filter_map(|sub| {
                    of_task
                        .iter()
                        .position(|s| &s.content.subtask_text == sub)
                        .or_else(|| best(&index.scores(sub)))
                        .map(|i| of_task[i].clone())
                })
                .collect();
            if !chosen.is_empty() {
                return chosen;
            }
        }
    }
    let task_index = Bm25::new(
        &skills
            .iter()
            .map(|s| format!("{} {}", s.content.task_text, s.content.subtask_text))
            .collect::<Vec<_>>(),
    );
    let Some(i) = best(&task_index.scores(instruction)) else {
        return Vec::new();
    };
    let task = &skills[i].content.task_text;
    let mut chosen: Vec<Skill> = skills
        .iter()
        .filter(|s| &s.content.task_text == task)
        .cloned()
        .collect();
    chosen.sort_by_key(|s| (s.content.phase != Phase::Grasp, s.skill_id.clone()));
    chosen
}

impl TaskRunner for OpenLoopRunner {
    fn run(&self, instruction: &str, cache: &SkillCache, robot: &mut dyn Robot) -> RunReport {
        let started = Instant::now();
        let started_unix_ms = now_unix_ms();
        let n = self.runs.fetch_add(1, Ordering::Relaxed);
        let run_id = format!("{}-{started_unix_ms}-{n}", robot.name());
        let mut timings = BTreeMap::new();
        let mut lap = Instant::now();
        let mut time = |name: &str, timings: &mut BTreeMap<String, f64>| {
            timings.insert(name.to_owned(), lap.elapsed().as_secs_f64());
            lap = Instant::now();
        };

        let retrieved = cache
            .plans()
            .and_then(|plans| Ok((plans, cache.published_skills()?)))
            .map(|(plans, skills)| select_skills(instruction, &plans, &skills));
        time("retrieve", &mut timings);
        let skills = retrieved.unwrap_or_default();
        let outcome = (|| -> Result<bool, String> {
            if skills.is_empty() {
                return Err(format!("no cached skill matches {instruction:?}"));
            }
            let observation = robot.observe().map_err(|e| e.to_string())?;
            let scene: Vec<SceneObject> = observation
                .objects
                .iter()
                .map(|o| SceneObject {
                    name: o.name.clone(),
                    world_from_object: o.world_from_object,
                    properties: None,
                    symmetry_turn_rad: 0.0,
                })
                .collect();
            let plan_input: Vec<(String, SkillContent)> = skills
                .iter()
                .map(|s| (s.skill_id.clone(), s.content.clone()))
                .collect();
            let plan = plan_open_loop(&plan_input, &scene, &self.options.adapt)
                .map_err(|e| e.to_string())?;
            time("plan", &mut timings);
            for step in &plan.steps {
                match step {
                    RobotStep::SetGripper {
                        width_m,
                        max_force_n,
                    } => robot.set_gripper(*width_m, *max_force_n).map(|_| ()),
                    RobotStep::MoveTo {
                        world_from_gripper, ..
                    } => robot
                        .move_to(
                            world_from_gripper,
                            self.options.max_linear_speed_m_s,
                            self.options.max_angular_speed_rad_s,
                        )
                        .map(|_| ()),
                }
                .map_err(|e| e.to_string())?;
            }
            time("execute", &mut timings);
            if !self.options.query_success {
                return Ok(true);
            }
            let ok = robot.query_success().map_err(|e| e.to_string())?;
            time("success_check", &mut timings);
            Ok(ok)
        })();
        let outcome = match outcome {
            Ok(true) => RunOutcome::Success,
            Ok(false) => RunOutcome::Failure {
                reason: "the task's success predicate does not hold".into(),
            },
            Err(reason) => RunOutcome::Failure {
                reason: truncate(reason),
            },
        };
        RunReport {
            schema_version: SCHEMA_VERSION,
            run_id,
            robot: robot.name().to_owned(),
            task_text: truncate(instruction.to_owned()),
            started_unix_ms,
            duration_s: started.elapsed().as_secs_f64(),
            subtasks: skills
                .iter()
                .map(|s| SubtaskReport {
                    subtask_text: s.content.subtask_text.clone(),
                    skill_id: s.skill_id.clone(),
                    skill_version: s.version,
                    // The open-loop runner does not monitor subtasks: each shares the run's end.
                    outcome: outcome.clone(),
                    corrections: 0,
                })
                .collect(),
            outcome,
            step_timings_s: timings,
            log: None,
            sim_success: None,
        }
    }
}

fn truncate(mut s: String) -> String {
    let max = fmimic_shared::validate::MAX_TEXT_BYTES;
    if s.len() > max {
        let mut cut = max;
        while !s.is_char_boundary(cut) {
            cut -= 1;
        }
        s.truncate(cut);
    }
    s
}
