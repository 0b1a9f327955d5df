//! Offline high-level planning: the retrieved plan's steps (the in-context example) with its
//! object names mapped onto the scene's, else one step per the instruction.
//!
//! Mapping: an example object is mapped to the scene object of the same name, else to the
//! scene object whose name shares a word with it (`small_block` → `block`); steps are rewritten
//! word for word with the mapped names. Without an example the instruction itself is the one
//! step, with the scene objects it names as T_o.

use fmimic_shared::model::TaskObject;
use fmimic_shared::reasoner::{PlanAnswer, PlanningRequest, ReasonerError};

use super::subtask_recognition::mentions;

fn words(name: &str) -> Vec<String> {
    name.to_lowercase()
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_owned)
        .collect()
}

pub(super) fn plan(request: &PlanningRequest) -> Result<PlanAnswer, ReasonerError> {
    let scene: Vec<&str> = request.scene.iter().map(|d| d.label.as_str()).collect();
    let Some(example) = &request.example else {
        if request.instruction.trim().is_empty() {
            return Err(ReasonerError::MissingInput {
                call: "planning",
                what: "an instruction",
            });
        }
        let objects = scene
            .iter()
            .filter(|n| mentions(&request.instruction, n))
            .map(|n| TaskObject {
                name: (*n).to_owned(),
                relations: vec![],
            })
            .collect();
        return Ok(PlanAnswer {
            subtasks: vec![request.instruction.clone()],
            objects,
        });
    };
    let map_name = |name: &str| -> Option<String> {
        if scene.contains(&name) {
            return Some(name.to_owned());
        }
        let w = words(name);
        scene
            .iter()
            .find(|s| words(s).iter().any(|x| w.contains(x)))
            .map(|s| (*s).to_owned())
    };
    let mut objects = Vec::new();
    let mut renames = Vec::new();
    for o in &example.objects {
        let Some(mapped) = map_name(&o.name) else {
            return Err(ReasonerError::NoAnswer {
                call: "planning",
                reason: format!(
                    "the example plan's {} has no counterpart in the scene ({})",
                    o.name,
                    scene.join(", ")
                ),
            });
        };
        if mapped != o.name {
            renames.push((o.name.replace('_', " "), mapped.replace('_', " ")));
        }
        objects.push(TaskObject {
            name: mapped,
            relations: o
                .relations
                .iter()
                .filter_map(|r| {
                    map_name(&r.other).map(|other| fmimic_shared::model::Relation {
                        kind: r.kind,
                        other,
                    })
                })
                .collect(),
        });
    }
    let subtasks = example
        .subtasks
        .iter()
        .map(|s| {
            renames
                .iter()
                .fold(s.clone(), |acc, (from, to)| acc.replace(from.as_str(), to))
        })
        .collect();
    Ok(PlanAnswer { subtasks, objects })
}

#[cfg(test)]
mod tests {
    use super::*;
    use fmimic_shared::model::Plan;
    use fmimic_shared::reasoner::Detection;

    fn det(label: &str) -> Detection {
        Detection {
            label: label.into(),
            min: [0.0; 3],
            max: [0.1; 3],
            points: 10,
        }
    }

    #[test]
    fn the_example_plan_is_reused_with_the_scenes_names() {
        let example = Plan::new(
            "put-fruit".into(),
            "put the fruit on the plate".into(),
            vec![
                TaskObject {
                    name: "fruit".into(),
                    relations: vec![],
                },
                TaskObject {
                    name: "plate".into(),
                    relations: vec![],
                },
            ],
            vec![
                "grasp the fruit".into(),
                "put the fruit on the plate".into(),
            ],
        );
        let request = PlanningRequest {
            instruction: "put the fruit on the plate".into(),
            scene: vec![det("big_plate"), det("fruit")],
            example: Some(example),
        };
        let answer = plan(&request).unwrap();
        assert_eq!(
            answer.subtasks,
            ["grasp the fruit", "put the fruit on the big plate"]
        );
        assert_eq!(answer.objects[1].name, "big_plate");
        assert!(answer.check(&request).is_ok());
    }

    #[test]
    fn without_an_example_the_instruction_is_the_step() {
        let request = PlanningRequest {
            instruction: "open the drawer".into(),
            scene: vec![det("drawer"), det("cup")],
            example: None,
        };
        let answer = plan(&request).unwrap();
        assert_eq!(answer.subtasks, ["open the drawer"]);
        assert_eq!(answer.objects.len(), 1);
    }
}
