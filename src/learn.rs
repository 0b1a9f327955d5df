//! `fmimic learn`: grounding, learning and the knowledge bank, for one task's demos.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use fmimic_cloud::grounding::{
    GroundingParams, ObjectModel, demo_metadata, demonstrator_entity, ground,
};
use fmimic_cloud::learner::{
    DemoInput, LearnedTask, LearnerParams, OpeningTrack, learn, read_opening_track,
};
use fmimic_shared::model::{GroundedDemo, Plan, SkillContent};
use fmimic_shared::reasoner::Reasoner;

/// What `fmimic learn --out` writes: the plan and the skills' contents, in plan order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnedTaskFile {
    pub plan: Plan,
    pub skills: Vec<(String, SkillContent)>,
}

/// One skill's line of the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkillSummary {
    pub skill_id: String,
    pub phase: String,
    pub subtask_text: String,
    pub family: Option<String>,
    pub reproduction_error_mm: Option<f64>,
    pub program_error: Option<String>,
    pub grasp_regions: usize,
    pub demos_used: usize,
    /// The worst demo's reproduction error among those the program reproduces (mm).
    #[serde(default)]
    pub reproduction_worst_mm: Option<f64>,
    /// Each demo's reproduction error (mm), outliers included.
    #[serde(default)]
    pub reproduction_per_demo_mm: Vec<f64>,
    /// Demos (1-based) the program does not reproduce, left out by the consensus.
    #[serde(default)]
    pub outlier_demos: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnSummary {
    pub task_text: String,
    pub demos: usize,
    pub skills: Vec<SkillSummary>,
    pub subtasks: Vec<String>,
    pub timing_s: BTreeMap<String, f64>,
}

/// A grounded demo with the object models it was grounded with.
#[derive(Debug)]
pub struct GroundedInput {
    pub demo: GroundedDemo,
    pub models: BTreeMap<String, ObjectModel>,
    pub hand: String,
    /// The demonstrator's finger opening (gripper width channel or hand keypoints), if any.
    pub opening: Option<OpeningTrack>,
    pub grounding_s: f64,
}

pub fn ground_for_learning(
    path: &Path,
    task: Option<&str>,
    reasoner: &dyn Reasoner,
) -> Result<GroundedInput> {
    let params = GroundingParams::default();
    let (demo, timings) = ground(path, task, &params, reasoner)?;
    let metadata = demo_metadata(path)?;
    let hand = demonstrator_entity(&metadata, &params.video).with_context(|| {
        format!(
            "{}: no demonstrator (gripper or hand) in the recording",
            path.display()
        )
    })?;
    let mut models = BTreeMap::new();
    for object in &metadata.objects {
        let model = ObjectModel::from_description(object)
            .with_context(|| format!("{}: object model of {}", path.display(), object.name))?;
        models.insert(object.name.clone(), model);
    }
    let opening = read_opening_track(path, &params.channels)
        .with_context(|| format!("{}: finger opening", path.display()))?;
    Ok(GroundedInput {
        demo,
        models,
        hand,
        opening,
        grounding_s: timings.total,
    })
}

pub fn learn_demos(
    paths: &[PathBuf],
    task: Option<&str>,
    reasoner: &dyn Reasoner,
) -> Result<(LearnedTask, LearnSummary)> {
    if paths.is_empty() {
        bail!("no demo recordings given");
    }
    let grounded: Vec<GroundedInput> = paths
        .iter()
        .map(|p| ground_for_learning(p, task, reasoner))
        .collect::<Result<_>>()?;
    learn_grounded(&grounded, reasoner)
}

/// Learns a task from demos already grounded (`ground_for_learning`).
pub fn learn_grounded(
    grounded: &[GroundedInput],
    reasoner: &dyn Reasoner,
) -> Result<(LearnedTask, LearnSummary)> {
    if grounded.is_empty() {
        bail!("no grounded demo given");
    }
    let inputs: Vec<DemoInput<'_>> = grounded
        .iter()
        .map(|g| DemoInput {
            demo: &g.demo,
            models: &g.models,
            hand: &g.hand,
            opening: g.opening.as_ref(),
        })
        .collect();
    let learned = learn(&inputs, reasoner, &LearnerParams::default())?;
    let mut timing_s = BTreeMap::new();
    timing_s.insert(
        "grounding".into(),
        grounded.iter().map(|g| g.grounding_s).sum(),
    );
    timing_s.insert("learning".into(), learned.timing_s);
    let summary = LearnSummary {
        task_text: learned.plan.task_text.clone(),
        demos: grounded.len(),
        subtasks: learned.plan.subtasks.clone(),
        skills: learned
            .skills
            .iter()
            .map(|s| SkillSummary {
                skill_id: s.skill_id.clone(),
                phase: format!("{:?}", s.content.phase).to_lowercase(),
                subtask_text: s.content.subtask_text.clone(),
                family: s.content.program.as_ref().map(|p| p.family.clone()),
                reproduction_error_mm: s.content.reproduction_error_m.map(|e| e * 1e3),
                program_error: s.content.program_error.clone(),
                grasp_regions: s.content.grasp_regions.len(),
                demos_used: s.demos_used,
                reproduction_worst_mm: s
                    .reproduction_errors_m
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| !s.outlier_demos.contains(i))
                    .map(|(_, e)| e * 1e3)
                    .reduce(f64::max),
                reproduction_per_demo_mm: s.reproduction_errors_m.iter().map(|e| e * 1e3).collect(),
                outlier_demos: s.outlier_demos.iter().map(|i| i + 1).collect(),
            })
            .collect(),
        timing_s,
    };
    Ok((learned, summary))
}

pub fn print_summary(summary: &LearnSummary) {
    println!("{} — {} demo(s)", summary.task_text, summary.demos);
    for s in &summary.skills {
        let detail = match (&s.family, s.reproduction_error_mm, &s.program_error) {
            (Some(f), Some(e), _) => {
                let worst = s.reproduction_worst_mm.unwrap_or(e);
                let outliers = if s.outlier_demos.is_empty() {
                    String::new()
                } else {
                    format!(", outlier demos {:?}", s.outlier_demos)
                };
                format!("{f}, reproduction mean {e:.2} / worst {worst:.2} mm{outliers}")
            }
            (_, _, Some(err)) => format!("no program: {err}"),
            _ => format!("{} grasp region(s)", s.grasp_regions),
        };
        println!("  {:<48} {:<12} {}", s.skill_id, s.phase, detail);
    }
    let t: Vec<String> = summary
        .timing_s
        .iter()
        .map(|(k, v)| format!("{k} {v:.2} s"))
        .collect();
    println!("timing: {}", t.join(", "));
}
