//! JSON schemas of every answer type, for `response_format: {type: "json_schema", strict}`.
//! Strict structured outputs want every object closed (`additionalProperties: false`) with all
//! of its properties required; the answer types are `deny_unknown_fields` with no optional
//! fields, so the two agree (a test checks the schemas against serialized answers).

use serde_json::{Value, json};

fn object(properties: Value) -> Value {
    let required: Vec<Value> = properties
        .as_object()
        .map(|m| m.keys().cloned().map(Value::String).collect())
        .unwrap_or_default();
    json!({
        "type": "object",
        "properties": properties,
        "required": required,
        "additionalProperties": false,
    })
}

fn array(items: Value) -> Value {
    json!({"type": "array", "items": items})
}

fn string() -> Value {
    json!({"type": "string"})
}

fn index() -> Value {
    json!({"type": "integer", "minimum": 0})
}

fn one_of_strings(values: &[&str]) -> Value {
    json!({"type": "string", "enum": values})
}

fn task_object() -> Value {
    object(json!({
        "name": string(),
        "relations": array(object(json!({
            "kind": one_of_strings(&["in", "on", "near"]),
            "other": string(),
        }))),
    }))
}

fn semantic() -> Value {
    object(json!({
        "text": string(),
        "groups": array(string()),
    }))
}

fn program() -> Value {
    object(json!({
        // Only Rhai programs run in the sandbox.
        "language": one_of_strings(&["rhai"]),
        "source": string(),
        "family": string(),
    }))
}

/// `TaskRecognition`.
pub fn task_recognition() -> Value {
    object(json!({
        "task_text": string(),
        "objects": array(task_object()),
    }))
}

/// `SubtaskRecognition`.
pub fn subtask_recognition() -> Value {
    object(json!({
        "segments": array(object(json!({
            "contact": index(),
            "text": string(),
            "phase": one_of_strings(&["grasp", "manipulation"]),
            "master": string(),
            "slave": string(),
        }))),
    }))
}

/// `GraspGrouping`.
pub fn grasp_grouping() -> Value {
    object(json!({
        "semantic": semantic(),
        "groups": array(object(json!({
            "part": string(),
            "members": array(index()),
        }))),
    }))
}

/// `ManipulationConstraint`.
pub fn manipulation_constraint() -> Value {
    object(json!({
        "semantic": semantic(),
        "program": program(),
        "high_precision": {"type": "boolean"},
    }))
}

/// `PlanAnswer`.
pub fn plan() -> Value {
    object(json!({
        "subtasks": array(string()),
        "objects": array(task_object()),
    }))
}

/// `SemanticFilter`.
pub fn semantic_filter() -> Value {
    object(json!({
        "keep": array(index()),
    }))
}

/// `ComparisonAnswer`.
pub fn comparison() -> Value {
    object(json!({
        "converged": {"type": "boolean"},
        "semantic": semantic(),
        "program": program(),
        "note": string(),
    }))
}

/// `Correction`: the action is internally tagged by `kind`.
pub fn correction() -> Value {
    let bare = |kind: &str| object(json!({"kind": one_of_strings(&[kind])}));
    object(json!({
        "action": {"anyOf": [
            bare("regrasp"),
            bare("reapproach"),
            object(json!({
                "kind": one_of_strings(&["offset"]),
                "offset_m": {
                    "type": "array",
                    "items": {"type": "number"},
                    "minItems": 3,
                    "maxItems": 3,
                },
            })),
            bare("abort"),
        ]},
        "reason": string(),
    }))
}

#[cfg(test)]
pub(crate) mod conformance {
    //! Just enough JSON Schema to check that serialized answers fit their schema.

    use serde_json::Value;

    pub fn conforms(schema: &Value, value: &Value, path: &str) -> Result<(), String> {
        if let Some(options) = schema.get("anyOf").and_then(Value::as_array) {
            return options
                .iter()
                .find(|s| conforms(s, value, path).is_ok())
                .map(|_| ())
                .ok_or_else(|| format!("{path}: matches no anyOf option"));
        }
        if let Some(allowed) = schema.get("enum").and_then(Value::as_array)
            && !allowed.contains(value)
        {
            return Err(format!("{path}: {value} not in {allowed:?}"));
        }
        let kind = schema.get("type").and_then(Value::as_str).unwrap_or("");
        match (kind, value) {
            ("object", Value::Object(map)) => {
                let properties = schema["properties"].as_object().ok_or("no properties")?;
                let required: Vec<&str> = schema["required"]
                    .as_array()
                    .ok_or("no required")?
                    .iter()
                    .filter_map(Value::as_str)
                    .collect();
                if schema["additionalProperties"] != Value::Bool(false) {
                    return Err(format!("{path}: object not closed"));
                }
                let mut keys: Vec<&str> = properties.keys().map(String::as_str).collect();
                keys.sort_unstable();
                let mut req = required.clone();
                req.sort_unstable();
                if keys != req {
                    return Err(format!("{path}: required {req:?} != properties {keys:?}"));
                }
                let mut present: Vec<&str> = map.keys().map(String::as_str).collect();
                present.sort_unstable();
                if present != keys {
                    return Err(format!("{path}: keys {present:?}, schema {keys:?}"));
                }
                for (k, v) in map {
                    conforms(&properties[k], v, &format!("{path}.{k}"))?;
                }
                Ok(())
            }
            ("array", Value::Array(items)) => {
                let n = items.len() as u64;
                let min = schema.get("minItems").and_then(Value::as_u64).unwrap_or(0);
                let max = schema
                    .get("maxItems")
                    .and_then(Value::as_u64)
                    .unwrap_or(u64::MAX);
                if n < min || n > max {
                    return Err(format!("{path}: {n} items outside [{min}, {max}]"));
                }
                for (i, v) in items.iter().enumerate() {
                    conforms(&schema["items"], v, &format!("{path}[{i}]"))?;
                }
                Ok(())
            }
            ("string", Value::String(_)) | ("boolean", Value::Bool(_)) => Ok(()),
            ("number", Value::Number(_)) => Ok(()),
            ("integer", Value::Number(n)) if n.is_u64() || n.is_i64() => {
                let min = schema.get("minimum").and_then(Value::as_i64);
                match (min, n.as_i64()) {
                    (Some(min), Some(x)) if x < min => Err(format!("{path}: {x} below {min}")),
                    _ => Ok(()),
                }
            }
            _ => Err(format!("{path}: {value} is not of type {kind:?}")),
        }
    }
}

#[cfg(test)]
mod tests {
    use fmimic_shared::model::{
        Phase, ProgramLanguage, Relation, RelationKind, SemanticConstraint, SkillProgram,
        TaskObject,
    };
    use fmimic_shared::reasoner::{
        ComparisonAnswer, Correction, CorrectionAction, GraspGroup, GraspGrouping,
        ManipulationConstraint, PlanAnswer, SemanticFilter, SubtaskLabel, SubtaskRecognition,
        TaskRecognition,
    };
    use serde::Serialize;

    use super::conformance::conforms;
    use super::*;

    fn check<T: Serialize>(schema: Value, answer: &T) {
        let value = serde_json::to_value(answer).unwrap();
        conforms(&schema, &value, "answer").unwrap();
    }

    fn semantic_value() -> SemanticConstraint {
        SemanticConstraint {
            text: "grasp the mug by its handle".into(),
            groups: vec!["handle".into()],
        }
    }

    fn program_value() -> SkillProgram {
        SkillProgram {
            language: ProgramLanguage::Rhai,
            source: "fn f_s(p) { [] }".into(),
            family: "line".into(),
        }
    }

    #[test]
    fn every_answer_type_fits_its_schema() {
        let objects = vec![TaskObject {
            name: "pie".into(),
            relations: vec![Relation {
                kind: RelationKind::In,
                other: "plate".into(),
            }],
        }];
        check(
            task_recognition(),
            &TaskRecognition {
                task_text: "make a pie".into(),
                objects: objects.clone(),
            },
        );
        check(
            subtask_recognition(),
            &SubtaskRecognition {
                segments: vec![SubtaskLabel {
                    contact: 0,
                    text: "grasp the brush".into(),
                    phase: Phase::Grasp,
                    master: "brush".into(),
                    slave: "hand".into(),
                }],
            },
        );
        check(
            grasp_grouping(),
            &GraspGrouping {
                semantic: semantic_value(),
                groups: vec![GraspGroup {
                    part: "handle".into(),
                    members: vec![0, 1],
                }],
            },
        );
        check(
            manipulation_constraint(),
            &ManipulationConstraint {
                semantic: semantic_value(),
                program: program_value(),
                high_precision: true,
            },
        );
        check(
            plan(),
            &PlanAnswer {
                subtasks: vec!["grasp the pie".into()],
                objects,
            },
        );
        check(semantic_filter(), &SemanticFilter { keep: vec![2, 0] });
        check(
            comparison(),
            &ComparisonAnswer {
                converged: false,
                semantic: semantic_value(),
                program: program_value(),
                note: "smaller radius".into(),
            },
        );
        for action in [
            CorrectionAction::Regrasp,
            CorrectionAction::Reapproach,
            CorrectionAction::Offset {
                offset_m: [0.01, 0.0, -0.002],
            },
            CorrectionAction::Abort,
        ] {
            check(
                correction(),
                &Correction {
                    action,
                    reason: "slipped".into(),
                },
            );
        }
    }

    #[test]
    fn the_checker_refuses_what_strict_mode_would() {
        let s = semantic_filter();
        assert!(conforms(&s, &json!({"keep": [1]}), "a").is_ok());
        assert!(conforms(&s, &json!({"keep": ["1"]}), "a").is_err());
        assert!(conforms(&s, &json!({"keep": [-1]}), "a").is_err());
        assert!(conforms(&s, &json!({}), "a").is_err());
        assert!(conforms(&s, &json!({"keep": [], "extra": 1}), "a").is_err());
        let c = correction();
        let offset = |v: Value| json!({"action": {"kind": "offset", "offset_m": v}, "reason": ""});
        assert!(conforms(&c, &offset(json!([0, 0, 0])), "a").is_ok());
        assert!(conforms(&c, &offset(json!([0, 0])), "a").is_err());
        assert!(conforms(&c, &json!({"action": {"kind": "jump"}, "reason": ""}), "a").is_err());
    }
}
