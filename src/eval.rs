//! `fmimic eval`: success of learned skills on fresh scenes of the sim tasks, measured so that
//! it cannot flatter.
//!
//! For each task the scripted demonstrator records seen-variant demos on the seeds of
//! `--demo-seeds` (not the suite's 0–4 by default); for each demo count n the first n are
//! grounded and learned through the real learn path (offline reasoner), stored in the bank of
//! an in-process fleet (`LocalFleet`: cloud service, edge agent, sim robot, over loopback
//! Zenoh) and published (the versions of the same skills published before are retired), and,
//! once in the edge's cache, run by the edge — asked over the bus, as `fmimic run` would — on
//! episodes `--seed`, `--seed + 1`, … of each variant, with perception noise and, if asked, a
//! steady per-episode bias. Each episode has two outcomes: what the robot's report says, and
//! the task's own success predicate (sim ground truth), which decides success. Their
//! agreement is counted as a matrix (reported × true).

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

use crate::learn::{GroundedInput, ground_for_learning, learn_grounded};
use crate::local_fleet::{LocalFleet, LocalFleetOptions, RunRow};
use crate::sim::{RecordRequest, record};

#[derive(Debug, Clone)]
pub struct EvalOptions {
    pub tasks: Vec<String>,
    /// Demo counts to learn from (e.g. 1 and 5).
    pub demos: Vec<usize>,
    /// The seeds the demos are recorded on, in order; count n takes the first n.
    pub demo_seeds: Vec<u64>,
    pub variants: Vec<Variant>,
    pub episodes: u32,
    /// First evaluation seed.
    pub seed: u64,
    pub noise_mm: f64,
    pub noise_deg: f64,
    /// Steady per-episode perception error of each object (`fmimic sim serve --bias-mm`).
    pub bias_mm: f64,
    pub bias_deg: f64,
    pub format: DemoFormat,
    /// Where demos and run logs are written.
    pub work_dir: PathBuf,
}

/// Reported × true outcomes of a set of episodes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Agreement {
    /// Reported success, task done.
    pub reported_success_true_success: u32,
    /// Reported success, task not done: the report claims too much.
    pub reported_success_true_failure: u32,
    pub reported_failure_true_success: u32,
    pub reported_failure_true_failure: u32,
}

impl Agreement {
    pub fn add(&mut self, row: &RunRow) {
        match (row.reported_success, row.success) {
            (true, true) => self.reported_success_true_success += 1,
            (true, false) => self.reported_success_true_failure += 1,
            (false, true) => self.reported_failure_true_success += 1,
            (false, false) => self.reported_failure_true_failure += 1,
        }
    }

    pub fn merge(&mut self, o: &Agreement) {
        self.reported_success_true_success += o.reported_success_true_success;
        self.reported_success_true_failure += o.reported_success_true_failure;
        self.reported_failure_true_success += o.reported_failure_true_success;
        self.reported_failure_true_failure += o.reported_failure_true_failure;
    }

    pub fn total(&self) -> u32 {
        self.reported_success_true_success
            + self.reported_success_true_failure
            + self.reported_failure_true_success
            + self.reported_failure_true_failure
    }

    /// The share of episodes whose report agrees with the truth (1 without episodes).
    pub fn rate(&self) -> f64 {
        let agree = self.reported_success_true_success + self.reported_failure_true_failure;
        if self.total() == 0 {
            1.0
        } else {
            f64::from(agree) / f64::from(self.total())
        }
    }
}

/// One variant's episodes of one demo count.
#[derive(Debug, Clone, Serialize)]
pub struct VariantResult {
    pub success: f64,
    pub agreement: Agreement,
    /// Failure reasons of the episodes that did not succeed, and of those reported failed
    /// that did, counted (`failure_kind`).
    pub failures: BTreeMap<String, u32>,
    pub episodes: Vec<RunRow>,
}

#[derive(Debug, Clone, Serialize)]
pub struct DemoCountResult {
    pub demos: usize,
    /// The demo seeds learned from.
    pub demo_seeds: Vec<u64>,
    /// Learning failures are reported instead of episodes.
    pub learn_error: Option<String>,
    /// Mean reproduction error of the accepted programs (mm), per skill id.
    pub reproduction_error_mm: BTreeMap<String, Option<f64>>,
    pub by_variant: BTreeMap<String, VariantResult>,
    pub timing_s: BTreeMap<String, f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct TaskResult {
    /// By demo count.
    pub by_demos: BTreeMap<usize, DemoCountResult>,
}

/// Means over tasks, per variant and demo count.
#[derive(Debug, Clone, Serialize)]
pub struct Overall {
    /// `success[variant][demos]`.
    pub success: BTreeMap<String, BTreeMap<usize, f64>>,
    pub agreement: Agreement,
    pub agreement_rate: f64,
    pub failures: BTreeMap<String, u32>,
}

#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    pub first_seed: u64,
    pub episodes: u32,
    pub demo_seeds: Vec<u64>,
    pub noise_mm: f64,
    pub noise_deg: f64,
    pub bias_mm: f64,
    pub bias_deg: f64,
    pub tasks: BTreeMap<String, TaskResult>,
    pub overall: Overall,
}

/// A seed list: `A-B` (inclusive) or `A,B,C`.
pub fn parse_seeds(text: &str) -> Result<Vec<u64>> {
    let bad = || format!("seeds {text:?}: expected A-B or a comma-separated list");
    let seeds: Vec<u64> = if let Some((a, b)) = text.split_once('-') {
        let (a, b): (u64, u64) = (
            a.trim().parse().with_context(bad)?,
            b.trim().parse().with_context(bad)?,
        );
        if b < a || b - a > 10_000 {
            bail!("seeds {text:?}: a range A-B needs A <= B and at most 10001 seeds");
        }
        (a..=b).collect()
    } else {
        text.split(',')
            .map(|s| s.trim().parse::<u64>().with_context(bad))
            .collect::<Result<_>>()?
    };
    let mut sorted = seeds.clone();
    sorted.sort_unstable();
    sorted.dedup();
    if sorted.len() != seeds.len() {
        bail!("seeds {text:?}: a seed is listed twice");
    }
    Ok(seeds)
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
    if options.variants.is_empty() {
        bail!("--variants: at least one of seen, unseen");
    }
    let max_demos = options.demos.iter().copied().max().unwrap_or(1);
    if options.demo_seeds.len() < max_demos {
        bail!(
            "--demo-seeds: {} seed(s) for up to {max_demos} demos",
            options.demo_seeds.len()
        );
    }
    let episodes = options.seed..options.seed + u64::from(options.episodes);
    if let Some(s) = options.demo_seeds[..max_demos]
        .iter()
        .find(|s| episodes.contains(s))
    {
        bail!(
            "--seed {}: the evaluation seeds {}..{} include demo seed {s}",
            options.seed,
            episodes.start,
            episodes.end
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

/// Records demos of `task` (seen variant) on `seeds` into `dir`, reusing recordings already
/// there.
pub fn record_demos(
    dir: &Path,
    task: &str,
    seeds: &[u64],
    format: DemoFormat,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut paths = Vec::with_capacity(seeds.len());
    for &seed in seeds {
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

/// A failure reason as a kind to count: its words, numbers left out, at most 90 characters;
/// a run reported done whose task is not is its own kind.
pub fn failure_kind(row: &RunRow) -> String {
    let Some(reason) = row.error.as_deref() else {
        return "reported success, task not done".into();
    };
    let mut out = String::new();
    let mut last_digit = false;
    for c in reason.chars() {
        let digit = c.is_ascii_digit() || (last_digit && c == '.');
        if digit {
            if !last_digit {
                out.push('#');
            }
        } else {
            out.push(c);
        }
        last_digit = digit;
    }
    out.chars().take(90).collect()
}

fn variant_name(v: Variant) -> &'static str {
    match v {
        Variant::Seen => "seen",
        Variant::Unseen => "unseen",
    }
}

struct Learned {
    task: LearnedTask,
    grounded: Vec<GroundedInput>,
}

/// Runs one variant's episodes of a learned task through the fleet, and the baseline beside.
fn run_variant(
    options: &EvalOptions,
    fleet: &LocalFleet,
    task: &str,
    variant: Variant,
    learned: &Learned,
    progress: &mut dyn FnMut(&str),
) -> Result<VariantResult> {
    let mut episodes = Vec::with_capacity(options.episodes as usize);
    let mut agreement = Agreement::default();
    let mut failures = BTreeMap::new();
    let n = learned.grounded.len();
    for k in 0..u64::from(options.episodes) {
        let seed = options.seed + k;
        let scene = SimScene {
            task: task.to_owned(),
            variant,
            seed,
        };
        let t0 = Instant::now();
        let result = fleet.run(&learned.task.plan.task_text, scene, 600.0)?;
        let row = RunRow::new(seed, &result, t0.elapsed().as_secs_f64());
        agreement.add(&row);
        if !row.success {
            *failures.entry(failure_kind(&row)).or_insert(0) += 1;
        } else if !row.reported_success {
            let kind = format!("task done, reported failed: {}", failure_kind(&row));
            *failures.entry(kind).or_insert(0) += 1;
        }
        progress(&format!(
            "{task} {} ({n} demos) seed {seed}: {} (reported {})",
            variant_name(variant),
            if row.success { "success" } else { "failure" },
            if row.reported_success {
                "success"
            } else {
                "failure"
            },
        ));
        episodes.push(row);
    }
    let successes = episodes.iter().filter(|e| e.success).count();
    Ok(VariantResult {
        success: successes as f64 / episodes.len().max(1) as f64,
        agreement,
        failures,
        episodes,
    })
}

fn evaluate_count(
    options: &EvalOptions,
    fleet: &LocalFleet,
    task: &str,
    demos: &[PathBuf],
    seeds: &[u64],
    progress: &mut dyn FnMut(&str),
) -> Result<DemoCountResult> {
    let mut timing_s = BTreeMap::new();
    let reasoner = fmimic_cloud::reasoner::OfflineReasoner::default();
    let started = Instant::now();
    let learned = demos
        .iter()
        .map(|p| ground_for_learning(p, None, &reasoner))
        .collect::<Result<Vec<_>>>()
        .and_then(|grounded| {
            let (task, summary) = learn_grounded(&grounded, &reasoner)?;
            Ok((Learned { task, grounded }, summary))
        });
    timing_s.insert("learn".into(), started.elapsed().as_secs_f64());
    let mut result = DemoCountResult {
        demos: demos.len(),
        demo_seeds: seeds.to_vec(),
        learn_error: None,
        reproduction_error_mm: BTreeMap::new(),
        by_variant: BTreeMap::new(),
        timing_s,
    };
    let (learned, summary) = match learned {
        Ok(l) => l,
        Err(e) => {
            result.learn_error = Some(format!("{e:#}"));
            return Ok(result);
        }
    };
    result.reproduction_error_mm = summary
        .skills
        .iter()
        .map(|s| (s.skill_id.clone(), s.reproduction_error_mm))
        .collect();
    let t0 = Instant::now();
    if let Err(e) = publish_for_eval(fleet, &learned.task) {
        result.learn_error = Some(format!("{:#}", e.context("publishing to the fleet")));
        return Ok(result);
    }
    result
        .timing_s
        .insert("publish_to_edge_cache".into(), t0.elapsed().as_secs_f64());
    let run_started = Instant::now();
    for &variant in &options.variants {
        let r = run_variant(options, fleet, task, variant, &learned, progress)?;
        result.by_variant.insert(variant_name(variant).into(), r);
    }
    result
        .timing_s
        .insert("run".into(), run_started.elapsed().as_secs_f64());
    Ok(result)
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
            bias_mm: options.bias_mm,
            bias_deg: options.bias_deg,
        },
        dir: fleet_dir,
    })?;
    let seeds = &options.demo_seeds[..max_demos];
    let mut tasks = BTreeMap::new();
    for task in &options.tasks {
        progress(&format!("{task}: recording {max_demos} demo(s)"));
        let paths = record_demos(&options.work_dir.join("demos"), task, seeds, options.format)?;
        let mut by_demos = BTreeMap::new();
        for &n in &options.demos {
            progress(&format!("{task}: learning from {n} demo(s)"));
            let result = evaluate_count(options, &fleet, task, &paths[..n], &seeds[..n], progress)?;
            by_demos.insert(n, result);
        }
        tasks.insert(task.clone(), TaskResult { by_demos });
    }
    Ok(EvalReport {
        first_seed: options.seed,
        episodes: options.episodes,
        demo_seeds: seeds.to_vec(),
        noise_mm: options.noise_mm,
        noise_deg: options.noise_deg,
        bias_mm: options.bias_mm,
        bias_deg: options.bias_deg,
        overall: overall(&tasks, options),
        tasks,
    })
}

/// Means over the tasks (a task whose learning failed counts 0), the agreement and the
/// failures summed.
fn overall(tasks: &BTreeMap<String, TaskResult>, options: &EvalOptions) -> Overall {
    let mut out = Overall {
        success: BTreeMap::new(),
        agreement: Agreement::default(),
        agreement_rate: 1.0,
        failures: BTreeMap::new(),
    };
    for &v in &options.variants {
        let name = variant_name(v).to_owned();
        for &n in &options.demos {
            let cells: Vec<Option<&VariantResult>> = tasks
                .values()
                .map(|t| t.by_demos.get(&n).and_then(|c| c.by_variant.get(&name)))
                .collect();
            let mean = |f: &dyn Fn(&VariantResult) -> f64| {
                cells.iter().map(|c| c.map_or(0.0, f)).sum::<f64>() / cells.len().max(1) as f64
            };
            out.success
                .entry(name.clone())
                .or_default()
                .insert(n, mean(&|c| c.success));
            for c in cells.iter().flatten() {
                out.agreement.merge(&c.agreement);
                for (k, count) in &c.failures {
                    *out.failures.entry(k.clone()).or_insert(0) += count;
                }
            }
        }
    }
    out.agreement_rate = out.agreement.rate();
    out
}

pub fn print_table(report: &EvalReport, options: &EvalOptions) {
    print!("{:<24} {:<7}", "task", "variant");
    for n in &options.demos {
        print!(" {:>9}", format!("{n} demo(s)"));
        print!(" {:>6}", "agree");
    }
    println!();
    for (task, r) in &report.tasks {
        for &v in &options.variants {
            print!("{task:<24} {:<7}", variant_name(v));
            for n in &options.demos {
                let cell = r.by_demos.get(n);
                match cell.and_then(|c| c.by_variant.get(variant_name(v))) {
                    Some(c) => {
                        print!(" {:>9.2}", c.success);
                        print!(" {:>6.2}", c.agreement.rate());
                    }
                    None => {
                        let what = if cell.is_some_and(|c| c.learn_error.is_some()) {
                            "no skill"
                        } else {
                            "-"
                        };
                        print!(" {what:>9}");
                        print!(" {:>6}", "-");
                    }
                }
            }
            println!();
        }
    }
    let o = &report.overall;
    for &v in &options.variants {
        let name = variant_name(v);
        print!("{:<24} {name:<7}", "overall");
        for n in &options.demos {
            let get = |m: &BTreeMap<String, BTreeMap<usize, f64>>| {
                m.get(name).and_then(|x| x.get(n)).copied().unwrap_or(0.0)
            };
            print!(" {:>9.2}", get(&o.success));
            print!(" {:>6}", "");
        }
        println!();
    }
    let a = &o.agreement;
    println!(
        "reported × true: success/success {}, success/failure {}, failure/success {}, \
         failure/failure {} (agreement {:.3} of {})",
        a.reported_success_true_success,
        a.reported_success_true_failure,
        a.reported_failure_true_success,
        a.reported_failure_true_failure,
        o.agreement_rate,
        a.total()
    );
    println!(
        "({} episodes per cell, seeds {}..{}, demos on seeds {:?}, perception noise {} mm / \
         {}°, bias {} mm / {}°)",
        report.episodes,
        report.first_seed,
        report.first_seed + u64::from(report.episodes),
        report.demo_seeds,
        report.noise_mm,
        report.noise_deg,
        report.bias_mm,
        report.bias_deg
    );
    let mut failures: Vec<(&String, &u32)> = o.failures.iter().collect();
    failures.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
    if !failures.is_empty() {
        println!("failures by kind:");
        for (k, n) in failures {
            println!("  {n:>4}  {k}");
        }
    }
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
    /// The seeds the demos are recorded on: A-B or a list; count n takes the first n.
    #[arg(long, default_value = "200-204")]
    pub demo_seeds: String,
    /// Variants the episodes run on (comma-separated): seen, unseen.
    #[arg(long, value_delimiter = ',', default_value = "seen,unseen")]
    pub variants: Vec<String>,
    /// Evaluation episodes per task, variant and demo count.
    #[arg(long, default_value_t = 20)]
    pub episodes: u32,
    /// First evaluation seed.
    #[arg(long, default_value_t = 1000)]
    pub seed: u64,
    /// Perception noise of the simulated robot's object poses (σ per reply).
    #[arg(long, default_value_t = 5.0)]
    pub noise_mm: f64,
    #[arg(long, default_value_t = 2.0)]
    pub noise_deg: f64,
    /// Steady per-episode perception error of each object, on top of the noise.
    #[arg(long, default_value_t = 0.0)]
    pub bias_mm: f64,
    #[arg(long, default_value_t = 0.0)]
    pub bias_deg: f64,
    #[arg(long, default_value_t = 320)]
    pub width: u32,
    #[arg(long, default_value_t = 240)]
    pub height: u32,
    #[arg(long, default_value_t = 10.0)]
    pub fps: f64,
    /// Where demos and run logs go (default: `eval/` in the data directory).
    #[arg(long)]
    pub work_dir: Option<PathBuf>,
    /// Print the report as JSON (`tasks.<task>.by_demos.<n>.by_variant.<v>`, `overall`).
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

fn parse_variants(names: &[String]) -> Result<Vec<Variant>> {
    names
        .iter()
        .map(|v| match v.as_str() {
            "seen" => Ok(Variant::Seen),
            "unseen" => Ok(Variant::Unseen),
            other => bail!("--variants: {other:?} is not seen or unseen"),
        })
        .collect()
}

pub fn options_from(data_dir: &Path, args: EvalArgs) -> Result<EvalOptions> {
    let tasks = if args.tasks.iter().any(|t| t == "all") {
        all_tasks()?
    } else {
        args.tasks
    };
    crate::run_local::Perception {
        noise_mm: args.noise_mm,
        noise_deg: args.noise_deg,
        bias_mm: args.bias_mm,
        bias_deg: args.bias_deg,
    }
    .check()?;
    Ok(EvalOptions {
        tasks,
        demos: args.demos,
        demo_seeds: parse_seeds(&args.demo_seeds).context("--demo-seeds")?,
        variants: parse_variants(&args.variants)?,
        episodes: args.episodes,
        seed: args.seed,
        noise_mm: args.noise_mm,
        noise_deg: args.noise_deg,
        bias_mm: args.bias_mm,
        bias_deg: args.bias_deg,
        format: DemoFormat {
            width: args.width,
            height: args.height,
            fps: args.fps,
        },
        work_dir: args.work_dir.unwrap_or_else(|| default_work_dir(data_dir)),
    })
}

pub fn cli(data_dir: &Path, args: EvalArgs) -> Result<()> {
    let json = args.json;
    let options = options_from(data_dir, args)?;
    let report = run(&options, &mut |line| eprintln!("  {line}"))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_table(&report, &options);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_ranges_and_lists_parse_and_bad_ones_are_refused() {
        assert_eq!(
            parse_seeds("300-304").unwrap(),
            vec![300, 301, 302, 303, 304]
        );
        assert_eq!(parse_seeds("7, 9,11").unwrap(), vec![7, 9, 11]);
        assert!(parse_seeds("5-3").is_err());
        assert!(parse_seeds("1,1").is_err());
        assert!(parse_seeds("a-b").is_err());
        assert!(parse_seeds("").is_err());
    }

    fn row(reported: bool, truth: bool, error: Option<&str>) -> RunRow {
        RunRow {
            seed: 0,
            success: truth,
            reported_success: reported,
            error: error.map(str::to_owned),
            corrections: 0,
            duration_s: 0.0,
        }
    }

    #[test]
    fn agreement_counts_reported_against_true_outcomes() {
        let mut a = Agreement::default();
        for r in [
            row(true, true, None),
            row(true, false, None),
            row(false, false, Some("x")),
            row(false, false, Some("y")),
        ] {
            a.add(&r);
        }
        assert_eq!(a.total(), 4);
        assert_eq!(a.reported_success_true_failure, 1);
        assert!((a.rate() - 0.75).abs() < 1e-12);
    }

    #[test]
    fn failure_kinds_leave_the_numbers_out() {
        let a = row(
            false,
            false,
            Some("subtask \"insert\": the peg lies 18 mm / 2.5° from the goal"),
        );
        let b = row(
            false,
            false,
            Some("subtask \"insert\": the peg lies 9 mm / 0.4° from the goal"),
        );
        assert_eq!(failure_kind(&a), failure_kind(&b));
        assert_eq!(
            failure_kind(&row(true, false, None)),
            "reported success, task not done"
        );
    }

    fn options() -> EvalOptions {
        EvalOptions {
            tasks: vec!["stack_block".into()],
            demos: vec![1, 5],
            demo_seeds: (200..205).collect(),
            variants: vec![Variant::Seen],
            episodes: 20,
            seed: 1000,
            noise_mm: 5.0,
            noise_deg: 2.0,
            bias_mm: 0.0,
            bias_deg: 0.0,
            format: DemoFormat {
                width: 320,
                height: 240,
                fps: 10.0,
            },
            work_dir: PathBuf::from("eval"),
        }
    }

    #[test]
    fn evaluation_seeds_may_not_be_demo_seeds() {
        assert_eq!(check(&options()).unwrap(), 5);
        let mut o = options();
        o.seed = 190;
        assert!(check(&o).unwrap_err().to_string().contains("demo seed 200"));
        let mut o = options();
        o.demo_seeds = vec![200, 201];
        assert!(check(&o).is_err());
        let mut o = options();
        o.variants.clear();
        assert!(check(&o).is_err());
    }
}
