//! `fmimic skill run`: a task run by the edge executor on a simulated robot whose bridge is a
//! child process on stdio (no Zenoh), from the skills of a learned task file.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use serde::Serialize;

use fmimic_edge::executor::{ExecutorParams, InMemorySkills, RunInputs, run_task};
use fmimic_edge::robot::{Robot, StdioRobot, Variant, perceived_properties};
use fmimic_shared::model::RunReport;

use crate::env;

/// What to run.
#[derive(Debug, Clone)]
pub struct LocalRun {
    /// Learned task files (`fmimic learn --out`); their skills and plans are the source.
    pub skills: Vec<PathBuf>,
    pub task: String,
    pub variant: Variant,
    pub seed: u64,
    pub instruction: String,
    /// Perception noise of the sim bridge.
    pub noise_mm: f64,
    pub noise_deg: f64,
    pub log: Option<PathBuf>,
}

#[derive(Debug, Clone, Serialize)]
pub struct LocalRunResult {
    pub report: RunReport,
    /// The task's own success predicate (ground truth of the sim).
    pub success: bool,
}

/// The sim bridge in `--stdio` mode as a robot.
pub fn stdio_sim_robot(name: &str, noise_mm: f64, noise_deg: f64) -> Result<StdioRobot> {
    let mut cmd = env::python_module("fmimic_sim.bridge");
    cmd.args(["--stdio", "--robot", name])
        .args(["--noise-mm", &noise_mm.to_string()])
        .args(["--noise-deg", &noise_deg.to_string()]);
    StdioRobot::spawn(name, cmd, Duration::from_secs(60))
        .with_context(|| format!("starting {} (run infra/setup.sh)", env::python().display()))
}

/// Loads learned task files into one in-memory source.
pub fn load_skills(paths: &[PathBuf]) -> Result<InMemorySkills> {
    if paths.is_empty() {
        bail!("no skill file given (--skills F.json)");
    }
    let mut source = InMemorySkills::default();
    for p in paths {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        let file: crate::learn::LearnedTaskFile = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a learned task", p.display()))?;
        source.extend(InMemorySkills::from_learned(file.plan, &file.skills));
    }
    Ok(source)
}

/// Resets the robot to the task and seed, runs the instruction, asks the success predicate.
pub fn run_on(
    robot: &mut dyn Robot,
    source: &InMemorySkills,
    run: &LocalRun,
    log: Option<&Path>,
) -> Result<LocalRunResult> {
    robot
        .reset(&run.task, run.variant, run.seed)
        .with_context(|| format!("resetting the sim to {} seed {}", run.task, run.seed))?;
    let reasoner = fmimic_cloud::reasoner::OfflineReasoner::default();
    let params = ExecutorParams {
        seed: run.seed,
        ..ExecutorParams::default()
    };
    let run_id = format!("{}-{}-{}", robot.name(), run.task, run.seed);
    let perceived = perceived_properties(robot)
        .with_context(|| format!("perceiving the objects of {} seed {}", run.task, run.seed))?;
    let inputs = RunInputs {
        instruction: &run.instruction,
        source,
        reasoner: &reasoner,
        embedder: None,
        perceived_properties: &perceived,
        run_id: &run_id,
    };
    let result = run_task(robot, inputs, &params)?;
    if let Some(path) = log {
        std::fs::write(path, &result.log_mcap)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let success = robot.query_success()?;
    Ok(LocalRunResult {
        report: result.report,
        success,
    })
}

pub fn run(run: &LocalRun, json: bool) -> Result<bool> {
    let source = load_skills(&run.skills)?;
    let mut robot = stdio_sim_robot("local", run.noise_mm, run.noise_deg)?;
    let result = run_on(&mut robot, &source, run, run.log.as_deref())?;
    if json {
        println!("{}", serde_json::to_string_pretty(&result)?);
    } else {
        let r = &result.report;
        println!(
            "{} on {} seed {}: {:?}",
            r.task_text, run.task, run.seed, r.outcome
        );
        for s in &r.subtasks {
            println!(
                "  {:<40} {:<48} corrections {} {:?}",
                s.subtask_text, s.skill_id, s.corrections, s.outcome
            );
        }
        let t: Vec<String> = r
            .step_timings_s
            .iter()
            .map(|(k, v)| format!("{k} {v:.2} s"))
            .collect();
        println!("timing: {}", t.join(", "));
        println!("success (sim predicate): {}", result.success);
    }
    Ok(result.success)
}
