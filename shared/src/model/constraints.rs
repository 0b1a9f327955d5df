//! Constraints of a skill: semantic Φ_s, geometric Φ_g — bounded grasp regions (task space
//! regions) for the grasp phase and a skill program (f_p, f_s) for the manipulation phase.

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use super::pose;
use crate::validate::{self as v, Validate, ValidationError};

/// Φ_s: the constraint in words and the named groups it refers to ("grasp the handle").
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SemanticConstraint {
    pub text: String,
    pub groups: Vec<String>,
}

/// One bounded grasp region (a task space region, Berenson et al. 2011): a frame on the object
/// and per-axis bounds of translation (m) and rotation (roll, pitch, yaw; rad) around it,
/// inside which a gripper frame satisfies the grasp constraint. A grasp sampled from the region
/// is `object_from_region · B(t, rpy) · region_from_grasp` with `t`, `rpy` inside the bounds —
/// Berenson's T0_w · Bw · Tw_e, so that a region about an object's axis (a cup's wall) keeps
/// the gripper's offset from the axis while it turns about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspRegion {
    /// The group of grasp keypoint frames this region bounds.
    pub group: u32,
    /// Geometric part label of the group ("handle", "rim", "top", …).
    pub part: String,
    #[serde(with = "pose")]
    pub object_from_region: Isometry3<f64>,
    /// Tw_e: the grasp frame in the region frame at zero displacement.
    #[serde(with = "pose", default = "Isometry3::identity")]
    pub region_from_grasp: Isometry3<f64>,
    /// `[lo, hi]` of x, y, z in the region frame, metres.
    pub translation_bounds_m: [[f64; 2]; 3],
    /// `[lo, hi]` of roll, pitch, yaw about the region frame's axes, radians.
    pub rotation_bounds_rad: [[f64; 2]; 3],
}

/// The language a skill program is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProgramLanguage {
    Starlark,
    Rhai,
}

/// Φ_g of a manipulation phase: a program holding f_p (parameters from object properties) and
/// f_s (waypoints of the slave keypoint in the master keypoint frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkillProgram {
    pub language: ProgramLanguage,
    pub source: String,
    /// The trajectory family the program came from ("spiral", "rotation_about_axis", …).
    pub family: String,
}

impl Validate for SemanticConstraint {
    fn validate(&self) -> Result<(), ValidationError> {
        v::text("text", &self.text, v::MAX_TEXT_BYTES)?;
        v::items("groups", self.groups.len(), 1024)?;
        for (i, g) in self.groups.iter().enumerate() {
            v::text(&format!("groups[{i}]"), g, v::MAX_NAME_BYTES)?;
        }
        Ok(())
    }
}

impl GraspRegion {
    /// The grasp at normalised coordinates `u` ∈ [0, 1]⁶ of the bounds (translation x y z,
    /// then roll pitch yaw; clamped): `object_from_region · T(t) · R(rpy) · region_from_grasp`.
    pub fn grasp_at(&self, u: [f64; 6]) -> Isometry3<f64> {
        let lerp = |b: [f64; 2], s: f64| b[0] + (b[1] - b[0]) * s.clamp(0.0, 1.0);
        let t = nalgebra::Translation3::new(
            lerp(self.translation_bounds_m[0], u[0]),
            lerp(self.translation_bounds_m[1], u[1]),
            lerp(self.translation_bounds_m[2], u[2]),
        );
        let r = nalgebra::UnitQuaternion::from_euler_angles(
            lerp(self.rotation_bounds_rad[0], u[3]),
            lerp(self.rotation_bounds_rad[1], u[4]),
            lerp(self.rotation_bounds_rad[2], u[5]),
        );
        self.object_from_region * Isometry3::from_parts(t, r) * self.region_from_grasp
    }
}

impl Validate for GraspRegion {
    fn validate(&self) -> Result<(), ValidationError> {
        v::text("part", &self.part, v::MAX_NAME_BYTES)?;
        v::pose("object_from_region", &self.object_from_region)?;
        v::pose("region_from_grasp", &self.region_from_grasp)?;
        let bounded = |field: &str, b: &[[f64; 2]; 3], max: f64| -> Result<(), ValidationError> {
            for (axis, [lo, hi]) in b.iter().enumerate() {
                let f = format!("{field}[{axis}]");
                v::in_range(&f, *lo, -max, max)?;
                v::in_range(&f, *hi, -max, max)?;
                if lo > hi {
                    return Err(ValidationError::Invalid {
                        field: f,
                        reason: format!("lo {lo} > hi {hi}"),
                    });
                }
            }
            Ok(())
        };
        bounded("translation_bounds_m", &self.translation_bounds_m, 10.0)?;
        bounded(
            "rotation_bounds_rad",
            &self.rotation_bounds_rad,
            std::f64::consts::PI,
        )
    }
}

impl Validate for SkillProgram {
    fn validate(&self) -> Result<(), ValidationError> {
        v::text("source", &self.source, v::MAX_PROGRAM_BYTES)?;
        v::text("family", &self.family, v::MAX_NAME_BYTES)
    }
}
