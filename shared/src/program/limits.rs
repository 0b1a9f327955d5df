//! Limits of one skill-program run: the engine's own (operations, nesting, sizes), the worker
//! thread's stack, wall time, and the OS limits of the isolated process.

use serde::{Deserialize, Serialize};

use super::ProgramError;

/// Everything a program run is bounded by. `ProgramLimits::default()` suits the programs the
/// reasoner writes (a few hundred waypoints computed in well under a million operations).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProgramLimits {
    /// Most engine operations (statements, expressions, calls) of one run.
    pub max_operations: u64,
    /// Deepest function-call nesting (recursion).
    pub max_call_levels: usize,
    /// Deepest expression nesting at the top level of the source.
    pub max_expr_depth: usize,
    /// Deepest expression nesting inside a function body.
    pub max_function_expr_depth: usize,
    /// Longest string, bytes (the total of the strings held by one array or map counts).
    pub max_string_bytes: usize,
    /// Most elements of one array, nested arrays included.
    pub max_array_len: usize,
    /// Most entries of one object map, nested maps included.
    pub max_map_len: usize,
    /// Most variables alive at once.
    pub max_variables: usize,
    /// Most functions a program may define.
    pub max_functions: usize,
    /// Longest program source, bytes.
    pub max_source_bytes: usize,
    /// Most waypoints a program may return.
    pub max_waypoints: usize,
    /// Wall-time limit of one run, milliseconds (compile and run).
    pub wall_time_ms: u64,
    /// Stack size of the worker thread that runs the engine, bytes. The engine's nesting
    /// limits keep well inside the default; an overflow aborts the whole process, which is
    /// why untrusted programs should go through the isolated path.
    pub stack_bytes: usize,
    /// Address-space limit of the isolated sandbox process, bytes (not enforced in-process).
    pub memory_bytes: u64,
}

impl Default for ProgramLimits {
    fn default() -> Self {
        Self {
            max_operations: 2_000_000,
            max_call_levels: 32,
            max_expr_depth: 64,
            max_function_expr_depth: 32,
            max_string_bytes: 64 * 1024,
            max_array_len: 100_000,
            max_map_len: 10_000,
            max_variables: 256,
            max_functions: 256,
            max_source_bytes: crate::validate::MAX_PROGRAM_BYTES,
            max_waypoints: 100_000,
            wall_time_ms: 1_000,
            stack_bytes: 16 * 1024 * 1024,
            memory_bytes: 1024 * 1024 * 1024,
        }
    }
}

/// Smallest worker stack accepted; the engine itself needs some room to parse anything.
pub const MIN_STACK_BYTES: usize = 64 * 1024;

impl ProgramLimits {
    /// Refuses limits that are zero where that would make every run fail in a confusing way,
    /// or that are too large to mean anything.
    pub fn check(&self) -> Result<(), ProgramError> {
        let positive = [
            ("max_operations", self.max_operations),
            ("max_call_levels", self.max_call_levels as u64),
            ("max_expr_depth", self.max_expr_depth as u64),
            (
                "max_function_expr_depth",
                self.max_function_expr_depth as u64,
            ),
            ("max_string_bytes", self.max_string_bytes as u64),
            ("max_array_len", self.max_array_len as u64),
            ("max_map_len", self.max_map_len as u64),
            ("max_variables", self.max_variables as u64),
            ("max_source_bytes", self.max_source_bytes as u64),
            ("max_waypoints", self.max_waypoints as u64),
            ("wall_time_ms", self.wall_time_ms),
            ("memory_bytes", self.memory_bytes),
        ];
        if let Some((field, _)) = positive.iter().find(|(_, v)| *v == 0) {
            return Err(invalid(field, "must be positive"));
        }
        if self.stack_bytes < MIN_STACK_BYTES {
            return Err(invalid(
                "stack_bytes",
                &format!("{} is below {MIN_STACK_BYTES}", self.stack_bytes),
            ));
        }
        // An hour is far past any program the reasoner writes; it also keeps the deadline
        // arithmetic (Instant + Duration) away from overflow.
        if self.wall_time_ms > 3_600_000 {
            return Err(invalid(
                "wall_time_ms",
                &format!("{} is above one hour", self.wall_time_ms),
            ));
        }
        Ok(())
    }

    pub(crate) fn apply(&self, engine: &mut rhai::Engine) {
        engine
            .set_max_operations(self.max_operations)
            .set_max_call_levels(self.max_call_levels)
            .set_max_expr_depths(self.max_expr_depth, self.max_function_expr_depth)
            .set_max_string_size(self.max_string_bytes)
            .set_max_array_size(self.max_array_len)
            .set_max_map_size(self.max_map_len)
            .set_max_variables(self.max_variables)
            .set_max_functions(self.max_functions);
    }
}

fn invalid(field: &str, reason: &str) -> ProgramError {
    ProgramError::InvalidInput {
        field: format!("limits.{field}"),
        reason: reason.to_owned(),
    }
}
