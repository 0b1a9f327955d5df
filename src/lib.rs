//! The `fmimic` command's plumbing: where state lives and how the project's Python environment
//! (the sim side) is found. The command itself is `src/main.rs`.

pub mod bank_cli;
pub mod demo;
pub mod env;
pub mod sim;
pub mod text_model;
