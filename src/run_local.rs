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
    /// What the sim bridge's perception gets wrong.
    pub perception: Perception,
    pub log: Option<PathBuf>,
}

/// Largest noise σ and bias the sim bridge takes (its own limits on `--noise-mm` and the rest).
pub const PERCEPTION_MAX_MM: f64 = 100.0;
pub const PERCEPTION_MAX_DEG: f64 = 90.0;

/// The sim bridge's errors in the object poses it perceives: fresh zero-mean noise on every
/// reply, and a bias that does not average away: one error per object per episode (drawn from
/// the episode's seed), a translation of exactly `bias_mm` in a random direction and a rotation
/// of exactly `bias_deg` about a random axis through the object's origin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, clap::Args)]
pub struct Perception {
    /// Perception noise of the sim bridge: σ of each object position axis, mm, every reply.
    #[arg(long, default_value_t = Perception::default().noise_mm)]
    pub noise_mm: f64,
    /// σ of each object rotation vector axis, degrees, every reply.
    #[arg(long, default_value_t = Perception::default().noise_deg)]
    pub noise_deg: f64,
    /// Perception bias: each object's position error, mm, drawn once per episode.
    #[arg(long, default_value_t = Perception::default().bias_mm)]
    pub bias_mm: f64,
    /// Each object's rotation error, degrees, drawn once per episode.
    #[arg(long, default_value_t = Perception::default().bias_deg)]
    pub bias_deg: f64,
}

impl Default for Perception {
    fn default() -> Self {
        Self {
            noise_mm: 5.0,
            noise_deg: 2.0,
            bias_mm: 0.0,
            bias_deg: 0.0,
        }
    }
}

impl Perception {
    /// Each value against the bridge's limits, named by its flag.
    pub fn check(&self) -> Result<()> {
        for (flag, value, max) in self.flags() {
            if !(value.is_finite() && (0.0..=max).contains(&value)) {
                bail!("{flag} {value}: expected a number in [0, {max}]");
            }
        }
        Ok(())
    }

    fn flags(&self) -> [(&'static str, f64, f64); 4] {
        [
            ("--noise-mm", self.noise_mm, PERCEPTION_MAX_MM),
            ("--noise-deg", self.noise_deg, PERCEPTION_MAX_DEG),
            ("--bias-mm", self.bias_mm, PERCEPTION_MAX_MM),
            ("--bias-deg", self.bias_deg, PERCEPTION_MAX_DEG),
        ]
    }
}

impl std::fmt::Display for Perception {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "perception noise {} mm / {}°, bias {} mm / {}° per episode",
            self.noise_mm, self.noise_deg, self.bias_mm, self.bias_deg
        )
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct LocalRunResult {
    pub report: RunReport,
    /// The task's own success predicate (ground truth of the sim).
    pub success: bool,
}

/// The sim bridge in `--stdio` mode as a robot.
pub fn stdio_sim_robot(name: &str, perception: Perception) -> Result<StdioRobot> {
    perception.check()?;
    let mut cmd = env::python_module("fmimic_sim.bridge");
    cmd.args(["--stdio", "--robot", name]);
    for (flag, value, _) in perception.flags() {
        cmd.args([flag, &value.to_string()]);
    }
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
    let mut robot = stdio_sim_robot("local", run.perception)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perception_defaults_to_noise_without_bias() {
        let p = Perception::default();
        assert_eq!(
            (p.noise_mm, p.noise_deg, p.bias_mm, p.bias_deg),
            (5.0, 2.0, 0.0, 0.0)
        );
        p.check()
            .expect("the default is within the bridge's limits");
    }

    #[test]
    fn perception_out_of_range_names_its_flag() {
        let cases = [
            (
                Perception {
                    bias_mm: -1.0,
                    ..Perception::default()
                },
                "--bias-mm -1",
            ),
            (
                Perception {
                    bias_deg: f64::NAN,
                    ..Perception::default()
                },
                "--bias-deg NaN",
            ),
            (
                Perception {
                    bias_mm: 1000.0,
                    ..Perception::default()
                },
                "--bias-mm 1000",
            ),
            (
                Perception {
                    noise_deg: f64::INFINITY,
                    ..Perception::default()
                },
                "--noise-deg inf",
            ),
        ];
        for (p, want) in cases {
            let e = p.check().expect_err(want).to_string();
            assert!(e.starts_with(want), "{e}");
        }
    }
}
