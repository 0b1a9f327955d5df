//! `fmimic`: the one command a user needs.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use fmimic::env;
use fmimic_shared::protocol::samples::{self, AnyMessage};

#[derive(Parser, Debug)]
#[command(
    name = "fmimic",
    version,
    about = "Learn fine-grained manipulation skills from RGB-D demos; run them on a fleet"
)]
struct Cli {
    /// Data directory holding all state (bank, demos, caches). Default: $FMIMIC_DATA, else
    /// ~/.local/share/fmimic.
    #[arg(long, global = true, value_name = "DIR")]
    data: Option<PathBuf>,
    /// Reasoner config (TOML, see infra/reasoner.toml): offline (default) or an
    /// OpenAI-compatible server.
    #[arg(long, global = true, value_name = "FILE", env = "FMIMIC_REASONER")]
    reasoner: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The main job, end to end in this process: record sim demos, learn them, validate and
    /// publish the skills, sync them to an edge agent over Zenoh, run the tasks on a sim robot.
    Demo {
        /// Tasks (comma-separated).
        #[arg(long, value_delimiter = ',', default_values_t = fmimic::demo::DEFAULT_TASKS.iter().map(|s| s.to_string()))]
        tasks: Vec<String>,
        /// Demos learned from per task.
        #[arg(long, default_value_t = 1)]
        demos: usize,
        /// Validation episodes per task before publishing.
        #[arg(long, default_value_t = 5)]
        validation_episodes: u32,
        /// Runs per task on the fleet.
        #[arg(long, default_value_t = 5)]
        episodes: u32,
        /// First seed of the runs.
        #[arg(long, default_value_t = 1000)]
        seed: u64,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Benchmarks of the pipeline's steps (`docs/BENCHMARKS.md`).
    Bench {
        #[command(subcommand)]
        command: BenchCommand,
    },
    /// Validate candidate skill versions on CPU MuJoCo through the edge executor; publish those
    /// that pass.
    Validate(fmimic::validate::ValidateArgs),
    /// Learn skills of sim tasks from 1, 5, … demos and run them on fresh seeds through the
    /// edge executor: success per task and overall.
    Eval(fmimic::eval::EvalArgs),
    /// Where fmimic keeps its state and finds its Python environment.
    Info,
    /// Simulation: task suite, demo recording (runs the `fmimic_sim` Python package).
    #[command(disable_help_flag = true)]
    Sim {
        /// Arguments for `python -m fmimic_sim` (`tasks`, `record --task T …`, `--help`).
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Ground a demo recording: segments with phase, master / slave, gripper and object tracks.
    /// Stored as JSON in the data directory (grounded/<name>.json).
    Ground {
        demo: PathBuf,
        /// The task instruction T_t (default: the recording's own).
        #[arg(long)]
        task: Option<String>,
        /// Print the grounded demo as JSON instead of a summary.
        #[arg(long)]
        json: bool,
        /// Score against the recording's ground truth (`/gt/…`, sim recordings) and print the
        /// evaluation as JSON.
        #[arg(long)]
        eval: bool,
        /// Also draw the tracks over a keyframe (colour, else shaded depth) to this PNG.
        #[arg(long, value_name = "FILE")]
        png: Option<PathBuf>,
        /// The keyframe the PNG shows: 0 is the first (keyframes every 3 s, at least 5).
        #[arg(long, value_name = "N", default_value_t = 0, requires = "png")]
        keyframe: usize,
        /// Also write a rerun recording of the grounding (frames, camera, tracks with their
        /// models, paths, segments) to this .rrd file; in builds with `--features rerun`.
        #[arg(long, value_name = "FILE")]
        rerun: Option<PathBuf>,
        /// Smooth the object tracks (factor graph with a motion prior) after ICP tracking.
        #[arg(long)]
        smooth: bool,
        /// Channel map: a TOML file, or a preset name (sim, realsense, orbbec).
        #[arg(long, value_name = "FILE")]
        channels: Option<PathBuf>,
    },
    /// Learn a task's skills from its demos: grounding, keypoints and waypoints, grasp regions,
    /// skill programs checked against the demos; prints the skills and their reproduction error.
    Learn {
        #[arg(required = true)]
        demos: Vec<PathBuf>,
        /// The task instruction T_t (default: the recordings' own).
        #[arg(long)]
        task: Option<String>,
        /// Write the plan and the skills (JSON) to this file.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print the summary as JSON.
        #[arg(long)]
        json: bool,
        /// Do not store the plan and the skills in the bank (default: stored as candidates).
        #[arg(long)]
        no_bank: bool,
    },
    /// Skills: adapt to a scene.
    Skill {
        #[command(subcommand)]
        command: SkillCommand,
    },
    /// What a recording (MCAP) holds: channels, schemas, message counts, metadata.
    Inspect {
        file: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Channel map: a TOML file, or a preset name (sim, realsense, orbbec).
        #[arg(long, value_name = "FILE")]
        channels: Option<PathBuf>,
    },
    /// The knowledge bank (<data>/bank.sqlite): list, show, export, import, retrieve, check.
    Bank(fmimic::bank_cli::BankArgs),
    /// Wire messages: list types, write samples, decode captured bytes to JSON.
    Msg {
        #[command(subcommand)]
        command: MsgCommand,
    },
    /// Skill programs: run one on inputs, or check it.
    Program {
        #[command(subcommand)]
        command: fmimic::program_cli::ProgramCommand,
    },
    /// Fleet services: `serve cloud` (the bank on Zenoh), `serve edge --robot R` (a robot's agent).
    Serve {
        #[command(subcommand)]
        command: fmimic::fleet_cli::ServeCommand,
    },
    /// A Zenoh router for a fleet deployment (infra/zenoh/router.json5).
    Router(fmimic::fleet_cli::RouterArgs),
    /// Run an instruction on a robot through its edge agent.
    Run(fmimic::fleet_cli::RunArgs),
    /// The fleet from the operator's side: publish a skill version, a cloud's status.
    Fleet {
        #[command(subcommand)]
        command: fmimic::fleet_cli::FleetCommand,
    },
    /// The isolated skill-program sandbox (reads a request on stdin; used internally).
    #[command(name = "program-sandbox", hide = true)]
    ProgramSandbox,
}

#[derive(Subcommand, Debug)]
enum BenchCommand {
    /// The skill learner on one grounded demo per task (offline reasoner), against the paper.
    Learn(fmimic::learn_bench::LearnBenchArgs),
}

#[derive(Subcommand, Debug)]
enum SkillCommand {
    /// The open-loop plan (gripper commands and world-frame gripper poses) of a learned task on
    /// a scene (a JSON list of `{name, world_from_object, properties?}`, properties as perceived),
    /// checked as the executor checks its candidates: the first plan whose path and put-downs are
    /// feasible, on the scene or with a symmetric object's frame turned about its axis.
    Plan {
        /// A learned task as written by `fmimic learn --out`.
        #[arg(long)]
        skills: PathBuf,
        #[arg(long)]
        scene: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Run an instruction with the edge executor on a sim robot (bridge on stdio, no Zenoh).
    Run(SkillRunArgs),
    /// A skill version from the bank; `--png` draws its interaction view I_V (objects,
    /// keypoint frames T_n, waypoint paths).
    Show(fmimic::skill_show::ShowArgs),
}

/// `fmimic skill run` arguments (the executor on a sim robot over stdio).
#[derive(clap::Args, Debug)]
struct SkillRunArgs {
    /// Learned task files (`fmimic learn --out`), repeatable: the skills and plans to use.
    #[arg(long, required = true)]
    skills: Vec<PathBuf>,
    /// How the robot bridge is reached: `stdio` (a child `fmimic_sim.bridge --stdio`).
    #[arg(long, default_value = "stdio", value_parser = ["stdio"])]
    bridge: String,
    /// The sim task and seed to reset the robot to.
    #[arg(long)]
    task: String,
    #[arg(long, default_value = "seen", value_parser = ["seen", "unseen"])]
    variant: String,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    perception: fmimic::run_local::Perception,
    /// Write the run's MCAP log here.
    #[arg(long)]
    log: Option<PathBuf>,
    #[arg(long)]
    json: bool,
    /// The instruction.
    instruction: String,
}

#[derive(Subcommand, Debug)]
enum MsgCommand {
    /// The message types of the protocol.
    Types,
    /// Write a sample message of a type as CBOR.
    Sample {
        #[arg(long = "type", value_name = "TYPE")]
        message_type: String,
        #[arg(long)]
        out: PathBuf,
    },
    /// Decode and validate a CBOR message of a type; print it as JSON.
    Decode {
        #[arg(long = "type", value_name = "TYPE")]
        message_type: String,
        file: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    let data_dir = env::data_dir(cli.data.as_deref());
    let reasoner_file = cli.reasoner.clone();
    match cli.command {
        Command::Demo {
            tasks,
            demos,
            validation_episodes,
            episodes,
            seed,
            json,
        } => {
            let options = fmimic::demo::DemoOptions {
                tasks,
                demos,
                validation_episodes,
                episodes,
                first_seed: seed,
                ..fmimic::demo::DemoOptions::default()
            };
            let report = fmimic::demo::run(&data_dir, &options, &mut |line| eprintln!("  {line}"))?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                fmimic::demo::print_table(&report);
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench {
            command: BenchCommand::Learn(args),
        } => fmimic::learn_bench::cli(&data_dir, args).map(|()| ExitCode::SUCCESS),
        Command::Validate(args) => {
            fmimic::validate::cli(&data_dir, args).map(|()| ExitCode::SUCCESS)
        }
        Command::Eval(args) => fmimic::eval::cli(&data_dir, args).map(|()| ExitCode::SUCCESS),
        Command::Info => {
            println!("data directory:   {}", data_dir.display());
            println!("cache directory:  {}", env::cache_dir().display());
            println!("python:           {}", env::python().display());
            println!("sim package:      {}", env::sim_dir().display());
            println!(
                "text model:       {}",
                env::minilm_dir().map_or("not found (bank retrieval uses BM25)".into(), |d| d
                    .display()
                    .to_string())
            );
            println!(
                "schema version:   {}",
                fmimic_shared::validate::SCHEMA_VERSION
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Sim { args } => {
            let status = env::python_module("fmimic_sim")
                .args(&args)
                .status()
                .with_context(|| {
                    format!("starting {} (run infra/setup.sh)", env::python().display())
                })?;
            Ok(if status.success() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(status.code().unwrap_or(1) as u8)
            })
        }
        Command::Msg { command } => msg(command),
        Command::Program { command } => fmimic::program_cli::program(command),
        Command::ProgramSandbox => fmimic::program_cli::sandbox(),
        Command::Serve { command } => {
            fmimic::fleet_cli::serve(&data_dir, command).map(|()| ExitCode::SUCCESS)
        }
        Command::Router(args) => fmimic::fleet_cli::router(args).map(|()| ExitCode::SUCCESS),
        Command::Run(args) => fmimic::fleet_cli::run(args).map(|()| ExitCode::SUCCESS),
        Command::Fleet { command } => {
            fmimic::fleet_cli::fleet(&data_dir, command).map(|()| ExitCode::SUCCESS)
        }
        Command::Learn {
            demos,
            task,
            out,
            json,
            no_bank,
        } => {
            let reasoner = fmimic_cloud::reasoner::OfflineReasoner::default();
            let (learned, summary) =
                fmimic::learn::learn_demos(&demos, task.as_deref(), &reasoner)?;
            if let Some(out) = out {
                let file = fmimic::learn::LearnedTaskFile {
                    plan: learned.plan.clone(),
                    skills: learned
                        .skills
                        .iter()
                        .map(|s| (s.skill_id.clone(), s.content.clone()))
                        .collect(),
                };
                std::fs::write(&out, serde_json::to_string_pretty(&file)?)
                    .with_context(|| format!("writing {}", out.display()))?;
            }
            let stored = if no_bank {
                Vec::new()
            } else {
                let mut bank = fmimic::bank_cli::open_bank(
                    &data_dir,
                    Some(fmimic::text_model::TextModel::Auto),
                )?;
                bank.insert_learned(&learned, fmimic::now_unix_ms())?
            };
            if json {
                let mut value = serde_json::to_value(&summary)?;
                value["stored"] = serde_json::json!(
                    stored
                        .iter()
                        .map(|s| serde_json::json!({
                            "skill_id": s.skill_id,
                            "version": s.version,
                            "status": s.status,
                        }))
                        .collect::<Vec<_>>()
                );
                println!("{}", serde_json::to_string_pretty(&value)?);
            } else {
                fmimic::learn::print_summary(&summary);
                for s in &stored {
                    println!("bank: {}@{} ({:?})", s.skill_id, s.version, s.status);
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Skill {
            command:
                SkillCommand::Plan {
                    skills,
                    scene,
                    json,
                },
        } => {
            let text = std::fs::read_to_string(&skills)
                .with_context(|| format!("reading {}", skills.display()))?;
            let task: fmimic::learn::LearnedTaskFile = serde_json::from_str(&text)
                .with_context(|| format!("{}: not a learned task", skills.display()))?;
            let text = std::fs::read_to_string(&scene)
                .with_context(|| format!("reading {}", scene.display()))?;
            let scene = scene_of_json(&text)
                .with_context(|| format!("{}: not a scene", scene.display()))?;
            let checked = fmimic_edge::executor::checked_open_loop_plan(
                &task.skills,
                &scene,
                &fmimic_edge::executor::OpenLoopCheckParams::default(),
            )?;
            let f = &checked.feasibility;
            if let Some(problem) = f.first_problem.as_deref().filter(|_| !f.fully_feasible()) {
                eprintln!(
                    "warning: no plan of {} checked is feasible; the best ({:.0}% feasible): {problem}",
                    checked.plans_checked,
                    f.fraction * 100.0
                );
            }
            if json {
                let value = serde_json::json!({
                    "steps": &checked.plan.steps,
                    "skill_starts": &checked.plan.skill_starts,
                    "symmetry_turns_rad": &checked.symmetry_turns,
                    "perceived_symmetries": scene
                        .iter()
                        .filter_map(|o| {
                            let s = o.properties.as_ref()?.perceived_symmetry.as_ref()?;
                            Some((o.name.clone(), s.clone()))
                        })
                        .collect::<std::collections::BTreeMap<_, _>>(),
                    "plans_checked": checked.plans_checked,
                    "infeasible_as_given": &checked.infeasible_as_given,
                    "feasibility": {
                        "feasible": f.fully_feasible(),
                        "fraction": f.fraction,
                        "first_problem": &f.first_problem,
                    },
                });
                println!("{}", serde_json::to_string_pretty(&value)?);
            } else {
                for (object, turn) in &checked.symmetry_turns {
                    println!(
                        "{object}: canonical frame turned {:.0}° about its symmetry axis ({})",
                        turn.to_degrees(),
                        checked.infeasible_as_given.as_deref().unwrap_or("")
                    );
                }
                for step in &checked.plan.steps {
                    println!("{step:?}");
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Skill {
            command: SkillCommand::Show(a),
        } => fmimic::skill_show::cli(&data_dir, a).map(|()| ExitCode::SUCCESS),
        Command::Skill {
            command: SkillCommand::Run(a),
        } => {
            let run = fmimic::run_local::LocalRun {
                skills: a.skills,
                task: a.task,
                variant: if a.variant == "unseen" {
                    fmimic_edge::robot::Variant::Unseen
                } else {
                    fmimic_edge::robot::Variant::Seen
                },
                seed: a.seed,
                instruction: a.instruction,
                perception: a.perception,
                log: a.log,
            };
            let _ = a.bridge;
            let success = fmimic::run_local::run(&run, a.json)?;
            Ok(if success {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(3)
            })
        }
        Command::Bank(args) => fmimic::bank_cli::run(&data_dir, args).map(|()| ExitCode::SUCCESS),
        Command::Ground {
            demo,
            task,
            json,
            eval,
            png,
            keyframe,
            rerun,
            smooth,
            channels,
        } => {
            if rerun.is_some() {
                fmimic::ground_rerun::check_available()?;
            }
            let mut params = fmimic_cloud::grounding::GroundingParams::default();
            if let Some(spec) = &channels {
                params.channels = fmimic_cloud::ingest::ChannelMap::load(spec)?;
            }
            if smooth {
                params.smoothing = Some(fmimic_cloud::grounding::SmoothingParams::default());
            }
            let reasoner = fmimic::reasoner_cli::reasoner(reasoner_file.as_deref(), &data_dir)?;
            let (grounded, timings) = fmimic_cloud::grounding::ground(
                &demo,
                task.as_deref(),
                &params,
                reasoner.as_ref(),
            )?;
            let dir = data_dir.join("grounded");
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            let stem = demo
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "demo".into());
            let out = dir.join(format!("{stem}.json"));
            let text = serde_json::to_string_pretty(&grounded)?;
            std::fs::write(&out, &text).with_context(|| format!("writing {}", out.display()))?;
            if let Some(file) = &png {
                fmimic::ground_png::write_with_channels(
                    &demo,
                    &grounded,
                    keyframe,
                    &params.channels,
                    file,
                )?;
            }
            if let Some(file) = &rerun {
                fmimic::ground_rerun::write(&demo, &grounded, &params.channels, file)?;
            }
            if eval {
                let metadata = fmimic_cloud::grounding::demo_metadata(&demo)?;
                let hand = fmimic_cloud::grounding::demonstrator_entity(&metadata, &params.video)
                    .context("the recording names no demonstrator (gripper or hand)")?;
                let evaluation = fmimic_cloud::grounding::evaluate(
                    &demo,
                    &grounded,
                    timings,
                    &hand,
                    &params.channels,
                )?;
                let mut value = serde_json::to_value(&evaluation)?;
                value["stored"] = serde_json::Value::String(out.display().to_string());
                if json {
                    value["grounded"] = serde_json::to_value(&grounded)?;
                }
                println!("{}", serde_json::to_string_pretty(&value)?);
                return Ok(ExitCode::SUCCESS);
            }
            if json {
                println!("{text}");
                return Ok(ExitCode::SUCCESS);
            }
            println!(
                "{}: {} frames, task {:?}",
                demo.display(),
                grounded.frames,
                grounded.task_text.as_deref().unwrap_or("-")
            );
            println!(
                "{:>3} {:<13} {:>5} {:>5} {:<12} {:<12} {:>5} {:>6} {:>6}  text",
                "#", "phase", "t_b", "t_e", "master", "slave", "ξ_G", "ξ_O m", "ξ_O s"
            );
            for seg in &grounded.segments {
                println!(
                    "{:>3} {:<13} {:>5} {:>5} {:<12} {:<12} {:>5} {:>6} {:>6}  {}",
                    seg.index,
                    format!("{:?}", seg.phase).to_lowercase(),
                    seg.begin_frame,
                    seg.end_frame,
                    seg.master,
                    seg.slave,
                    seg.gripper_in_camera.len(),
                    seg.master_in_camera.len(),
                    seg.slave_in_camera.len(),
                    seg.text
                );
            }
            println!(
                "timing: video parsing {:.2} s, subtask recognition {:.3} s, interaction estimation {:.2} s, total {:.2} s",
                timings.video_parsing,
                timings.subtask_recognition,
                timings.interaction_estimation,
                timings.total
            );
            println!("stored {}", out.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Inspect {
            file,
            json,
            channels,
        } => {
            fmimic::inspect::run(&file, channels.as_deref(), json)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// The objects of a `fmimic skill plan` scene: `{name, world_from_object, properties?,
/// model?}`, where `model` is the mesh the robot perceives the object with (`ObjectMesh` JSON),
/// read as the executor reads a robot's `object_boxes`: into the properties' perceived
/// symmetry.
fn scene_of_json(text: &str) -> Result<Vec<fmimic_edge::adapter::SceneObject>> {
    let values: Vec<serde_json::Value> = serde_json::from_str(text)?;
    values
        .into_iter()
        .enumerate()
        .map(|(i, mut value)| {
            let model = value.as_object_mut().and_then(|o| o.remove("model"));
            let mut object: fmimic_edge::adapter::SceneObject =
                serde_json::from_value(value).with_context(|| format!("object {i}"))?;
            if let Some(model) = model {
                let mesh: fmimic_shared::model::ObjectMesh = serde_json::from_value(model)
                    .with_context(|| format!("object {i} ({}): model", object.name))?;
                fmimic_shared::validate::Validate::validate(&mesh)
                    .with_context(|| format!("object {i} ({}): model", object.name))?;
                let symmetry = fmimic_shared::model::model_symmetry::mesh_symmetry(&mesh)
                    .with_context(|| format!("object {i} ({}): model", object.name))?;
                let Some(properties) = object.properties.as_mut() else {
                    bail!("object {i} ({}): a model without properties", object.name);
                };
                properties.perceived_symmetry = Some(symmetry);
            }
            Ok(object)
        })
        .collect()
}

fn msg(command: MsgCommand) -> Result<ExitCode> {
    match command {
        MsgCommand::Types => {
            for name in AnyMessage::NAMES {
                println!("{name}");
            }
        }
        MsgCommand::Sample { message_type, out } => {
            let Some(sample) = samples::all()
                .into_iter()
                .find(|m| m.name() == message_type)
            else {
                bail!("unknown message type {message_type:?} (see `fmimic msg types`)");
            };
            std::fs::write(&out, sample.encode()?)
                .with_context(|| format!("writing {}", out.display()))?;
        }
        MsgCommand::Decode { message_type, file } => {
            let bytes =
                std::fs::read(&file).with_context(|| format!("reading {}", file.display()))?;
            let Some(decoded) = AnyMessage::decode(&message_type, &bytes) else {
                bail!("unknown message type {message_type:?} (see `fmimic msg types`)");
            };
            let message = decoded
                .with_context(|| format!("{} is not a valid {message_type}", file.display()))?;
            println!("{}", serde_json::to_string_pretty(&message.to_json()?)?);
        }
    }
    Ok(ExitCode::SUCCESS)
}
