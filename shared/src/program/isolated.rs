//! Process isolation for untrusted programs: the parent spawns `EXE program-sandbox`, sends it
//! a [`SandboxRequest`] (CBOR) on stdin, and reads the result (CBOR) from its stdout. The child
//! sets OS limits on itself (address space, CPU seconds) and runs [`super::run_program`]; the parent
//! kills it past the wall-time limit and turns a death by signal into a [`ProgramError`].
//!
//! The child's side is [`read_request`] + [`super::run_program`] + [`write_response`]; the OS limits
//! are set by the binary (the `fmimic` command's `program-sandbox`).

use std::io::{Read, Write};
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use super::{ProgramError, ProgramInputs, ProgramLimits};
use crate::model::{SkillProgram, Waypoint};

/// The hidden subcommand of the `fmimic` binary that serves one request.
pub const SANDBOX_SUBCOMMAND: &str = "program-sandbox";

/// How long the parent allows past the wall-time limit for the child process to start and
/// answer (loading the binary, decoding, encoding).
const STARTUP_GRACE: Duration = Duration::from_millis(1_000);
/// How often the parent looks whether the child has ended.
const POLL: Duration = Duration::from_millis(1);
/// Largest request the child reads, bytes.
const MAX_REQUEST_BYTES: u64 = 8 * 1024 * 1024;
/// Largest response the parent reads, bytes (100 k waypoints take about 8 MB).
const MAX_RESPONSE_BYTES: u64 = 32 * 1024 * 1024;
/// How much of the child's stderr the parent keeps, bytes.
const MAX_STDERR_BYTES: u64 = 64 * 1024;

/// What the parent sends the sandbox process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SandboxRequest {
    pub program: SkillProgram,
    pub inputs: ProgramInputs,
    pub limits: ProgramLimits,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SandboxResponse {
    result: Result<Vec<Waypoint>, ProgramError>,
}

/// Reads one request (CBOR, bounded in size) — the child's side.
pub fn read_request(reader: impl Read) -> Result<SandboxRequest, ProgramError> {
    let mut bytes = Vec::new();
    reader
        .take(MAX_REQUEST_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| sandbox(format!("reading the request: {e}")))?;
    if bytes.len() as u64 > MAX_REQUEST_BYTES {
        return Err(ProgramError::TooLarge {
            what: format!("sandbox request over {MAX_REQUEST_BYTES} bytes"),
        });
    }
    ciborium::from_reader(bytes.as_slice())
        .map_err(|e| sandbox(format!("decoding the request: {e}")))
}

/// Writes one result (CBOR) — the child's side.
pub fn write_response(
    mut writer: impl Write,
    result: &Result<Vec<Waypoint>, ProgramError>,
) -> std::io::Result<()> {
    let response = SandboxResponse {
        result: result.clone(),
    };
    let mut bytes = Vec::new();
    ciborium::into_writer(&response, &mut bytes).map_err(std::io::Error::other)?;
    writer.write_all(&bytes)?;
    writer.flush()
}

/// Runs a program in a fresh `exe program-sandbox` process under OS limits as well as the
/// engine's; same answer as [`super::run_program`] for programs that stay within the limits.
pub fn run_program_isolated(
    exe: &Path,
    program: &SkillProgram,
    inputs: &ProgramInputs,
    limits: &ProgramLimits,
) -> Result<Vec<Waypoint>, ProgramError> {
    limits.check()?;
    inputs.check()?;
    let request = SandboxRequest {
        program: program.clone(),
        inputs: inputs.clone(),
        limits: limits.clone(),
    };
    let mut bytes = Vec::new();
    ciborium::into_writer(&request, &mut bytes)
        .map_err(|e| sandbox(format!("encoding the request: {e}")))?;

    let mut child = Command::new(exe)
        .arg(SANDBOX_SUBCOMMAND)
        .env_clear()
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| sandbox(format!("starting {}: {e}", exe.display())))?;
    let stdout = reader_thread(child.stdout.take(), MAX_RESPONSE_BYTES);
    let stderr = reader_thread(child.stderr.take(), MAX_STDERR_BYTES);
    if let Some(mut stdin) = child.stdin.take() {
        // A child that died before reading everything is reported by its exit status below.
        let _ = stdin.write_all(&bytes);
    }

    let deadline = Instant::now() + Duration::from_millis(limits.wall_time_ms) + STARTUP_GRACE;
    let (status, killed) = wait_until(&mut child, deadline)?;
    let stdout = join_reader(stdout);
    let stderr = String::from_utf8_lossy(&join_reader(stderr)).into_owned();
    if killed {
        return Err(ProgramError::Timeout {
            limit_ms: limits.wall_time_ms,
        });
    }
    if status.success() {
        let response: SandboxResponse = ciborium::from_reader(stdout.as_slice()).map_err(|e| {
            sandbox(format!(
                "decoding the answer: {e}; stderr: {}",
                tail(&stderr)
            ))
        })?;
        return response.result;
    }
    Err(death(status, &stderr, limits))
}

fn sandbox(reason: String) -> ProgramError {
    ProgramError::Sandbox { reason }
}

fn reader_thread(
    pipe: Option<impl Read + Send + 'static>,
    max: u64,
) -> Option<JoinHandle<Vec<u8>>> {
    pipe.map(|p| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            let mut limited = p.take(max);
            // A broken pipe ends the read; what came so far is what there is.
            let _ = limited.read_to_end(&mut buf);
            // Drain the rest so the child never blocks on a full pipe.
            let _ = std::io::copy(&mut limited.into_inner(), &mut std::io::sink());
            buf
        })
    })
}

fn join_reader(handle: Option<JoinHandle<Vec<u8>>>) -> Vec<u8> {
    handle.and_then(|h| h.join().ok()).unwrap_or_default()
}

/// Waits for the child until `deadline`, then kills it. Returns its status and whether it
/// was killed here.
fn wait_until(child: &mut Child, deadline: Instant) -> Result<(ExitStatus, bool), ProgramError> {
    loop {
        match child.try_wait() {
            Ok(Some(status)) => return Ok((status, false)),
            Ok(None) if Instant::now() >= deadline => {
                // It may have ended between the two calls; wait() reaps it either way.
                let _ = child.kill();
                let status = child
                    .wait()
                    .map_err(|e| sandbox(format!("waiting for the killed child: {e}")))?;
                return Ok((status, true));
            }
            Ok(None) => std::thread::sleep(POLL),
            Err(e) => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(sandbox(format!("waiting for the child: {e}")));
            }
        }
    }
}

// Linux signal numbers (x86-64 and aarch64 agree on these).
const SIGABRT: i32 = 6;
const SIGBUS: i32 = 7;
const SIGKILL: i32 = 9;
const SIGSEGV: i32 = 11;
const SIGXCPU: i32 = 24;

/// What a child that ended without an answer died of. Rust's runtime reports a stack overflow
/// ("has overflowed its stack") and a failed allocation ("memory allocation of N bytes
/// failed") on stderr, then aborts.
fn death(status: ExitStatus, stderr: &str, limits: &ProgramLimits) -> ProgramError {
    let out_of_memory = || ProgramError::TooLarge {
        what: format!(
            "memory (the sandbox's address-space limit is {} bytes)",
            limits.memory_bytes
        ),
    };
    if stderr.contains("overflowed its stack") {
        return ProgramError::StackOverflow;
    }
    if stderr.contains("memory allocation of") {
        return out_of_memory();
    }
    match status.signal() {
        Some(SIGSEGV | SIGBUS) => ProgramError::StackOverflow,
        Some(SIGXCPU) => ProgramError::Timeout {
            limit_ms: limits.wall_time_ms,
        },
        Some(SIGKILL) => ProgramError::Crashed {
            reason: format!(
                "killed by SIGKILL (out of memory?); stderr: {}",
                tail(stderr)
            ),
        },
        Some(SIGABRT) => ProgramError::Crashed {
            reason: format!("aborted; stderr: {}", tail(stderr)),
        },
        Some(signal) => ProgramError::Crashed {
            reason: format!("killed by signal {signal}; stderr: {}", tail(stderr)),
        },
        None => ProgramError::Crashed {
            reason: format!(
                "exited with status {} without an answer; stderr: {}",
                status.code().unwrap_or(-1),
                tail(stderr)
            ),
        },
    }
}

/// The last few lines of the child's stderr, for a message.
fn tail(stderr: &str) -> String {
    let lines: Vec<&str> = stderr.trim_end().lines().collect();
    let start = lines.len().saturating_sub(5);
    lines[start..].join(" | ")
}
