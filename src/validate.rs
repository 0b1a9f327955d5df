//! `fmimic validate`: a validation job on CPU MuJoCo (DESIGN.md "Validate"; the validator's CPU
//! fallback). The candidate versions of a task's skills are run by the edge executor (the same
//! run path as on a robot: retrieval, candidates, feasibility, monitoring, corrections) on N
//! seeded scenes of the task's sim scene, through the sim bridge with perception noise. The
//! success rate is recorded on every version (→ validated), and the versions whose rate reaches
//! the threshold are published to the fleet; the others stay validated, not published.

use std::path::Path;

use anyhow::{Context, Result, bail};
use serde::Serialize;

use fmimic_cloud::bank::{BANK_FILE, Bank};
use fmimic_edge::executor::{InMemorySkills, SkillRecord};
use fmimic_edge::robot::{Robot, Variant};
use fmimic_shared::model::{RunOutcome, SkillStatus, ValidationSummary};

use crate::run_local::{LocalRun, LocalRunResult, Perception, run_on, stdio_sim_robot};

/// The backend name recorded in each [`ValidationSummary`].
pub const CPU_BACKEND: &str = "mujoco-cpu (edge executor over the sim bridge)";

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValidationOptions {
    pub episodes: u32,
    /// Seeds `first_seed`, `first_seed + 1`, …: keep them apart from demo and eval seeds.
    pub first_seed: u64,
    /// Perception noise and per-episode bias of the sim bridge.
    pub perception: Perception,
    /// The success rate a version needs to be published.
    pub publish_threshold: f64,
}

impl Default for ValidationOptions {
    fn default() -> Self {
        Self {
            episodes: 5,
            first_seed: 500,
            perception: Perception::default(),
            publish_threshold: 0.6,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct ValidationEpisode {
    pub seed: u64,
    pub success: bool,
    /// Why the episode failed, when it did.
    pub error: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ValidationResult {
    pub sim_task: String,
    pub summary: ValidationSummary,
    pub success_rate: f64,
    pub episodes: Vec<ValidationEpisode>,
    /// The versions validated, in the order given.
    pub skills: Vec<(String, u32)>,
    pub published: bool,
    /// The sim bridge's perception noise and bias the episodes ran with.
    pub perception: Perception,
}

/// Why a finished run does not count as a success, if it does not.
pub fn episode_error(result: &LocalRunResult) -> Option<String> {
    match (&result.report.outcome, result.success) {
        (_, true) => None,
        (RunOutcome::Failure { reason }, false) => Some(reason.clone()),
        (RunOutcome::Success, false) => {
            Some("the run finished but the task's goal is not reached".into())
        }
    }
}

/// Runs `instruction` from `source` on `episodes` seeds of `sim_task`; a bridge that stops
/// answering is restarted and its episode counted as failed.
pub fn rollouts(
    source: &InMemorySkills,
    sim_task: &str,
    instruction: &str,
    options: &ValidationOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<ValidationEpisode>> {
    let mut robot = stdio_sim_robot("validator", options.perception)?;
    let mut episodes = Vec::with_capacity(options.episodes as usize);
    for k in 0..u64::from(options.episodes) {
        let seed = options.first_seed + k;
        let run = LocalRun {
            skills: Vec::new(),
            task: sim_task.to_owned(),
            variant: Variant::Seen,
            seed,
            instruction: instruction.to_owned(),
            perception: options.perception,
            log: None,
        };
        let episode = match run_on(&mut robot, source, &run, None) {
            Ok(r) => ValidationEpisode {
                seed,
                success: r.success,
                error: episode_error(&r),
            },
            Err(e) => {
                if robot.query_success().is_err() {
                    robot = stdio_sim_robot("validator", options.perception)?;
                }
                ValidationEpisode {
                    seed,
                    success: false,
                    error: Some(format!("{e:#}")),
                }
            }
        };
        progress(&format!(
            "validating {sim_task} seed {seed}: {}",
            if episode.success {
                "success"
            } else {
                "failure"
            }
        ));
        episodes.push(episode);
    }
    Ok(episodes)
}

/// The versions to validate as an executor source, with the bank's plans.
pub fn validation_source(bank: &Bank, versions: &[(String, u32)]) -> Result<InMemorySkills> {
    if versions.is_empty() {
        bail!("no skill version to validate");
    }
    let mut source = InMemorySkills {
        skills: Vec::with_capacity(versions.len()),
        plans: bank.plans()?,
    };
    for (id, version) in versions {
        let skill = bank.skill(id, Some(*version))?;
        if skill.status != SkillStatus::Candidate {
            bail!(
                "skill {id}@{version} is {:?}: only candidates are validated",
                skill.status
            );
        }
        source.skills.push(SkillRecord {
            skill_id: skill.skill_id,
            version: skill.version,
            status: skill.status,
            content: skill.content,
        });
    }
    Ok(source)
}

fn check_options(options: &ValidationOptions) -> Result<()> {
    options.perception.check()?;
    if options.episodes == 0 {
        bail!("--episodes: at least 1");
    }
    if !(0.0..=1.0).contains(&options.publish_threshold) {
        bail!(
            "--threshold {}: expected a success rate in [0, 1]",
            options.publish_threshold
        );
    }
    Ok(())
}

/// Runs the validation episodes of `source` (from [`validation_source`]) on `sim_task`.
pub fn run_validation(
    source: &InMemorySkills,
    sim_task: &str,
    instruction: Option<&str>,
    options: &ValidationOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<(ValidationSummary, Vec<ValidationEpisode>)> {
    check_options(options)?;
    let instruction = match (instruction, source.skills.first()) {
        (Some(text), _) => text.to_owned(),
        (None, Some(first)) => first.content.task_text.clone(),
        (None, None) => bail!("no skill version to validate"),
    };
    let episodes = rollouts(source, sim_task, &instruction, options, progress)?;
    let successes = episodes.iter().filter(|e| e.success).count() as u32;
    let summary = ValidationSummary {
        episodes: options.episodes,
        successes,
        first_seed: options.first_seed,
        backend: CPU_BACKEND.into(),
    };
    Ok((summary, episodes))
}

/// Records `summary` on every version (→ validated) and publishes them all when the success
/// rate reaches the threshold; returns whether they were published.
pub fn record_validation(
    bank: &mut Bank,
    versions: &[(String, u32)],
    summary: &ValidationSummary,
    publish_threshold: f64,
) -> Result<bool> {
    let rate = f64::from(summary.successes) / f64::from(summary.episodes.max(1));
    let published = summary.episodes > 0 && rate >= publish_threshold;
    let now = crate::now_unix_ms();
    for (id, version) in versions {
        bank.set_status(
            id,
            *version,
            SkillStatus::Validated,
            Some(summary.clone()),
            now,
        )?;
        if published {
            bank.set_status(id, *version, SkillStatus::Published, None, now)?;
        }
    }
    Ok(published)
}

/// Validates the given versions together (the skills of one task) on `sim_task`, records the
/// summary on each, and publishes them when the success rate reaches the threshold.
pub fn validate_versions(
    bank: &mut Bank,
    versions: &[(String, u32)],
    sim_task: &str,
    instruction: Option<&str>,
    options: &ValidationOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<ValidationResult> {
    check_options(options)?;
    let source = validation_source(bank, versions)?;
    let (summary, episodes) = run_validation(&source, sim_task, instruction, options, progress)?;
    let published = record_validation(bank, versions, &summary, options.publish_threshold)?;
    Ok(ValidationResult {
        sim_task: sim_task.to_owned(),
        success_rate: f64::from(summary.successes) / f64::from(summary.episodes),
        summary,
        episodes,
        skills: versions.to_vec(),
        published,
        perception: options.perception,
    })
}

/// `fmimic validate` arguments.
#[derive(Debug, clap::Args)]
pub struct ValidateArgs {
    /// Skill versions to validate together, `ID` (its newest version) or `ID@VERSION`.
    #[arg(required = true)]
    pub skills: Vec<String>,
    /// The sim task whose scenes the skills are validated on.
    #[arg(long)]
    pub task: String,
    /// The instruction to run (default: the first skill's task text).
    #[arg(long)]
    pub instruction: Option<String>,
    #[arg(long, default_value_t = ValidationOptions::default().episodes)]
    pub episodes: u32,
    /// First validation seed.
    #[arg(long, default_value_t = ValidationOptions::default().first_seed)]
    pub seed: u64,
    #[command(flatten)]
    pub perception: Perception,
    /// Success rate needed to publish.
    #[arg(long, default_value_t = ValidationOptions::default().publish_threshold)]
    pub threshold: f64,
    #[arg(long)]
    pub json: bool,
}

fn parse_version(bank: &Bank, text: &str) -> Result<(String, u32)> {
    match text.split_once('@') {
        Some((id, v)) => {
            let version = v
                .parse::<u32>()
                .with_context(|| format!("{text:?}: the version after @ is not a number"))?;
            Ok((id.to_owned(), version))
        }
        None => {
            let skill = bank.skill(text, None)?;
            Ok((skill.skill_id, skill.version))
        }
    }
}

pub fn cli(data_dir: &Path, args: ValidateArgs) -> Result<()> {
    let path = data_dir.join(BANK_FILE);
    let mut bank = Bank::open(&path).with_context(|| format!("{}", path.display()))?;
    let versions = args
        .skills
        .iter()
        .map(|s| parse_version(&bank, s))
        .collect::<Result<Vec<_>>>()?;
    let options = ValidationOptions {
        episodes: args.episodes,
        first_seed: args.seed,
        perception: args.perception,
        publish_threshold: args.threshold,
    };
    let result = validate_versions(
        &mut bank,
        &versions,
        &args.task,
        args.instruction.as_deref(),
        &options,
        &mut |line| eprintln!("  {line}"),
    )?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
    } else {
        println!(
            "{}: {}/{} episodes succeeded ({}; {}), {}",
            result.sim_task,
            result.summary.successes,
            result.summary.episodes,
            result.summary.backend,
            result.perception,
            if result.published {
                "published"
            } else {
                "validated, not published (under the threshold)"
            }
        );
        for e in result.episodes.iter().filter(|e| !e.success) {
            println!(
                "  seed {}: {}",
                e.seed,
                e.error.as_deref().unwrap_or("failed")
            );
        }
    }
    Ok(())
}
