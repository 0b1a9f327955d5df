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
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Where fmimic keeps its state and finds its Python environment.
    Info,
    /// Simulation: task suite, demo recording (runs the `fmimic_sim` Python package).
    #[command(disable_help_flag = true)]
    Sim {
        /// Arguments for `python -m fmimic_sim` (`tasks`, `record --task T …`, `--help`).
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Wire messages: list types, write samples, decode captured bytes to JSON.
    Msg {
        #[command(subcommand)]
        command: MsgCommand,
    },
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
    match cli.command {
        Command::Info => {
            println!("data directory:   {}", data_dir.display());
            println!("cache directory:  {}", env::cache_dir().display());
            println!("python:           {}", env::python().display());
            println!("sim package:      {}", env::sim_dir().display());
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
    }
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
