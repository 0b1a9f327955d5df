//! `fmimic demo`: the main job, end to end on embedded defaults, with nothing to start by hand.
//!
//! 1. An in-process fleet starts ([`LocalFleet`]): the cloud service on a fresh bank file, one
//!    edge agent whose robot is the simulated gripper (the sim bridge as a child process), and
//!    an operator session, over loopback Zenoh.
//! 2. Per task, the sim's scripted demonstrator records an RGB-D demo (seed 0, MCAP); the learn
//!    path grounds and learns it (offline reasoner); the plan and skills go into the bank as
//!    candidates.
//! 3. A validation job on CPU MuJoCo runs the candidates through the edge executor on seeded
//!    scenes (seeds 500, …, with perception noise) and publishes those that pass the threshold.
//! 4. Bank events carry the published versions to the edge's cache (the time is measured).
//! 5. The operator asks the edge, over the bus, to run the task on fresh seeds (1000, …): the
//!    edge runs the paper's run path from its cache; the sim's success predicate decides; each
//!    report reaches the cloud through the edge's outbox.
//! 6. A table: success per task, the validation, the cache latency, per-step timings.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use serde::Serialize;

use fmimic_cloud::reasoner::OfflineReasoner;
use fmimic_edge::robot::Variant;
use fmimic_shared::model::ValidationSummary;
use fmimic_shared::protocol::{RunResult, SimScene};

use crate::eval::{DemoFormat, record_demos};
use crate::learn::learn_demos;
use crate::local_fleet::{LocalFleet, LocalFleetOptions, RunRow};
use crate::validate::{ValidationOptions, record_validation, run_validation, validation_source};

pub use crate::tracking_report::{ObjectReport, track_objects};

/// Tasks the demo runs by default: placing, stacking, an articulated drawer, lifting, a lid,
/// a button.
pub const DEFAULT_TASKS: &[&str] = &[
    "put_fruit_on_plate",
    "stack_block",
    "open_drawer",
    "pick_up_cup",
    "take_lid_off_saucepan",
    "press_button",
];

#[derive(Debug, Clone)]
pub struct DemoOptions {
    pub tasks: Vec<String>,
    /// Demos recorded and learned from per task (seeds 0, 1, …).
    pub demos: usize,
    /// Validation episodes per task (seeds 500, …).
    pub validation_episodes: u32,
    /// Runs per task on the fleet (seeds `first_seed`, …).
    pub episodes: u32,
    pub first_seed: u64,
    pub noise_mm: f64,
    pub noise_deg: f64,
    pub format: DemoFormat,
}

impl Default for DemoOptions {
    fn default() -> Self {
        Self {
            tasks: DEFAULT_TASKS.iter().map(|s| (*s).to_owned()).collect(),
            demos: 1,
            validation_episodes: 5,
            episodes: 5,
            first_seed: 1000,
            noise_mm: 5.0,
            noise_deg: 2.0,
            format: DemoFormat {
                width: 320,
                height: 240,
                fps: 10.0,
            },
        }
    }
}

/// One task's line of the table.
#[derive(Debug, Clone, Serialize)]
pub struct TaskRow {
    pub task: String,
    pub instruction: String,
    pub record_s: f64,
    pub learn_s: f64,
    /// The largest reproduction error of the task's programs, mm.
    pub reproduction_error_mm: Option<f64>,
    pub validation: Option<ValidationSummary>,
    pub validate_s: f64,
    pub published: bool,
    /// From the publication to the last version in the edge's cache, ms.
    pub to_edge_cache_ms: Option<f64>,
    pub runs: Vec<RunRow>,
    pub success: f64,
    /// Mean wall time per step of the run path over the runs, s.
    pub step_timings_s: BTreeMap<String, f64>,
    /// Why the task stopped short (no skill learned, nothing published), when it did.
    pub error: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct DemoReport {
    pub tasks: Vec<TaskRow>,
    /// Runs stored by the cloud at the end (from the edge's outbox).
    pub reports_at_cloud: u64,
    pub total_s: f64,
}

fn learn_and_validate(
    fleet: &LocalFleet,
    demos_dir: &Path,
    task: &str,
    options: &DemoOptions,
    row: &mut TaskRow,
    progress: &mut dyn FnMut(&str),
) -> Result<bool> {
    let t0 = Instant::now();
    let demos = record_demos(
        demos_dir,
        task,
        &(0..options.demos as u64).collect::<Vec<_>>(),
        options.format,
    )?;
    row.record_s = t0.elapsed().as_secs_f64();
    progress(&format!(
        "{task}: {} demo(s) recorded ({:.1} s); grounding and learning",
        demos.len(),
        row.record_s
    ));
    let t1 = Instant::now();
    let (learned, summary) = learn_demos(&demos, None, &OfflineReasoner::default())?;
    row.learn_s = t1.elapsed().as_secs_f64();
    row.instruction = learned.plan.task_text.clone();
    row.reproduction_error_mm = summary
        .skills
        .iter()
        .filter_map(|s| s.reproduction_error_mm)
        .reduce(f64::max);
    let stored = fleet.with_bank(|b| b.insert_learned(&learned, crate::now_unix_ms()))??;
    let versions: Vec<(String, u32)> = stored
        .iter()
        .map(|s| (s.skill_id.clone(), s.version))
        .collect();
    progress(&format!(
        "{task}: {} skill(s) in the bank as candidates ({:.1} s); validating on {} scene(s)",
        versions.len(),
        row.learn_s,
        options.validation_episodes
    ));
    let validation = ValidationOptions {
        episodes: options.validation_episodes,
        perception: crate::run_local::Perception {
            noise_mm: options.noise_mm,
            noise_deg: options.noise_deg,
            bias_mm: 0.0,
            bias_deg: 0.0,
        },
        ..ValidationOptions::default()
    };
    let t2 = Instant::now();
    // The bank is locked only to read the versions and to record the outcome: the cloud keeps
    // serving while the episodes run.
    let source = fleet.with_bank(|bank| validation_source(bank, &versions))??;
    let (summary, _) = run_validation(&source, task, None, &validation, progress)?;
    let published = fleet.with_bank(|bank| {
        record_validation(bank, &versions, &summary, validation.publish_threshold)
    })??;
    row.validate_s = t2.elapsed().as_secs_f64();
    row.validation = Some(summary.clone());
    row.published = published;
    if !published {
        row.error = Some(format!(
            "not published: {}/{} validation episodes succeeded",
            summary.successes, summary.episodes
        ));
        return Ok(false);
    }
    let cached = fleet.wait_until_cached(
        &versions,
        &[learned.plan.plan_id.as_str()],
        Duration::from_secs(10),
    )?;
    row.to_edge_cache_ms = Some(cached.as_secs_f64() * 1e3);
    progress(&format!(
        "{task}: published ({}/{} validation episodes); in the edge's cache after {:.0} ms",
        summary.successes,
        summary.episodes,
        cached.as_secs_f64() * 1e3
    ));
    Ok(true)
}

fn run_task_on_fleet(
    fleet: &LocalFleet,
    task: &str,
    options: &DemoOptions,
    row: &mut TaskRow,
    progress: &mut dyn FnMut(&str),
) -> Result<()> {
    let mut timings: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for k in 0..u64::from(options.episodes) {
        let seed = options.first_seed + k;
        let scene = SimScene {
            task: task.to_owned(),
            variant: Variant::Seen,
            seed,
        };
        let t0 = Instant::now();
        let result = fleet.run(&row.instruction, scene, 300.0)?;
        if let RunResult::Report(report) = &result {
            for (step, s) in &report.step_timings_s {
                timings.entry(step.clone()).or_default().push(*s);
            }
        }
        let run = RunRow::new(seed, &result, t0.elapsed().as_secs_f64());
        progress(&format!(
            "{task}: run on seed {seed} through the edge: {}",
            if run.success {
                "success".to_owned()
            } else {
                format!("failure ({})", run.error.as_deref().unwrap_or("?"))
            }
        ));
        row.runs.push(run);
    }
    let successes = row.runs.iter().filter(|r| r.success).count();
    row.success = successes as f64 / row.runs.len().max(1) as f64;
    row.step_timings_s = timings
        .into_iter()
        .map(|(k, v)| (k, v.iter().sum::<f64>() / v.len() as f64))
        .collect();
    Ok(())
}

/// Runs the demo in `<data>/demo` (the fleet's state is fresh each time; recordings are
/// reused); `progress` gets a line per step.
pub fn run(
    data_dir: &Path,
    options: &DemoOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<DemoReport> {
    let started = Instant::now();
    let root = data_dir.join("demo");
    let fleet_dir = root.join("fleet");
    if fleet_dir.exists() {
        std::fs::remove_dir_all(&fleet_dir).with_context(|| {
            format!("clearing the last demo's fleet in {}", fleet_dir.display())
        })?;
    }
    progress(&format!(
        "starting the cloud, an edge agent and a sim robot in this process ({})",
        fleet_dir.display()
    ));
    let fleet = LocalFleet::start(&LocalFleetOptions {
        robot: "sim-1".into(),
        perception: crate::run_local::Perception {
            noise_mm: options.noise_mm,
            noise_deg: options.noise_deg,
            bias_mm: 0.0,
            bias_deg: 0.0,
        },
        dir: fleet_dir,
    })?;
    let mut rows = Vec::with_capacity(options.tasks.len());
    for (i, task) in options.tasks.iter().enumerate() {
        progress(&format!("[{}/{}] {task}", i + 1, options.tasks.len()));
        let mut row = TaskRow {
            task: task.clone(),
            instruction: String::new(),
            record_s: 0.0,
            learn_s: 0.0,
            reproduction_error_mm: None,
            validation: None,
            validate_s: 0.0,
            published: false,
            to_edge_cache_ms: None,
            runs: Vec::new(),
            success: 0.0,
            step_timings_s: BTreeMap::new(),
            error: None,
        };
        match learn_and_validate(
            &fleet,
            &root.join("demos"),
            task,
            options,
            &mut row,
            progress,
        ) {
            Ok(true) => run_task_on_fleet(&fleet, task, options, &mut row, progress)?,
            Ok(false) => {}
            Err(e) => row.error = Some(format!("{e:#}")),
        }
        rows.push(row);
    }
    let runs: usize = rows.iter().map(|r| r.runs.len()).sum();
    fleet.wait_for_reports(runs as u64, Duration::from_secs(30))?;
    let reports_at_cloud = fleet.with_bank(|b| b.report_totals())??.runs;
    fleet.stop();
    Ok(DemoReport {
        tasks: rows,
        reports_at_cloud,
        total_s: started.elapsed().as_secs_f64(),
    })
}

pub fn print_table(report: &DemoReport) {
    println!();
    println!(
        "{:<22} {:>8} {:>8} {:>10} {:>11} {:>9} {:>9}",
        "task", "learn s", "repr mm", "validated", "edge cache", "runs", "success"
    );
    for r in &report.tasks {
        let validated = r.validation.as_ref().map_or("-".to_owned(), |v| {
            format!("{}/{}", v.successes, v.episodes)
        });
        let cache = r
            .to_edge_cache_ms
            .map_or("-".to_owned(), |ms| format!("{ms:.0} ms"));
        let repr = r
            .reproduction_error_mm
            .map_or("-".to_owned(), |e| format!("{e:.1}"));
        let ok = r.runs.iter().filter(|x| x.success).count();
        println!(
            "{:<22} {:>8.1} {:>8} {:>10} {:>11} {:>9} {:>9.2}",
            r.task,
            r.learn_s,
            repr,
            validated,
            cache,
            format!("{ok}/{}", r.runs.len()),
            r.success
        );
    }
    println!();
    let steps: std::collections::BTreeSet<&String> = report
        .tasks
        .iter()
        .flat_map(|r| r.step_timings_s.keys())
        .collect();
    if !steps.is_empty() {
        println!("Mean wall time per step of the edge's run path (s):");
        print!("{:<22}", "task");
        for s in &steps {
            print!(" {:>11}", s);
        }
        println!();
        for r in report.tasks.iter().filter(|r| !r.runs.is_empty()) {
            print!("{:<22}", r.task);
            for s in &steps {
                match r.step_timings_s.get(*s) {
                    Some(v) => print!(" {v:>11.2}"),
                    None => print!(" {:>11}", "-"),
                }
            }
            println!();
        }
        println!();
    }
    for r in &report.tasks {
        if let Some(e) = &r.error {
            println!("{}: {e}", r.task);
        }
        for run in r.runs.iter().filter(|x| !x.success) {
            println!(
                "{} seed {}: {}",
                r.task,
                run.seed,
                run.error.as_deref().unwrap_or("failed")
            );
        }
    }
    println!(
        "{} run reports stored by the cloud; {:.0} s in all",
        report.reports_at_cloud, report.total_s
    );
}
