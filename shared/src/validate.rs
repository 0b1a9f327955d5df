//! Checks every record and message passes on receipt: schema version, finite numbers, bounded
//! sizes, well-formed names. Failures are values naming the field and what was wrong.

use nalgebra::Isometry3;
use thiserror::Error;

use crate::model::pose::pose_is_finite;

/// The schema version of every record and message this build writes and accepts.
pub const SCHEMA_VERSION: u32 = 1;

/// Longest free text (task and subtask descriptions, error messages), in bytes.
pub const MAX_TEXT_BYTES: usize = 4096;
/// Longest skill program source, in bytes.
pub const MAX_PROGRAM_BYTES: usize = 256 * 1024;
/// Longest name used in a key (robot, skill, job, object), in bytes.
pub const MAX_NAME_BYTES: usize = 128;
/// Most items in any one list of a message (waypoints, poses, skills, frames).
pub const MAX_ITEMS: usize = 100_000;

/// What a record or message failed on.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ValidationError {
    #[error("{what}: schema version {found}, this build speaks {expected}")]
    WrongVersion {
        what: &'static str,
        found: u32,
        expected: u32,
    },
    #[error("{field}: non-finite value")]
    NonFinite { field: String },
    #[error("{field}: {len} bytes, at most {max} allowed")]
    TooLong {
        field: String,
        len: usize,
        max: usize,
    },
    #[error("{field}: {len} items, at most {max} allowed")]
    TooMany {
        field: String,
        len: usize,
        max: usize,
    },
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: String },
}

/// A record or message that can check itself after decoding.
pub trait Validate {
    fn validate(&self) -> Result<(), ValidationError>;
}

pub fn version(what: &'static str, found: u32) -> Result<(), ValidationError> {
    if found == SCHEMA_VERSION {
        Ok(())
    } else {
        Err(ValidationError::WrongVersion {
            what,
            found,
            expected: SCHEMA_VERSION,
        })
    }
}

pub fn finite(field: &str, value: f64) -> Result<(), ValidationError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ValidationError::NonFinite {
            field: field.to_owned(),
        })
    }
}

pub fn finite_all(field: &str, values: &[f64]) -> Result<(), ValidationError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(ValidationError::NonFinite {
            field: format!("{field}[{i}]"),
        }),
    }
}

pub fn pose(field: &str, pose: &Isometry3<f64>) -> Result<(), ValidationError> {
    if pose_is_finite(pose) {
        Ok(())
    } else {
        Err(ValidationError::NonFinite {
            field: field.to_owned(),
        })
    }
}

/// A value that must lie in `[lo, hi]` (and be finite).
pub fn in_range(field: &str, value: f64, lo: f64, hi: f64) -> Result<(), ValidationError> {
    finite(field, value)?;
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(ValidationError::Invalid {
            field: field.to_owned(),
            reason: format!("{value} outside [{lo}, {hi}]"),
        })
    }
}

pub fn text(field: &str, s: &str, max: usize) -> Result<(), ValidationError> {
    if s.len() <= max {
        Ok(())
    } else {
        Err(ValidationError::TooLong {
            field: field.to_owned(),
            len: s.len(),
            max,
        })
    }
}

pub fn items(field: &str, len: usize, max: usize) -> Result<(), ValidationError> {
    if len <= max {
        Ok(())
    } else {
        Err(ValidationError::TooMany {
            field: field.to_owned(),
            len,
            max,
        })
    }
}

/// A name that becomes one Zenoh key segment: 1–128 bytes of `[A-Za-z0-9_.-]`, not `.` or `..`.
pub fn name(field: &str, s: &str) -> Result<(), ValidationError> {
    let invalid = |reason: String| {
        Err(ValidationError::Invalid {
            field: field.to_owned(),
            reason,
        })
    };
    if s.is_empty() {
        return invalid("empty name".into());
    }
    if s.len() > MAX_NAME_BYTES {
        return Err(ValidationError::TooLong {
            field: field.to_owned(),
            len: s.len(),
            max: MAX_NAME_BYTES,
        });
    }
    if s == "." || s == ".." {
        return invalid(format!("{s:?} is not a name"));
    }
    match s
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.')))
    {
        Some(c) => invalid(format!(
            "character {c:?} not allowed in a name (use A-Z a-z 0-9 _ - .)"
        )),
        None => Ok(()),
    }
}

/// Validates each item of a list, naming the failing index.
pub fn each<T: Validate>(field: &str, list: &[T], max: usize) -> Result<(), ValidationError> {
    items(field, list.len(), max)?;
    for (i, item) in list.iter().enumerate() {
        item.validate()
            .map_err(|e| prefix(&format!("{field}[{i}]"), e))?;
    }
    Ok(())
}

/// Puts `outer` in front of the field path of an error from a nested value.
pub fn prefix(outer: &str, e: ValidationError) -> ValidationError {
    let join = |f: String| format!("{outer}.{f}");
    match e {
        ValidationError::NonFinite { field } => ValidationError::NonFinite { field: join(field) },
        ValidationError::TooLong { field, len, max } => ValidationError::TooLong {
            field: join(field),
            len,
            max,
        },
        ValidationError::TooMany { field, len, max } => ValidationError::TooMany {
            field: join(field),
            len,
            max,
        },
        ValidationError::Invalid { field, reason } => ValidationError::Invalid {
            field: join(field),
            reason,
        },
        other @ ValidationError::WrongVersion { .. } => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_key_safe() {
        assert!(name("robot", "franka-01_a.b").is_ok());
        for bad in ["", "a/b", "a*", "$x", "a b", "..", "é"] {
            assert!(name("robot", bad).is_err(), "{bad:?} accepted");
        }
        assert!(name("robot", &"x".repeat(129)).is_err());
    }

    #[test]
    fn nested_errors_name_the_path() {
        let e = prefix(
            "waypoints[3]",
            ValidationError::NonFinite {
                field: "pose".into(),
            },
        );
        assert_eq!(e.to_string(), "waypoints[3].pose: non-finite value");
    }

    #[test]
    fn range_refuses_nan_and_outside() {
        assert!(in_range("v", 0.5, 0.0, 1.0).is_ok());
        assert!(in_range("v", f64::NAN, 0.0, 1.0).is_err());
        assert!(in_range("v", 1.5, 0.0, 1.0).is_err());
    }
}
