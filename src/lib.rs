//! The `fmimic` command's plumbing: where state lives and how the project's Python environment
//! (the sim side) is found. The command itself is `src/main.rs`.

pub mod bank_cli;
pub mod demo;
pub mod env;
pub mod fleet_bench;
pub mod fleet_cli;
pub mod ground_png;
pub mod inspect;
pub mod learn;
pub mod program_cli;
pub mod reasoner_cli;
pub mod sim;
pub mod text_model;
