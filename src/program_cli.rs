//! `fmimic program …` (run a skill program on inputs, for people debugging a skill) and the
//! hidden `fmimic program-sandbox` (the isolated process of
//! `fmimic_shared::program::run_program_isolated`).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Subcommand;
use fmimic_shared::model::{ProgramLanguage, SkillProgram, Waypoint};
use fmimic_shared::program::{
    ProgramError, ProgramInputs, ProgramLimits, SandboxRequest, read_request, run_program,
    run_program_isolated, write_response,
};
use rlimit::Resource;

#[derive(Subcommand, Debug)]
pub enum ProgramCommand {
    /// Run a Rhai skill program on inputs (JSON: master, slave, master_keypoint,
    /// slave_keypoint, params) and print its waypoints.
    Run {
        file: PathBuf,
        #[arg(long, value_name = "INPUTS.json")]
        inputs: PathBuf,
        /// Print the waypoints as JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Run in a separate sandbox process with OS limits (as for untrusted programs).
        #[arg(long)]
        isolated: bool,
        /// Limits as JSON (fields of ProgramLimits; missing ones take the defaults).
        #[arg(long, value_name = "LIMITS.json")]
        limits: Option<PathBuf>,
    },
    /// Compile a program without running it.
    Check { file: PathBuf },
}

pub fn program(command: ProgramCommand) -> Result<ExitCode> {
    match command {
        ProgramCommand::Run {
            file,
            inputs,
            json,
            isolated,
            limits,
        } => {
            let program = read_program(&file)?;
            let inputs: ProgramInputs = read_json(&inputs)?;
            let limits: ProgramLimits = match limits {
                Some(path) => read_json(&path)?,
                None => ProgramLimits::default(),
            };
            let result = if isolated {
                let exe = std::env::current_exe().context("finding the fmimic executable")?;
                run_program_isolated(&exe, &program, &inputs, &limits)
            } else {
                run_program(&program, &inputs, &limits)
            };
            let waypoints = result.with_context(|| format!("running {}", file.display()))?;
            if json {
                println!("{}", serde_json::to_string_pretty(&waypoints)?);
            } else {
                print_table(&waypoints);
            }
            Ok(ExitCode::SUCCESS)
        }
        ProgramCommand::Check { file } => {
            let program = read_program(&file)?;
            fmimic_shared::program::check_program(&program.source)
                .with_context(|| format!("checking {}", file.display()))?;
            println!("{}: ok", file.display());
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn read_program(path: &Path) -> Result<SkillProgram> {
    let source =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(SkillProgram {
        language: ProgramLanguage::Rhai,
        source,
        family: path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
    })
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

fn print_table(waypoints: &[Waypoint]) {
    println!(
        "{:>5} {:>8} {:>9} {:>9} {:>9} {:>8} {:>8} {:>8}",
        "#", "t_s", "x_m", "y_m", "z_m", "roll", "pitch", "yaw"
    );
    for (i, w) in waypoints.iter().enumerate() {
        let p = &w.master_keypoint_from_slave_keypoint;
        let t = p.translation.vector;
        let (roll, pitch, yaw) = p.rotation.euler_angles();
        println!(
            "{i:>5} {:>8.3} {:>9.5} {:>9.5} {:>9.5} {roll:>8.4} {pitch:>8.4} {yaw:>8.4}",
            w.t_s, t.x, t.y, t.z
        );
    }
}

/// The isolated sandbox: read one request on stdin, limit this process, run it, answer on
/// stdout. Always answers (an error is an answer) unless the OS ends it.
pub fn sandbox() -> Result<ExitCode> {
    let result = read_request(std::io::stdin().lock()).and_then(|request| {
        limit_self(&request.limits)?;
        serve(&request)
    });
    write_response(std::io::stdout().lock(), &result).context("writing the answer")?;
    std::io::stdout().flush().context("writing the answer")?;
    Ok(ExitCode::SUCCESS)
}

fn serve(request: &SandboxRequest) -> Result<Vec<Waypoint>, ProgramError> {
    run_program(&request.program, &request.inputs, &request.limits)
}

/// OS limits on this process: address space, CPU seconds (a little over the wall time), no
/// core files, no file writes.
fn limit_self(limits: &ProgramLimits) -> Result<(), ProgramError> {
    let cpu_s = limits.wall_time_ms.div_ceil(1000) + 1;
    let set = |resource: Resource, soft: u64, hard: u64| {
        resource.set(soft, hard).map_err(|e| ProgramError::Sandbox {
            reason: format!("setting {resource:?} to {soft}: {e}"),
        })
    };
    set(Resource::AS, limits.memory_bytes, limits.memory_bytes)?;
    set(Resource::CPU, cpu_s, cpu_s + 1)?;
    set(Resource::CORE, 0, 0)?;
    set(Resource::FSIZE, 0, 0)?;
    Ok(())
}
