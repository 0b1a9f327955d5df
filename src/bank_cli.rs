//! `fmimic bank …`: look into, export, import and fill the knowledge bank at
//! `<data>/bank.sqlite`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use fmimic_cloud::bank::{BANK_FILE, Bank, SkillFilter, synthetic};
use fmimic_shared::model::{Skill, SkillStatus};

use crate::text_model::{self, TextModel};

#[derive(Args, Debug)]
pub struct BankArgs {
    /// Text model for retrieval and for embedding new skills.
    #[arg(long = "text", id = "text_model", value_enum, default_value_t = TextModel::Auto, global = true)]
    text_model: TextModel,
    /// Print JSON instead of tables.
    #[arg(long, global = true)]
    json: bool,
    #[command(subcommand)]
    command: BankCommand,
}

#[derive(Subcommand, Debug)]
pub enum BankCommand {
    /// Skills in the bank (newest version of each unless --all-versions).
    List {
        #[arg(long, value_parser = parse_status)]
        status: Option<SkillStatus>,
        #[arg(long)]
        all_versions: bool,
    },
    /// One skill version: SKILL (newest) or SKILL@VERSION.
    Show { skill: String },
    /// Write the whole bank to a bundle file (JSON lines).
    Export { file: PathBuf },
    /// Read a bundle file; every record is checked before anything is written.
    Import { file: PathBuf },
    /// Text-based retrieval (the paper's step I): the skills most similar to TEXT.
    Retrieve {
        #[arg(value_name = "TEXT")]
        query: String,
        #[arg(long, default_value_t = 5)]
        top: usize,
        #[arg(long, value_parser = parse_status)]
        status: Option<SkillStatus>,
    },
    /// The event log (published / retired versions) after a sequence number.
    Events {
        #[arg(long, default_value_t = 0)]
        since: u64,
        #[arg(long, default_value_t = 100)]
        limit: usize,
    },
    /// Check the database: SQLite integrity, foreign keys, every record against its hash.
    Check,
    /// Insert synthetic skills (benchmarks, crash tests); prints one line per committed insert.
    Synth {
        #[arg(long, default_value_t = 100)]
        count: u64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Index of the first skill of the series.
        #[arg(long, default_value_t = 0)]
        start: u64,
    },
}

fn parse_status(s: &str) -> Result<SkillStatus, String> {
    serde_json::from_value(serde_json::Value::String(s.to_owned()))
        .map_err(|_| format!("unknown status {s:?} (candidate, validated, published, retired)"))
}

fn status_name(s: SkillStatus) -> String {
    serde_json::to_value(s)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default()
}

/// The bank of the data directory, with the text model's embedder when one is asked for.
pub fn open_bank(data_dir: &Path, text: Option<TextModel>) -> Result<Bank> {
    let path = data_dir.join(BANK_FILE);
    let bank = Bank::open(&path).with_context(|| format!("opening {}", path.display()))?;
    Ok(match text.map(text_model::load).transpose()?.flatten() {
        Some(e) => bank.with_embedder(e),
        None => bank,
    })
}

fn print_json<T: serde::Serialize>(value: &T) -> Result<()> {
    println!("{}", serde_json::to_string_pretty(value)?);
    Ok(())
}

/// Runs `fmimic bank …`.
pub fn run(data_dir: &Path, args: BankArgs) -> Result<()> {
    let json = args.json;
    match args.command {
        BankCommand::List {
            status,
            all_versions,
        } => {
            let bank = open_bank(data_dir, None)?;
            let skills = bank.skills(&SkillFilter {
                status,
                latest_only: !all_versions,
                ..SkillFilter::default()
            })?;
            if json {
                let rows: Vec<_> = skills
                    .iter()
                    .map(|s| {
                        serde_json::json!({
                            "skill_id": s.skill_id, "version": s.version, "status": s.status,
                            "content_hash": s.content_hash, "phase": s.content.phase,
                            "task_text": s.content.task_text,
                            "subtask_text": s.content.subtask_text,
                        })
                    })
                    .collect();
                return print_json(&rows);
            }
            println!(
                "{:<32} {:>3} {:<10} {:<13} subtask",
                "skill", "ver", "status", "hash"
            );
            for s in &skills {
                println!(
                    "{:<32} {:>3} {:<10} {:<13} {}",
                    s.skill_id,
                    s.version,
                    status_name(s.status),
                    s.content_hash.short(),
                    s.content.subtask_text
                );
            }
            println!("{} skill versions", skills.len());
        }
        BankCommand::Show { skill } => {
            let (skill_id, version) = match skill.split_once('@') {
                Some((id, v)) => (
                    id.to_owned(),
                    Some(
                        v.parse::<u32>()
                            .with_context(|| format!("version {v:?} in {skill:?}"))?,
                    ),
                ),
                None => (skill.clone(), None),
            };
            let bank = open_bank(data_dir, None)?;
            let s = bank.skill(&skill_id, version)?;
            if json {
                return print_json(&s);
            }
            show(&s);
        }
        BankCommand::Export { file } => {
            let bank = open_bank(data_dir, None)?;
            let summary = bank.export(&file, crate::now_unix_ms())?;
            if json {
                return print_json(&summary);
            }
            println!(
                "exported {} skill versions, {} meshes, {} plans to {}",
                summary.skills,
                summary.meshes,
                summary.plans,
                file.display()
            );
        }
        BankCommand::Import { file } => {
            let mut bank = open_bank(data_dir, Some(args.text_model))?;
            let summary = bank.import(&file, crate::now_unix_ms())?;
            if json {
                return print_json(&summary);
            }
            println!(
                "imported {} skill versions, {} meshes, {} plans ({} already present, {} embedded \
                 with {})",
                summary.skills_added,
                summary.meshes_added,
                summary.plans_added,
                summary.already_present,
                summary.embedded,
                bank.retrieval_model()
            );
        }
        BankCommand::Retrieve { query, top, status } => {
            let bank = open_bank(data_dir, Some(args.text_model))?;
            let t0 = Instant::now();
            let ranked = bank.retrieve(&query, top, status)?;
            let elapsed_ms = t0.elapsed().as_secs_f64() * 1e3;
            if json {
                let rows: Vec<_> = ranked
                    .iter()
                    .map(|(s, score)| {
                        serde_json::json!({
                            "skill_id": s.skill_id, "version": s.version, "score": score,
                            "subtask_text": s.content.subtask_text,
                            "task_text": s.content.task_text,
                        })
                    })
                    .collect();
                return print_json(&serde_json::json!({
                    "model": bank.retrieval_model(), "elapsed_ms": elapsed_ms, "ranked": rows,
                }));
            }
            for (s, score) in &ranked {
                println!(
                    "{score:8.4}  {}@{}  {}  ({})",
                    s.skill_id, s.version, s.content.subtask_text, s.content.task_text
                );
            }
            println!("{} in {elapsed_ms:.1} ms", bank.retrieval_model());
        }
        BankCommand::Events { since, limit } => {
            let bank = open_bank(data_dir, None)?;
            let events = bank.events_since(since, limit)?;
            if json {
                return print_json(&events);
            }
            for e in &events {
                println!(
                    "{:>6} {:<9} {}@{} {}",
                    e.seq,
                    format!("{:?}", e.kind).to_lowercase(),
                    e.skill_id,
                    e.version,
                    e.content_hash.short()
                );
            }
        }
        BankCommand::Check => {
            let bank = open_bank(data_dir, None)?;
            let report = bank.check()?;
            if json {
                print_json(&report)?;
            } else {
                println!(
                    "integrity {:?}, {} foreign-key violations, {} skill versions, {} meshes, {} \
                     plans, {} events",
                    report.integrity,
                    report.foreign_key_violations,
                    report.skills,
                    report.meshes,
                    report.plans,
                    report.events
                );
                for p in &report.problems {
                    println!("problem: {p}");
                }
            }
            if !report.is_ok() {
                bail!("the bank failed its check");
            }
        }
        BankCommand::Synth { count, seed, start } => {
            let mut bank = open_bank(data_dir, Some(args.text_model))?;
            let mut out = std::io::stdout().lock();
            for i in start..start.saturating_add(count) {
                let s = synthetic::generate(seed, i);
                let stored =
                    bank.insert_skill(&s.skill_id, s.content, &s.meshes, crate::now_unix_ms())?;
                // Printed only after the commit returned: the crash test relies on it.
                writeln!(
                    out,
                    "committed {}@{} {}",
                    stored.skill_id, stored.version, stored.content_hash
                )?;
                out.flush()?;
            }
        }
    }
    Ok(())
}

fn show(s: &Skill) {
    let c = &s.content;
    println!("{}@{}  {}", s.skill_id, s.version, status_name(s.status));
    println!("  content hash   {}", s.content_hash);
    println!(
        "  created        {} ms (supersedes {})",
        s.created_unix_ms,
        s.supersedes.map_or("-".into(), |v| v.to_string())
    );
    println!("  task T_t       {}", c.task_text);
    println!("  subtask        {} ({:?})", c.subtask_text, c.phase);
    for (role, o) in [("master O_m", &c.master), ("slave O_s ", &c.slave)] {
        println!(
            "  {role}     {} ({}), bbox {:.3} × {:.3} × {:.3} m, mesh {}",
            o.name,
            o.category,
            o.bbox_size_m[0],
            o.bbox_size_m[1],
            o.bbox_size_m[2],
            o.mesh.as_ref().map_or("-", |h| h.short())
        );
    }
    println!("  keypoints ℱ    {} frames", c.keypoint_frames.len());
    println!(
        "  waypoints χ    {} demos, {} waypoints",
        c.demo_waypoints.len(),
        c.demo_waypoints.iter().map(Vec::len).sum::<usize>()
    );
    println!("  Φ_s            {}", c.semantic.text);
    println!(
        "  Φ_g            {} grasp regions, program {}",
        c.grasp_regions.len(),
        c.program.as_ref().map_or("-", |p| p.family.as_str())
    );
    println!("  high precision {}", c.high_precision);
    println!("  source demos   {}", c.source_demos.len());
    if let Some(v) = &s.validation {
        println!(
            "  validation     {}/{} episodes from seed {} on {}",
            v.successes, v.episodes, v.first_seed, v.backend
        );
    }
}
