//! High-level planning (paper "High-level planning"): the instruction and the scene's objects,
//! with the bank's plan for the most similar task as the in-context example, give the steps T_τi
//! and the task objects T_o.

use serde::{Deserialize, Serialize};

use super::Detection;
use crate::model::{Plan, TaskObject};
use crate::validate::{self as v, Validate, ValidationError};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanningRequest {
    pub instruction: String,
    /// What the robot perceives, bounds in the world frame (z up).
    pub scene: Vec<Detection>,
    /// The retrieved plan (in-context example), if the bank has one.
    pub example: Option<Plan>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanAnswer {
    pub subtasks: Vec<String>,
    pub objects: Vec<TaskObject>,
}

impl PlanAnswer {
    /// Objects must be in the scene.
    pub fn check(&self, request: &PlanningRequest) -> Result<(), ValidationError> {
        self.validate()?;
        if let Some(o) = self
            .objects
            .iter()
            .find(|o| !request.scene.iter().any(|d| d.label == o.name))
        {
            return Err(ValidationError::Invalid {
                field: "objects".into(),
                reason: format!("{} is not in the scene", o.name),
            });
        }
        Ok(())
    }
}

impl Validate for PlanAnswer {
    fn validate(&self) -> Result<(), ValidationError> {
        v::items("subtasks", self.subtasks.len(), 1024)?;
        if self.subtasks.is_empty() {
            return Err(ValidationError::Invalid {
                field: "subtasks".into(),
                reason: "a plan needs at least one step".into(),
            });
        }
        for (i, s) in self.subtasks.iter().enumerate() {
            v::text(&format!("subtasks[{i}]"), s, v::MAX_TEXT_BYTES)?;
        }
        v::items("objects", self.objects.len(), 1024)?;
        for (i, o) in self.objects.iter().enumerate() {
            v::name(&format!("objects[{i}].name"), &o.name)?;
        }
        Ok(())
    }
}
