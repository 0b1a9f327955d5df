//! Manipulation constraints (paper "Learning with hierarchical constraint representations",
//! (II)): the reasoner writes Φ_s and the skill program (Φ_g); the program is run in the
//! sandbox on every demo's own objects and must reproduce that demo's waypoints — mean path
//! distance within `reproduction_tolerance_m` — else it is rejected and the reasoner is asked
//! again with the reason, up to `max_attempts`. A skill whose programs were all rejected keeps
//! the last reason instead of a program.

use nalgebra::Point3;

use fmimic_shared::model::KeypointFrame;
use fmimic_shared::model::{ObjectProperties, SemanticConstraint, SkillProgram, Waypoint};
use fmimic_shared::program::{ProgramInputs, ProgramLimits, run_program};
use fmimic_shared::reasoner::{ManipulationConstraintRequest, Reasoner, ReasonerError};
use fmimic_shared::validate::Validate;

use crate::reasoner::offline::trajectory_families::path_distance;

use super::keypoint_waypoint_extraction::ManipulationInteraction;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProgramCheckParams {
    /// Mean path distance a program may keep from each demo's waypoints (m). Issue target 5 mm.
    pub reproduction_tolerance_m: f64,
    pub max_attempts: usize,
}

impl Default for ProgramCheckParams {
    fn default() -> Self {
        Self {
            reproduction_tolerance_m: 0.005,
            max_attempts: 3,
        }
    }
}

/// One demo of a manipulation: its interaction and its objects.
#[derive(Debug, Clone)]
pub struct ManipulationDemo {
    pub interaction: ManipulationInteraction,
    pub master: ObjectProperties,
    pub slave: ObjectProperties,
}

/// What the learner keeps of the manipulation constraints.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedConstraints {
    pub semantic: SemanticConstraint,
    pub program: Option<SkillProgram>,
    pub high_precision: bool,
    pub reproduction_error_m: Option<f64>,
    pub program_error: Option<String>,
    pub attempts: usize,
}

fn positions(w: &[Waypoint]) -> Vec<Point3<f64>> {
    w.iter()
        .map(|w| Point3::from(w.master_keypoint_from_slave_keypoint.translation.vector))
        .collect()
}

/// Runs `program` on every demo's objects; the mean reproduction error, or why it failed.
pub fn reproduction_error(
    program: &SkillProgram,
    demos: &[ManipulationDemo],
) -> Result<f64, String> {
    let limits = ProgramLimits::default();
    let mut total = 0.0;
    for (i, d) in demos.iter().enumerate() {
        let inputs = ProgramInputs {
            master: d.master.clone(),
            slave: d.slave.clone(),
            master_keypoint: d.interaction.master_keypoint,
            slave_keypoint: d.interaction.slave_keypoint,
            params: Default::default(),
        };
        let out = run_program(program, &inputs, &limits)
            .map_err(|e| format!("program error on demo {}: {e}", i + 1))?;
        total += path_distance(&positions(&out), &positions(&d.interaction.waypoints));
    }
    Ok(total / demos.len().max(1) as f64)
}

pub fn learn_manipulation_constraints(
    subtask_text: &str,
    demos: &[ManipulationDemo],
    reasoner: &dyn Reasoner,
    params: &ProgramCheckParams,
) -> Result<LearnedConstraints, ReasonerError> {
    let first = &demos[0];
    let keypoint = |object: &ObjectProperties, pose| KeypointFrame {
        index: 0,
        object: object.name.clone(),
        object_from_keypoint: pose,
    };
    let mut request = ManipulationConstraintRequest {
        subtask_text: subtask_text.to_owned(),
        master: first.master.clone(),
        slave: first.slave.clone(),
        master_keypoint: keypoint(&first.master, first.interaction.master_keypoint),
        slave_keypoint: keypoint(&first.slave, first.interaction.slave_keypoint),
        demos: demos
            .iter()
            .map(|d| d.interaction.waypoints.clone())
            .collect(),
        demo_objects: demos
            .iter()
            .map(|d| (d.master.clone(), d.slave.clone()))
            .collect(),
        image_png: None,
        feedback: None,
    };
    let mut reasons: Vec<String> = Vec::new();
    let mut last_semantic = SemanticConstraint::default();
    let mut high_precision = false;
    for attempt in 1..=params.max_attempts.max(1) {
        let answer = match reasoner.manipulation_constraint(&request) {
            Ok(a) => a,
            Err(ReasonerError::NoAnswer { reason, .. }) => {
                reasons.push(reason);
                return Ok(LearnedConstraints {
                    semantic: last_semantic,
                    program: None,
                    high_precision,
                    reproduction_error_m: None,
                    program_error: Some(reasons.join("; ")),
                    attempts: attempt,
                });
            }
            Err(e) => return Err(e),
        };
        if let Err(e) = answer.validate() {
            reasons.push(format!("attempt {attempt}: invalid answer: {e}"));
        } else {
            last_semantic = answer.semantic.clone();
            high_precision = answer.high_precision;
            let family = answer.program.family.clone();
            match reproduction_error(&answer.program, demos) {
                Ok(error) if error <= params.reproduction_tolerance_m => {
                    return Ok(LearnedConstraints {
                        semantic: answer.semantic,
                        program: Some(answer.program),
                        high_precision: answer.high_precision,
                        reproduction_error_m: Some(error),
                        program_error: None,
                        attempts: attempt,
                    });
                }
                Ok(error) => reasons.push(format!(
                    "family {family}: reproduction error {:.1} mm exceeds {:.1} mm",
                    error * 1e3,
                    params.reproduction_tolerance_m * 1e3
                )),
                Err(e) => reasons.push(format!("family {family}: {e}")),
            }
        }
        request.feedback = Some(reasons.join("; "));
    }
    Ok(LearnedConstraints {
        semantic: last_semantic,
        program: None,
        high_precision,
        reproduction_error_m: None,
        program_error: Some(reasons.join("; ")),
        attempts: params.max_attempts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use fmimic_shared::model::ProgramLanguage;
    use fmimic_shared::reasoner::*;
    use nalgebra::Isometry3;
    use std::sync::Mutex;

    /// A reasoner that answers manipulation constraints from a list of programs, in turn.
    struct Scripted(Mutex<Vec<&'static str>>, Mutex<Vec<Option<String>>>);

    fn no(call: &'static str) -> ReasonerError {
        ReasonerError::NoAnswer {
            call,
            reason: "scripted".into(),
        }
    }

    impl Reasoner for Scripted {
        fn name(&self) -> String {
            "scripted".into()
        }
        fn recognize_task(
            &self,
            _: &TaskRecognitionRequest,
        ) -> Result<TaskRecognition, ReasonerError> {
            Err(no("task"))
        }
        fn recognize_subtasks(
            &self,
            _: &SubtaskRecognitionRequest,
        ) -> Result<SubtaskRecognition, ReasonerError> {
            Err(no("subtasks"))
        }
        fn group_grasps(&self, _: &GraspGroupingRequest) -> Result<GraspGrouping, ReasonerError> {
            Err(no("grasps"))
        }
        fn manipulation_constraint(
            &self,
            r: &ManipulationConstraintRequest,
        ) -> Result<ManipulationConstraint, ReasonerError> {
            self.1.lock().unwrap().push(r.feedback.clone());
            let source = self.0.lock().unwrap().remove(0);
            Ok(ManipulationConstraint {
                semantic: SemanticConstraint {
                    text: "place".into(),
                    groups: vec![],
                },
                program: SkillProgram {
                    language: ProgramLanguage::Rhai,
                    source: source.into(),
                    family: "test".into(),
                },
                high_precision: false,
            })
        }
        fn plan(&self, _: &PlanningRequest) -> Result<PlanAnswer, ReasonerError> {
            Err(no("plan"))
        }
        fn filter_semantic(
            &self,
            _: &SemanticFilterRequest,
        ) -> Result<SemanticFilter, ReasonerError> {
            Err(no("filter"))
        }
        fn compare(&self, _: &ComparisonRequest) -> Result<ComparisonAnswer, ReasonerError> {
            Err(no("compare"))
        }
        fn correct(&self, _: &CorrectionRequest) -> Result<Correction, ReasonerError> {
            Err(no("correct"))
        }
    }

    fn props(name: &str) -> ObjectProperties {
        ObjectProperties {
            name: name.into(),
            category: name.into(),
            bbox_size_m: [0.1, 0.1, 0.05],
            object_from_bbox: Isometry3::identity(),
            mesh: None,
        }
    }

    fn demo() -> ManipulationDemo {
        let waypoints = (0..10)
            .map(|i| Waypoint {
                t_s: i as f64 * 0.1,
                master_keypoint_from_slave_keypoint: Isometry3::translation(
                    0.0,
                    0.0,
                    -0.05 + 0.005 * i as f64,
                ),
            })
            .collect();
        ManipulationDemo {
            interaction: super::super::ManipulationInteraction {
                master_keypoint: Isometry3::identity(),
                slave_keypoint: Isometry3::identity(),
                waypoints,
            },
            master: props("plate"),
            slave: props("fruit"),
        }
    }

    const GOOD: &str = "let out = []; for i in 0..10 { out.push(waypoint(0.1 * i, pose(0.0, 0.0, -0.05 + 0.005 * i))); } out";
    const OFFSET: &str = "let out = []; for i in 0..10 { out.push(waypoint(0.1 * i, pose(0.03, 0.0, -0.05 + 0.005 * i))); } out";
    const HOSTILE: &str = "let x = 1; loop { x += 1; }";

    #[test]
    fn programs_that_miss_the_demo_or_never_end_are_rejected_with_the_reason() {
        let reasoner = Scripted(Mutex::new(vec![OFFSET, HOSTILE, GOOD]), Mutex::new(vec![]));
        let learned = learn_manipulation_constraints(
            "place",
            &[demo()],
            &reasoner,
            &ProgramCheckParams::default(),
        )
        .unwrap();
        assert_eq!(learned.attempts, 3);
        assert!(learned.program.is_some());
        assert!(learned.reproduction_error_m.unwrap() < 1e-9);
        let feedback = reasoner.1.lock().unwrap().clone();
        assert!(
            feedback[1]
                .as_deref()
                .unwrap()
                .contains("reproduction error 30.0 mm"),
            "{feedback:?}"
        );
        assert!(
            feedback[2].as_deref().unwrap().contains("program error"),
            "{feedback:?}"
        );

        let reasoner = Scripted(Mutex::new(vec![OFFSET, OFFSET, OFFSET]), Mutex::new(vec![]));
        let learned = learn_manipulation_constraints(
            "place",
            &[demo()],
            &reasoner,
            &ProgramCheckParams::default(),
        )
        .unwrap();
        assert!(learned.program.is_none());
        assert!(learned.program_error.unwrap().contains("exceeds 5.0 mm"));
    }
}
