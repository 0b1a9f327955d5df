//! High-level planning (paper "High-level planning"): the bank's plan for the most similar
//! instruction is the in-context example; with the scene observation the reasoner answers the
//! steps T_τi and the task objects T_o.

use nalgebra::Point3;

use fmimic_shared::model::{Plan, TaskObject};
use fmimic_shared::reasoner::{Detection, PlanningRequest, Reasoner};
use fmimic_shared::text::TextEmbedder;

use super::ExecutorError;
use super::retrieval::text_scores;
use crate::adapter::SceneObject;

#[derive(Debug, Clone, PartialEq)]
pub struct HighLevelPlan {
    pub subtasks: Vec<String>,
    pub objects: Vec<TaskObject>,
    /// The plan used as the in-context example, if the source had a similar one.
    pub example_plan_id: Option<String>,
}

/// A detection per perceived object: its bounding box in the world frame when its properties
/// are known, else the point at its origin.
pub fn detections(scene: &[SceneObject]) -> Vec<Detection> {
    scene
        .iter()
        .map(|o| {
            let (min, max) = match &o.properties {
                Some(p) => {
                    let h = p.bbox_size_m.map(|x| x / 2.0);
                    let mut min = [f64::INFINITY; 3];
                    let mut max = [f64::NEG_INFINITY; 3];
                    for corner in 0..8 {
                        let c = Point3::new(
                            if corner & 1 == 0 { -h[0] } else { h[0] },
                            if corner & 2 == 0 { -h[1] } else { h[1] },
                            if corner & 4 == 0 { -h[2] } else { h[2] },
                        );
                        let w = o.world_from_object * p.object_from_bbox * c;
                        for i in 0..3 {
                            min[i] = min[i].min(w[i]);
                            max[i] = max[i].max(w[i]);
                        }
                    }
                    (min, max)
                }
                None => {
                    let t = o.world_from_object.translation.vector;
                    ([t.x, t.y, t.z], [t.x, t.y, t.z])
                }
            };
            Detection {
                label: o.name.clone(),
                min,
                max,
                points: 0,
            }
        })
        .collect()
}

/// The plan of `instruction` in `scene`, with the most similar of `plans` as the example.
pub fn high_level_plan(
    instruction: &str,
    scene: &[SceneObject],
    plans: &[Plan],
    embedder: Option<&dyn TextEmbedder>,
    reasoner: &dyn Reasoner,
) -> Result<HighLevelPlan, ExecutorError> {
    if instruction.trim().is_empty() {
        return Err(ExecutorError::EmptyInstruction);
    }
    let docs: Vec<&str> = plans.iter().map(|p| p.task_text.as_str()).collect();
    let example = if docs.is_empty() {
        None
    } else {
        let scores = text_scores(instruction, &docs, embedder).map_err(|source| {
            ExecutorError::TextSimilarity {
                subtask: instruction.to_owned(),
                source,
            }
        })?;
        (0..plans.len())
            .filter(|&i| scores[i] > 0.0)
            .max_by(|&a, &b| scores[a].total_cmp(&scores[b]).then(b.cmp(&a)))
            .map(|i| plans[i].clone())
    };
    let request = PlanningRequest {
        instruction: instruction.to_owned(),
        scene: detections(scene),
        example: example.clone(),
    };
    let answer = reasoner
        .plan(&request)
        .map_err(|source| ExecutorError::Planning { source })?;
    answer
        .check(&request)
        .map_err(|e| ExecutorError::InvalidPlan {
            reason: e.to_string(),
        })?;
    Ok(HighLevelPlan {
        subtasks: answer.subtasks,
        objects: answer.objects,
        example_plan_id: example.map(|p| p.plan_id),
    })
}
