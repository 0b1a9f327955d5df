//! The worker thread a program runs on: a bounded stack of its own, and a caller that stops
//! waiting at the wall-time limit whatever the engine does.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use super::{ProgramError, ProgramLimits};

/// How long past the deadline the caller waits for the engine to stop by itself (its progress
/// hook notices the deadline within 1024 operations).
const GRACE: Duration = Duration::from_millis(50);

/// Runs `job(deadline)` on a fresh thread of `limits.stack_bytes` stack. A job still running
/// past the deadline (plus a short grace) is left to finish on its own: the answer is
/// `Timeout`. A job that panics gives `Crashed`.
pub(crate) fn run_on_worker<T, F>(limits: &ProgramLimits, job: F) -> Result<T, ProgramError>
where
    T: Send + 'static,
    F: FnOnce(Instant) -> Result<T, ProgramError> + Send + 'static,
{
    let wall = Duration::from_millis(limits.wall_time_ms);
    let deadline = Instant::now() + wall;
    let (tx, rx) = mpsc::sync_channel(1);
    let handle = std::thread::Builder::new()
        .name("skill-program".into())
        .stack_size(limits.stack_bytes)
        .spawn(move || {
            // The receiver may have given up (timeout); nothing is left to tell then.
            let _ = tx.send(job(deadline));
        })
        .map_err(|e| ProgramError::Sandbox {
            reason: format!("starting the worker thread: {e}"),
        })?;
    let wait = deadline.saturating_duration_since(Instant::now()) + GRACE;
    match rx.recv_timeout(wait) {
        Ok(result) => {
            // The thread has sent its answer and is ending; joining only reaps it.
            let _ = handle.join();
            result
        }
        Err(mpsc::RecvTimeoutError::Timeout) => Err(ProgramError::Timeout {
            limit_ms: limits.wall_time_ms,
        }),
        Err(mpsc::RecvTimeoutError::Disconnected) => {
            let reason = match handle.join() {
                Err(payload) => panic_text(payload.as_ref()),
                Ok(()) => "the worker thread ended without an answer".into(),
            };
            Err(ProgramError::Crashed { reason })
        }
    }
}

fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        format!("panic: {s}")
    } else if let Some(s) = payload.downcast_ref::<String>() {
        format!("panic: {s}")
    } else {
        "panic".into()
    }
}
