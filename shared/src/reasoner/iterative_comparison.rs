//! Iterative comparison (paper "Iterative comparison", eq. for I^i, Φ_s^{i+1}, Φ_g^{i+1}): the
//! skill program applied to the perceived objects gives adapted waypoints χ^i; compared with the
//! reference χ̂ on the reference objects, the reasoner revises Φ_s and Φ_g (the program), until it
//! converges or N_I iterations pass.

use serde::{Deserialize, Serialize};

use crate::model::{ObjectProperties, SemanticConstraint, SkillProgram, Waypoint};
use crate::validate::{self as v, Validate, ValidationError};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComparisonRequest {
    pub subtask_text: String,
    pub iteration: u32,
    /// Reference (retrieved) skill: its objects, constraints and demo waypoints χ̂.
    pub reference_master: ObjectProperties,
    pub reference_slave: ObjectProperties,
    pub reference_semantic: SemanticConstraint,
    pub reference_waypoints: Vec<Waypoint>,
    /// The current adaptation: the perceived objects, Φ_s^i, Φ_g^i and its waypoints χ^i.
    pub master: ObjectProperties,
    pub slave: ObjectProperties,
    pub semantic: SemanticConstraint,
    pub program: SkillProgram,
    pub waypoints: Vec<Waypoint>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_png: Option<Vec<u8>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComparisonAnswer {
    /// No revision needed: the adapted interaction matches the reference's intent.
    pub converged: bool,
    pub semantic: SemanticConstraint,
    pub program: SkillProgram,
    /// What was changed and why.
    pub note: String,
}

impl Validate for ComparisonAnswer {
    fn validate(&self) -> Result<(), ValidationError> {
        self.semantic
            .validate()
            .map_err(|e| v::prefix("semantic", e))?;
        self.program
            .validate()
            .map_err(|e| v::prefix("program", e))?;
        v::text("note", &self.note, v::MAX_TEXT_BYTES)
    }
}
