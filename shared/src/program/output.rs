//! The program's value → waypoints χ, checked: an array of `waypoint(t_s, pose)` or
//! `[t_s, pose]`, times finite and non-decreasing, poses finite, within reach, unit rotation.

use rhai::{Array, Dynamic};

use super::ProgramError;
use super::api::{Pose, ScriptWaypoint, number};
use crate::model::Waypoint;
use crate::model::pose::pose_is_finite;

/// Farthest a slave keypoint may be from the master keypoint, metres.
pub const MAX_TRANSLATION_M: f64 = 10.0;
/// Largest deviation of a rotation quaternion's norm from 1.
pub const UNIT_TOLERANCE: f64 = 1e-6;

pub(crate) fn waypoints(
    value: Dynamic,
    max_waypoints: usize,
) -> Result<Vec<Waypoint>, ProgramError> {
    let type_name = value.type_name().to_owned();
    let Some(items) = value.try_cast::<Array>() else {
        return Err(ProgramError::NotWaypoints {
            found: friendly(&type_name),
        });
    };
    if items.is_empty() {
        return Err(ProgramError::EmptyOutput);
    }
    if items.len() > max_waypoints {
        return Err(ProgramError::TooManyWaypoints {
            count: items.len(),
            limit: max_waypoints,
        });
    }
    let mut out: Vec<Waypoint> = Vec::with_capacity(items.len());
    for (index, item) in items.into_iter().enumerate() {
        let bad = |reason: String| ProgramError::Output { index, reason };
        let (t_s, pose) = one(item).map_err(bad)?;
        if !t_s.is_finite() {
            return Err(bad(format!("time {t_s} is not finite")));
        }
        if let Some(previous) = out.last()
            && t_s < previous.t_s
        {
            return Err(bad(format!(
                "time {t_s} s is before the previous waypoint's {} s (times must not decrease)",
                previous.t_s
            )));
        }
        let pose = pose.0;
        if !pose_is_finite(&pose) {
            return Err(bad("the pose is not finite (NaN or infinite)".into()));
        }
        let distance = pose.translation.vector.norm();
        if distance > MAX_TRANSLATION_M {
            return Err(bad(format!(
                "translation {distance} m is beyond {MAX_TRANSLATION_M} m"
            )));
        }
        let norm = pose.rotation.quaternion().norm();
        if (norm - 1.0).abs() > UNIT_TOLERANCE {
            return Err(bad(format!("rotation quaternion norm {norm} is not 1")));
        }
        out.push(Waypoint {
            t_s,
            master_keypoint_from_slave_keypoint: pose,
        });
    }
    Ok(out)
}

fn one(item: Dynamic) -> Result<(f64, Pose), String> {
    if item.is::<ScriptWaypoint>() {
        let w = item.cast::<ScriptWaypoint>();
        return Ok((w.t_s, w.pose));
    }
    let type_name = item.type_name().to_owned();
    let Some(pair) = item.try_cast::<Array>() else {
        return Err(format!(
            "expected waypoint(t_s, pose) or [t_s, pose], found {}",
            friendly(&type_name)
        ));
    };
    match pair.as_slice() {
        [t, p] => {
            let t_s = number(t).ok_or_else(|| {
                format!(
                    "[t_s, pose]: t_s must be a number, found {}",
                    friendly(t.type_name())
                )
            })?;
            let pose = p.clone().try_cast::<Pose>().ok_or_else(|| {
                format!(
                    "[t_s, pose]: pose must be a Pose, found {}",
                    friendly(p.type_name())
                )
            })?;
            Ok((t_s, pose))
        }
        other => Err(format!(
            "expected [t_s, pose], found an array of {} items",
            other.len()
        )),
    }
}

/// Rhai's type names for our types are Rust paths; say the script's name instead.
fn friendly(type_name: &str) -> String {
    if type_name.ends_with("ScriptWaypoint") {
        "Waypoint".into()
    } else if type_name.ends_with("Pose") {
        "Pose".into()
    } else if type_name == "()" {
        "nothing (does the program end with its array, without a `;`?)".into()
    } else {
        type_name.to_owned()
    }
}
