//! Manipulation constraints (paper "Learning with hierarchical constraint representations",
//! (II)): from the subtask text, the keypoint frames ℱ, the demos' waypoints χ and the object
//! properties P_o, the reasoner names the semantic constraint Φ_s and writes the geometric
//! constraint Φ_g as a skill program (f_p estimates parameters from P_o, f_s generates slave
//! waypoints in the master keypoint frame). The learner runs the program on the demo's own
//! objects and sends it back with `feedback` when it does not reproduce the demo.

use serde::{Deserialize, Serialize};

use crate::model::{KeypointFrame, ObjectProperties, SemanticConstraint, SkillProgram, Waypoint};
use crate::validate::{self as v, Validate, ValidationError};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManipulationConstraintRequest {
    pub subtask_text: String,
    pub master: ObjectProperties,
    pub slave: ObjectProperties,
    /// ℱ_m and ℱ_s in their objects' frames (uniform across the demos, from the first one).
    pub master_keypoint: KeypointFrame,
    pub slave_keypoint: KeypointFrame,
    /// χ of every demo: the slave keypoint in the master keypoint frame, SQUISH-E compressed.
    pub demos: Vec<Vec<Waypoint>>,
    /// Master / slave properties of each demo (the first is `master` / `slave`), so that a
    /// program can be checked to scale with them.
    #[serde(default)]
    pub demo_objects: Vec<(ObjectProperties, ObjectProperties)>,
    /// I_V: the waypoint paths drawn on the master object.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_png: Option<Vec<u8>>,
    /// Why the previous answer was rejected (its reproduction error, a program error).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feedback: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManipulationConstraint {
    pub semantic: SemanticConstraint,
    pub program: SkillProgram,
    /// Whether the motion needs contact refinement before the constrained part (insertion).
    pub high_precision: bool,
}

impl Validate for ManipulationConstraint {
    fn validate(&self) -> Result<(), ValidationError> {
        self.semantic
            .validate()
            .map_err(|e| v::prefix("semantic", e))?;
        self.program.validate().map_err(|e| v::prefix("program", e))
    }
}
