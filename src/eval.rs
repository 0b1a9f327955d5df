//! `fmimic eval`: success of learned skills on fresh seeds of the sim tasks (seen variant).
//!
//! For each task: the scripted demonstrator records demos on seeds 0, 1, … (as many as the
//! largest `--demos` count); for each count n the first n demos are grounded and learned
//! through the real learn path (`learn::learn_demos`, offline reasoner), stored in the bank of
//! an in-process fleet (`LocalFleet`: cloud service, edge agent, sim robot, over loopback
//! Zenoh) and published (the versions of the same skills published before are retired), and,
//! once in the edge's cache, run by the edge — asked over the bus, as `fmimic run` would —
//! with the edge executor (three-step retrieval among every task's skills in the cache,
//! candidates, feasibility, monitoring, corrections) on the simulated robot with perception
//! noise, on seeds `--seed`, `--seed + 1`, …, which must not overlap the demo seeds. The
//! task's own success predicate (sim ground truth) decides each episode.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde::Serialize;

use fmimic_cloud::learner::LearnedTask;
use fmimic_cloud::service::publish_without_validation;
use fmimic_edge::robot::Variant;
use fmimic_shared::model::SkillStatus;
use fmimic_shared::protocol::SimScene;

use crate::learn::learn_demos;
use crate::local_fleet::{LocalFleet, LocalFleetOptions, RunRow};
use crate::sim::{RecordRequest, record};

#[derive(Debug, Clone)]
pub struct EvalOptions {
    pub tasks: Vec<String>,
    /// Demo counts to learn from (e.g. 1 and 5).
    pub demos: Vec<usize>,
    pub episodes: u32,
    /// First evaluation seed.
    pub seed: u64,
    pub noise_mm: f64,
    pub noise_deg: f64,
    /// Recording resolution and rate of the demos.
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    /// Where demos and run logs are written.
    pub work_dir: PathBuf,
}

#[derive(Debug, Clone, Serialize)]
pub struct DemoCountResult {
    pub demos: usize,
    pub success: f64,
    pub episodes: Vec<RunRow>,
    /// Learning failures are reported instead of episodes.
    pub learn_error: Option<String>,
    /// Mean reproduction error of the accepted programs (mm), per skill id.
    pub reproduction_error_mm: BTreeMap<String, Option<f64>>,
    pub timing_s: BTreeMap<String, f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct TaskResult {
    /// Success with the largest demo count.
    pub success: f64,
    /// Success by demo count.
    pub by_demos: BTreeMap<usize, DemoCountResult>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Overall {
    /// Mean over tasks with the largest demo count.
    pub success: f64,
    pub by_demos: BTreeMap<usize, f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    pub first_seed: u64,
    pub episodes: u32,
    pub noise_mm: f64,
    pub noise_deg: f64,
    pub tasks: BTreeMap<String, TaskResult>,
    pub overall: Overall,
}

fn check(options: &EvalOptions) -> Result<usize> {
    if options.tasks.is_empty() {
        bail!("--tasks: no task given");
    }
    if options.demos.is_empty() || options.demos.contains(&0) {
        bail!("--demos: expected demo counts of at least 1, e.g. 1,5");
    }
    if options.episodes == 0 {
        bail!("--episodes: at least 1");
    }
    let max_demos = options.demos.iter().copied().max().unwrap_or(1);
    if options.seed < max_demos as u64 {
        bail!(
            "--seed {}: evaluation seeds must not be demo seeds (0..{max_demos})",
            options.seed
        );
    }
    Ok(max_demos)
}

/// Recording settings of the demos.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DemoFormat {
    pub width: u32,
    pub height: u32,
    pub fps: f64,
}

/// Records `count` demos of `task` (seen variant, seeds 0..count) into `dir`, reusing
/// recordings already there.
pub fn record_demos(
    dir: &Path,
    task: &str,
    count: usize,
    format: DemoFormat,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut paths = Vec::with_capacity(count);
    for seed in 0..count as u64 {
        let path = dir.join(format!(
            "{task}-seen-{seed}-{}x{}-{}hz.mcap",
            format.width, format.height, format.fps
        ));
        if !path.exists() {
            let partial = path.with_extension("mcap.partial");
            let reached = record(
                &RecordRequest {
                    task,
                    variant: "seen",
                    seed,
                    width: format.width,
                    height: format.height,
                    fps: format.fps,
                    extra: &[],
                },
                &partial,
            )?;
            if !reached {
                bail!("{task} seed {seed}: the scripted demonstrator did not reach the goal");
            }
            std::fs::rename(&partial, &path)
                .with_context(|| format!("moving the recording to {}", path.display()))?;
        }
        paths.push(path);
    }
    Ok(paths)
}

/// Publishes the learned versions for the evaluation (retiring the versions of the same
/// skills published before, so the edge runs only these) and waits for them in the edge's cache.
fn publish_for_eval(fleet: &LocalFleet, learned: &LearnedTask) -> Result<Vec<(String, u32)>> {
    let now = crate::now_unix_ms();
    let versions = fleet.with_bank(|bank| -> Result<Vec<(String, u32)>> {
        let stored = bank.insert_learned(learned, now)?;
        let mut versions = Vec::with_capacity(stored.len());
        for s in &stored {
            for old in bank.skill_versions(&s.skill_id)? {
                if old.version != s.version && old.status == SkillStatus::Published {
                    bank.set_status(&old.skill_id, old.version, SkillStatus::Retired, None, now)?;
                }
            }
            if s.status != SkillStatus::Published {
                publish_without_validation(bank, &s.skill_id, s.version, now)?;
            }
            versions.push((s.skill_id.clone(), s.version));
        }
        Ok(versions)
    })??;
    fleet.wait_until_cached(
        &versions,
        &[learned.plan.plan_id.as_str()],
        Duration::from_secs(10),
    )?;
    Ok(versions)
}

fn evaluate_count(
    options: &EvalOptions,
    fleet: &LocalFleet,
    task: &str,
    demos: &[PathBuf],
    progress: &mut dyn FnMut(&str),
) -> Result<DemoCountResult> {
    let mut timing_s = BTreeMap::new();
    let reasoner = fmimic_cloud::reasoner::OfflineReasoner::default();
    let started = Instant::now();
    let learned = learn_demos(demos, None, &reasoner);
    timing_s.insert("learn".into(), started.elapsed().as_secs_f64());
    let failed = |e: anyhow::Error, timing_s| DemoCountResult {
        demos: demos.len(),
        success: 0.0,
        episodes: Vec::new(),
        learn_error: Some(format!("{e:#}")),
        reproduction_error_mm: BTreeMap::new(),
        timing_s,
    };
    let (learned, summary) = match learned {
        Ok(l) => l,
        Err(e) => return Ok(failed(e, timing_s)),
    };
    let reproduction_error_mm = summary
        .skills
        .iter()
        .map(|s| (s.skill_id.clone(), s.reproduction_error_mm))
        .collect();
    let t0 = Instant::now();
    if let Err(e) = publish_for_eval(fleet, &learned) {
        return Ok(failed(e.context("publishing to the fleet"), timing_s));
    }
    timing_s.insert("publish_to_edge_cache".into(), t0.elapsed().as_secs_f64());
    let mut episodes = Vec::with_capacity(options.episodes as usize);
    let run_started = Instant::now();
    for k in 0..u64::from(options.episodes) {
        let seed = options.seed + k;
        let scene = SimScene {
            task: task.to_owned(),
            variant: Variant::Seen,
            seed,
        };
        let t0 = Instant::now();
        let result = fleet.run(&learned.plan.task_text, scene, 600.0)?;
        let episode = RunRow::new(seed, &result, t0.elapsed().as_secs_f64());
        progress(&format!(
            "{task} ({} demos) seed {seed}: {}",
            demos.len(),
            if episode.success {
                "success"
            } else {
                "failure"
            }
        ));
        episodes.push(episode);
    }
    timing_s.insert("run".into(), run_started.elapsed().as_secs_f64());
    let successes = episodes.iter().filter(|e| e.success).count();
    Ok(DemoCountResult {
        demos: demos.len(),
        success: successes as f64 / episodes.len() as f64,
        episodes,
        learn_error: None,
        reproduction_error_mm,
        timing_s,
    })
}

/// Runs the evaluation; `progress` gets one line per finished step.
pub fn run(options: &EvalOptions, progress: &mut dyn FnMut(&str)) -> Result<EvalReport> {
    let max_demos = check(options)?;
    let fleet_dir = options.work_dir.join("fleet");
    if fleet_dir.exists() {
        std::fs::remove_dir_all(&fleet_dir).with_context(|| {
            format!(
                "clearing the last evaluation's fleet {}",
                fleet_dir.display()
            )
        })?;
    }
    progress("starting the cloud, an edge agent and a sim robot in this process");
    let fleet = LocalFleet::start(&LocalFleetOptions {
        robot: "eval".into(),
        perception: crate::run_local::Perception {
            noise_mm: options.noise_mm,
            noise_deg: options.noise_deg,
            bias_mm: 0.0,
            bias_deg: 0.0,
        },
        dir: fleet_dir,
    })?;
    let mut tasks = BTreeMap::new();
    for task in &options.tasks {
        progress(&format!("{task}: recording {max_demos} demo(s)"));
        let format = DemoFormat {
            width: options.width,
            height: options.height,
            fps: options.fps,
        };
        let paths = record_demos(&options.work_dir.join("demos"), task, max_demos, format)?;
        let mut by_demos = BTreeMap::new();
        for &n in &options.demos {
            progress(&format!("{task}: learning from {n} demo(s)"));
            let result = evaluate_count(options, &fleet, task, &paths[..n], progress)?;
            by_demos.insert(n, result);
        }
        let success = by_demos.get(&max_demos).map_or(0.0, |r| r.success);
        tasks.insert(task.clone(), TaskResult { success, by_demos });
    }
    let mean = |n: usize| {
        let v: Vec<f64> = tasks
            .values()
            .filter_map(|t| t.by_demos.get(&n).map(|r| r.success))
            .collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let by_demos = options.demos.iter().map(|&n| (n, mean(n))).collect();
    Ok(EvalReport {
        first_seed: options.seed,
        episodes: options.episodes,
        noise_mm: options.noise_mm,
        noise_deg: options.noise_deg,
        overall: Overall {
            success: mean(max_demos),
            by_demos,
        },
        tasks,
    })
}

pub fn print_table(report: &EvalReport, demos: &[usize]) {
    print!("{:<24}", "task");
    for n in demos {
        print!(" {:>10}", format!("{n} demo(s)"));
    }
    println!();
    for (task, r) in &report.tasks {
        print!("{task:<24}");
        for n in demos {
            match r.by_demos.get(n) {
                Some(c) if c.learn_error.is_some() => print!(" {:>10}", "no skill"),
                Some(c) => print!(" {:>10.2}", c.success),
                None => print!(" {:>10}", "-"),
            }
        }
        println!();
    }
    print!("{:<24}", "overall");
    for n in demos {
        print!(
            " {:>10.2}",
            report.overall.by_demos.get(n).copied().unwrap_or(0.0)
        );
    }
    println!();
    println!(
        "({} episodes per cell, seeds {}..{}, perception noise {} mm / {}°)",
        report.episodes,
        report.first_seed,
        report.first_seed + u64::from(report.episodes),
        report.noise_mm,
        report.noise_deg
    );
    for (task, r) in &report.tasks {
        for c in r.by_demos.values() {
            if let Some(e) = &c.learn_error {
                println!("{task} ({} demos): {e}", c.demos);
            }
        }
    }
}

/// The default work directory of an evaluation under the data directory.
pub fn default_work_dir(data_dir: &Path) -> PathBuf {
    data_dir.join("eval")
}

/// `fmimic eval` arguments.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// Tasks (comma-separated), or `all` for the whole suite.
    #[arg(long, value_delimiter = ',', default_value = "pick_up_cup")]
    pub tasks: Vec<String>,
    /// Demo counts to learn from (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "1,5")]
    pub demos: Vec<usize>,
    /// Evaluation episodes per task and demo count.
    #[arg(long, default_value_t = 20)]
    pub episodes: u32,
    /// First evaluation seed (demos use seeds 0, 1, …).
    #[arg(long, default_value_t = 1000)]
    pub seed: u64,
    /// Perception noise of the simulated robot's object poses.
    #[arg(long, default_value_t = 5.0)]
    pub noise_mm: f64,
    #[arg(long, default_value_t = 2.0)]
    pub noise_deg: f64,
    #[arg(long, default_value_t = 320)]
    pub width: u32,
    #[arg(long, default_value_t = 240)]
    pub height: u32,
    #[arg(long, default_value_t = 10.0)]
    pub fps: f64,
    /// Print the report as JSON (`tasks.<task>.success`, `overall.success`).
    #[arg(long)]
    pub json: bool,
}

/// The task suite's names (`fmimic sim tasks --json`).
fn all_tasks() -> Result<Vec<String>> {
    let output = crate::env::python_module("fmimic_sim")
        .args(["tasks", "--json"])
        .output()
        .context("listing the sim tasks (run infra/setup.sh)")?;
    if !output.status.success() {
        bail!(
            "fmimic sim tasks failed: {}",
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    let value: serde_json::Value =
        serde_json::from_slice(&output.stdout).context("fmimic sim tasks --json: not JSON")?;
    let names = match &value {
        serde_json::Value::Array(items) => items
            .iter()
            .filter_map(|t| t.get("name").and_then(|n| n.as_str()).map(str::to_owned))
            .collect(),
        serde_json::Value::Object(map) => map.keys().cloned().collect(),
        _ => Vec::new(),
    };
    if names.is_empty() {
        bail!("fmimic sim tasks --json: no task names in {value}");
    }
    Ok(names)
}

pub fn cli(data_dir: &Path, args: EvalArgs) -> Result<()> {
    let tasks = if args.tasks.iter().any(|t| t == "all") {
        all_tasks()?
    } else {
        args.tasks
    };
    let options = EvalOptions {
        tasks,
        demos: args.demos,
        episodes: args.episodes,
        seed: args.seed,
        noise_mm: args.noise_mm,
        noise_deg: args.noise_deg,
        width: args.width,
        height: args.height,
        fps: args.fps,
        work_dir: default_work_dir(data_dir),
    };
    let report = run(&options, &mut |line| eprintln!("  {line}"))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_table(&report, &options.demos);
    }
    Ok(())
}
