//! Driving the sim side from Rust: recording a scripted demo with `fmimic_sim record`.

use std::path::Path;

use anyhow::{Context, Result, bail};

use crate::env;

/// What to record.
#[derive(Debug, Clone)]
pub struct RecordRequest<'a> {
    pub task: &'a str,
    pub variant: &'a str,
    pub seed: u64,
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    /// Further recorder flags (`--hand`, `--moving-camera`, `--color-format png`, …).
    pub extra: &'a [&'a str],
}

/// Records a demo to `out`; returns whether the demonstrator reached the task's goal.
pub fn record(request: &RecordRequest<'_>, out: &Path) -> Result<bool> {
    let output = env::python_module("fmimic_sim")
        .args([
            "record",
            "--task",
            request.task,
            "--variant",
            request.variant,
        ])
        .args([
            "--seed",
            &request.seed.to_string(),
            "--fps",
            &request.fps.to_string(),
        ])
        .args([
            "--width",
            &request.width.to_string(),
            "--height",
            &request.height.to_string(),
        ])
        .arg("--out")
        .arg(out)
        .args(request.extra)
        .output()
        .with_context(|| format!("starting {} (run infra/setup.sh)", env::python().display()))?;
    // Exit code 2: recorded, but the demonstrator did not reach the goal.
    match output.status.code() {
        Some(0) => Ok(true),
        Some(2) => Ok(false),
        _ => bail!(
            "recording {} failed: {}",
            request.task,
            String::from_utf8_lossy(&output.stderr).trim()
        ),
    }
}
