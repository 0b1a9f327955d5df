//! Semantic constraint filtering (paper "Skill knowledge retrieval", step II): of the N_t skills
//! the text retrieval found, keep the N_Φ whose semantic constraints Φ_s fit the subtask.

use serde::{Deserialize, Serialize};

use crate::model::SemanticConstraint;
use crate::validate::ValidationError;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkillCandidate {
    pub skill_id: String,
    pub version: u32,
    pub subtask_text: String,
    pub semantic: SemanticConstraint,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SemanticFilterRequest {
    pub subtask_text: String,
    pub candidates: Vec<SkillCandidate>,
    /// N_Φ.
    pub keep: usize,
}

/// Indices into the request's candidates, most relevant first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SemanticFilter {
    pub keep: Vec<usize>,
}

impl SemanticFilter {
    pub fn check(&self, request: &SemanticFilterRequest) -> Result<(), ValidationError> {
        if self.keep.len() > request.keep.max(1) {
            return Err(ValidationError::Invalid {
                field: "keep".into(),
                reason: format!("{} kept, at most {}", self.keep.len(), request.keep),
            });
        }
        let mut seen = std::collections::BTreeSet::new();
        for &k in &self.keep {
            if k >= request.candidates.len() || !seen.insert(k) {
                return Err(ValidationError::Invalid {
                    field: "keep".into(),
                    reason: format!("candidate {k} is out of range or repeated"),
                });
            }
        }
        Ok(())
    }
}
