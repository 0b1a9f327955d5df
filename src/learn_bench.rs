//! `fmimic bench learn`: the skill learner's wall time on one grounded demo per task (offline
//! reasoner, no network), against the paper's skill learner (2.3 min per task with GPT-4o).
//! Grounding runs once per demo and is reported apart; only `learner::learn` is timed, `--runs`
//! times, median / min / max.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use serde::Serialize;

use fmimic_cloud::learner::{DemoInput, LearnerParams, learn};
use fmimic_cloud::reasoner::OfflineReasoner;

use crate::eval::{DemoFormat, record_demos};
use crate::learn::ground_for_learning;

/// The paper's skill-learner time per task (its timing table), seconds.
pub const PAPER_LEARNER_S: f64 = 138.0;

/// `fmimic bench learn` arguments.
#[derive(Debug, clap::Args)]
pub struct LearnBenchArgs {
    /// Tasks (comma-separated).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "put_fruit_on_plate,stack_block,open_drawer,pick_up_cup,take_lid_off_saucepan,press_button"
    )]
    pub tasks: Vec<String>,
    /// Timed learning runs per demo.
    #[arg(long, default_value_t = 5)]
    pub runs: usize,
    #[arg(long, default_value_t = 320)]
    pub width: u32,
    #[arg(long, default_value_t = 240)]
    pub height: u32,
    /// Frame rate of the recordings (the track lengths the learner works on).
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct LearnBenchRow {
    pub task: String,
    pub demo_s: f64,
    pub frames: u64,
    pub segments: usize,
    pub skills: usize,
    pub grounding_s: f64,
    pub learn_s_median: f64,
    pub learn_s_min: f64,
    pub learn_s_max: f64,
    /// The paper's learner time over ours.
    pub paper_ratio: f64,
}

pub fn run(data_dir: &Path, args: &LearnBenchArgs) -> Result<Vec<LearnBenchRow>> {
    let reasoner = OfflineReasoner::default();
    let format = DemoFormat {
        width: args.width,
        height: args.height,
        fps: args.fps,
    };
    let dir = data_dir.join("bench").join("demos");
    let mut rows = Vec::with_capacity(args.tasks.len());
    for task in &args.tasks {
        let demos = record_demos(&dir, task, &[0], format)?;
        let grounded = ground_for_learning(&demos[0], None, &reasoner)?;
        let input = DemoInput {
            demo: &grounded.demo,
            models: &grounded.models,
            hand: &grounded.hand,
            opening: grounded.opening.as_ref(),
        };
        let mut times = Vec::with_capacity(args.runs.max(1));
        let mut skills = 0;
        for _ in 0..args.runs.max(1) {
            let t = Instant::now();
            let learned = learn(
                std::slice::from_ref(&input),
                &reasoner,
                &LearnerParams::default(),
            )?;
            times.push(t.elapsed().as_secs_f64());
            skills = learned.skills.len();
        }
        times.sort_by(f64::total_cmp);
        let median = times[times.len() / 2];
        let demo = &grounded.demo;
        rows.push(LearnBenchRow {
            task: task.clone(),
            demo_s: demo.frames as f64 / demo.fps.max(1e-9),
            frames: demo.frames,
            segments: demo.segments.len(),
            skills,
            grounding_s: grounded.grounding_s,
            learn_s_median: median,
            learn_s_min: times[0],
            learn_s_max: times[times.len() - 1],
            paper_ratio: PAPER_LEARNER_S / median.max(1e-9),
        });
        eprintln!(
            "  {task}: learned in {median:.3} s (median of {})",
            times.len()
        );
    }
    Ok(rows)
}

pub fn cli(data_dir: &Path, args: LearnBenchArgs) -> Result<()> {
    let rows = run(data_dir, &args)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    println!(
        "{:<24} {:>7} {:>7} {:>5} {:>7} {:>11} {:>10} {:>10} {:>10} {:>9}",
        "task",
        "demo s",
        "frames",
        "segs",
        "skills",
        "grounding s",
        "learn med",
        "learn min",
        "learn max",
        "paper ×"
    );
    for r in &rows {
        println!(
            "{:<24} {:>7.1} {:>7} {:>5} {:>7} {:>11.2} {:>10.3} {:>10.3} {:>10.3} {:>9.0}",
            r.task,
            r.demo_s,
            r.frames,
            r.segments,
            r.skills,
            r.grounding_s,
            r.learn_s_median,
            r.learn_s_min,
            r.learn_s_max,
            r.paper_ratio
        );
    }
    println!(
        "(paper: the skill learner takes {PAPER_LEARNER_S} s per task; × is that over the median here)"
    );
    Ok(())
}
