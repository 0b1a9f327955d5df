//! Grasp grouping (paper "Learning with hierarchical constraint representations", (I) grasping
//! constraints): the grasp keypoint frames ℱ on an object, each with its index note T_n, are
//! categorised into groups with a semantic constraint Φ_s ("grasp the handle"). The bounded
//! regions (Φ_g) are then the ranges of the frames within each group — the learner computes
//! those; the reasoner only answers the multiple-choice question.

use serde::{Deserialize, Serialize};

use crate::model::{KeypointFrame, ObjectProperties, SemanticConstraint};
use crate::validate::{self as v, Validate, ValidationError};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspGroupingRequest {
    pub subtask_text: String,
    pub object: ObjectProperties,
    /// Gripper poses at hand–object contact in the object frame; `index` is T_n.
    pub grasps: Vec<KeypointFrame>,
    /// I_V: the frames drawn on the object, for backends that look.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_png: Option<Vec<u8>>,
}

/// A group of grasp frames: a part of the object (`handle`, `rim`, `top`, …) and its members
/// (indices T_n of the request's grasps).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspGroup {
    pub part: String,
    pub members: Vec<u32>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspGrouping {
    pub semantic: SemanticConstraint,
    pub groups: Vec<GraspGroup>,
}

impl GraspGrouping {
    /// Every grasp in exactly one group, every group non-empty.
    pub fn check(&self, request: &GraspGroupingRequest) -> Result<(), ValidationError> {
        self.validate()?;
        let mut seen = vec![0usize; request.grasps.len()];
        for (g, group) in self.groups.iter().enumerate() {
            if group.members.is_empty() {
                return Err(ValidationError::Invalid {
                    field: format!("groups[{g}].members"),
                    reason: "empty group".into(),
                });
            }
            for &m in &group.members {
                let Some(k) = request.grasps.iter().position(|f| f.index == m) else {
                    return Err(ValidationError::Invalid {
                        field: format!("groups[{g}].members"),
                        reason: format!("no grasp T{m}"),
                    });
                };
                seen[k] += 1;
            }
        }
        if let Some(k) = seen.iter().position(|&n| n != 1) {
            return Err(ValidationError::Invalid {
                field: "groups".into(),
                reason: format!(
                    "grasp T{} is in {} groups (must be in exactly one)",
                    request.grasps[k].index, seen[k]
                ),
            });
        }
        Ok(())
    }
}

impl Validate for GraspGrouping {
    fn validate(&self) -> Result<(), ValidationError> {
        self.semantic
            .validate()
            .map_err(|e| v::prefix("semantic", e))?;
        v::items("groups", self.groups.len(), 1024)?;
        for (i, g) in self.groups.iter().enumerate() {
            v::text(&format!("groups[{i}].part"), &g.part, v::MAX_NAME_BYTES)?;
            v::items(
                &format!("groups[{i}].members"),
                g.members.len(),
                v::MAX_ITEMS,
            )?;
        }
        Ok(())
    }
}
