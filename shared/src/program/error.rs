//! Errors of skill programs: what a program (or its inputs, or its sandbox) did wrong, worded
//! so that a person — or the VLM asked to fix its program — can act on it.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why a skill program was refused or did not produce waypoints. Serializable: the isolated
/// sandbox process sends it back to its parent, and the learner stores it with the skill.
#[derive(Debug, Clone, PartialEq, Error, Serialize, Deserialize)]
pub enum ProgramError {
    /// The program is not in a language this build runs.
    #[error("programs in {language} are not supported (write Rhai)")]
    UnsupportedLanguage { language: String },

    /// The source does not parse.
    #[error("syntax error{}: {message}", at_line(*.line))]
    Parse {
        line: Option<usize>,
        message: String,
    },

    /// The program failed while running (undefined function or variable, wrong argument
    /// types, an index out of bounds, a `throw`, a bad argument to a pose helper, …).
    #[error("runtime error{}: {message}", at_line(*.line))]
    Runtime {
        line: Option<usize>,
        message: String,
    },

    /// The program ran more operations than allowed (an endless loop, or too much work).
    #[error("the program ran more than {limit} operations (endless loop?)")]
    TooManyOperations { limit: u64 },

    /// Nesting went past a limit: function calls (recursion) or expressions in the source.
    #[error("{what} nested deeper than {limit}")]
    TooDeep { what: String, limit: usize },

    /// A value, the source, or the process memory grew past a limit.
    #[error("too large: {what}")]
    TooLarge { what: String },

    /// The program ran past its wall-time (or CPU-time) limit.
    #[error("the program ran longer than {limit_ms} ms")]
    Timeout { limit_ms: u64 },

    /// The program's value is not a list of waypoints.
    #[error(
        "the program must end with an array of waypoint(t_s, pose) or [t_s, pose]; it gave {found}"
    )]
    NotWaypoints { found: String },

    /// The program gave no waypoints.
    #[error("the program gave no waypoints")]
    EmptyOutput,

    /// The program gave more waypoints than allowed.
    #[error("the program gave {count} waypoints, at most {limit} allowed")]
    TooManyWaypoints { count: usize, limit: usize },

    /// One waypoint of the output is wrong (non-finite, too far, time going back, bad type).
    #[error("waypoint {index}: {reason}")]
    Output { index: usize, reason: String },

    /// The inputs given to the program are invalid (non-finite pose, bad parameter name, …).
    #[error("invalid program input {field}: {reason}")]
    InvalidInput { field: String, reason: String },

    /// The isolated sandbox process overflowed its stack.
    #[error("the sandbox overflowed its stack (recursion too deep for the engine)")]
    StackOverflow,

    /// The sandbox (isolated process or worker thread) died without an answer.
    #[error("the sandbox crashed: {reason}")]
    Crashed { reason: String },

    /// The isolated sandbox could not be started or spoken to.
    #[error("sandbox process: {reason}")]
    Sandbox { reason: String },
}

fn at_line(line: Option<usize>) -> String {
    match line {
        Some(l) => format!(" at line {l}"),
        None => String::new(),
    }
}

use rhai::{EvalAltResult, ParseError, ParseErrorType, Position};

use super::ProgramLimits;

fn line_of(pos: Position) -> Option<usize> {
    pos.line()
}

/// A Rhai parse error as a [`ProgramError`], limits named with their values.
pub(crate) fn from_parse(err: &ParseError, limits: &ProgramLimits) -> ProgramError {
    let line = line_of(err.position());
    match err.err_type() {
        ParseErrorType::ExprTooDeep => ProgramError::TooDeep {
            what: "expressions (parentheses, operators, arrays, maps, blocks)".into(),
            limit: limits.max_expr_depth,
        },
        ParseErrorType::TooManyFunctions => ProgramError::TooLarge {
            what: format!("more than {} functions defined", limits.max_functions),
        },
        ParseErrorType::LiteralTooLarge(what, max) => ProgramError::TooLarge {
            what: format!(
                "{what} literal at line {} (at most {max})",
                line.unwrap_or(0)
            ),
        },
        other => ProgramError::Parse {
            line,
            message: other.to_string(),
        },
    }
}

/// A Rhai evaluation error as a [`ProgramError`]: limits first (even when raised inside a
/// function), the rest as a runtime error with Rhai's own message (which names the call chain).
pub(crate) fn from_eval(err: &EvalAltResult, limits: &ProgramLimits) -> ProgramError {
    match err.unwrap_inner() {
        EvalAltResult::ErrorParsing(kind, pos) => {
            from_parse(&ParseError(Box::new(kind.clone()), *pos), limits)
        }
        EvalAltResult::ErrorTooManyOperations(_) => ProgramError::TooManyOperations {
            limit: limits.max_operations,
        },
        EvalAltResult::ErrorStackOverflow(_) => ProgramError::TooDeep {
            what: "function calls (recursion)".into(),
            limit: limits.max_call_levels,
        },
        EvalAltResult::ErrorDataTooLarge(what, _) => ProgramError::TooLarge {
            what: data_limit(what, limits),
        },
        EvalAltResult::ErrorTooManyVariables(_) => ProgramError::TooLarge {
            what: format!("more than {} variables", limits.max_variables),
        },
        EvalAltResult::ErrorTerminated(..) => ProgramError::Timeout {
            limit_ms: limits.wall_time_ms,
        },
        inner => ProgramError::Runtime {
            line: line_of(inner.position()).or_else(|| line_of(err.position())),
            message: err.to_string(),
        },
    }
}

fn data_limit(what: &str, limits: &ProgramLimits) -> String {
    let limit = if what.contains("string") {
        format!("{} bytes", limits.max_string_bytes)
    } else if what.contains("array") {
        format!("{} elements", limits.max_array_len)
    } else if what.contains("map") {
        format!("{} entries", limits.max_map_len)
    } else {
        return what.to_owned();
    };
    format!("{what} (limit {limit})")
}
