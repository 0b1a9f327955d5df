//! The `fmimic` command's plumbing: where state lives and how the project's Python environment
//! (the sim side) is found. The command itself is `src/main.rs`.

pub mod bank_cli;
pub mod demo;
pub mod env;
pub mod eval;
pub mod fleet_bench;
pub mod fleet_cli;
pub mod ground_png;
pub mod ground_rerun;
pub mod inspect;
pub mod learn;
pub mod learn_bench;
pub mod learn_job;
pub mod local_fleet;
pub mod program_cli;
pub mod reasoner_cli;
pub mod run_local;
pub mod sim;
pub mod skill_show;
pub mod text_model;
pub mod tracking_report;
pub mod validate;

/// Milliseconds since the Unix epoch (0 if the clock is before it).
pub fn now_unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}
