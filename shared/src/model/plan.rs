//! High-level plan knowledge of the bank: task T_t with its objects T_o → subtasks T_τ.

use serde::{Deserialize, Serialize};

use super::ContentHash;
use crate::validate::{self as v, Validate, ValidationError};

/// A spatial relation between two task objects ("pie: (in plate)").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RelationKind {
    In,
    On,
    Near,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Relation {
    pub kind: RelationKind,
    pub other: String,
}

/// One of T_o: an object of the task and its relations to the others.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskObject {
    pub name: String,
    pub relations: Vec<Relation>,
}

/// A plan: the instruction, its objects, and the ordered subtask texts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    pub schema_version: u32,
    pub plan_id: String,
    pub task_text: String,
    pub objects: Vec<TaskObject>,
    pub subtasks: Vec<String>,
    /// BLAKE3 of (task_text, objects, subtasks).
    pub content_hash: ContentHash,
}

impl Plan {
    pub fn new(
        plan_id: String,
        task_text: String,
        objects: Vec<TaskObject>,
        subtasks: Vec<String>,
    ) -> Self {
        let content_hash = ContentHash::of(&(&task_text, &objects, &subtasks));
        Self {
            schema_version: v::SCHEMA_VERSION,
            plan_id,
            task_text,
            objects,
            subtasks,
            content_hash,
        }
    }
}

impl Validate for Plan {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("Plan", self.schema_version)?;
        v::name("plan_id", &self.plan_id)?;
        v::text("task_text", &self.task_text, v::MAX_TEXT_BYTES)?;
        v::items("objects", self.objects.len(), 1024)?;
        for (i, o) in self.objects.iter().enumerate() {
            v::name(&format!("objects[{i}].name"), &o.name)?;
            v::items(&format!("objects[{i}].relations"), o.relations.len(), 1024)?;
            for (j, r) in o.relations.iter().enumerate() {
                v::name(&format!("objects[{i}].relations[{j}].other"), &r.other)?;
            }
        }
        v::items("subtasks", self.subtasks.len(), 1024)?;
        for (i, s) in self.subtasks.iter().enumerate() {
            v::text(&format!("subtasks[{i}]"), s, v::MAX_TEXT_BYTES)?;
        }
        let expected = ContentHash::of(&(&self.task_text, &self.objects, &self.subtasks));
        if self.content_hash != expected {
            return Err(ValidationError::Invalid {
                field: "content_hash".into(),
                reason: format!("does not match the content (expected {expected})"),
            });
        }
        Ok(())
    }
}
