//! Manipulation constraints (paper "Learning with hierarchical constraint representations",
//! (II)): the reasoner writes Φ_s and the skill program (Φ_g); the program is run in the
//! sandbox on every demo's own objects and must reproduce that demo's waypoints — mean path
//! distance within `reproduction_tolerance_m` — else it is rejected and the reasoner is asked
//! again with the reason, up to `max_attempts`. A skill whose programs were all rejected keeps
//! the last reason instead of a program.
//!
//! Several demos (paper: Φ_s, Φ_g from the interactions of all demos, uniform ℱ from the
//! first): the program is fitted to the constrained part of each demo's motion
//! ([`super::constrained_motion`]), with a free placement offset where the demos put the
//! slave in different spots, and it must reproduce *each* demo within the tolerance, run on
//! that demo's own objects and keypoint frames (and its own offset). A held object carried
//! to a different spot in every demo (a lid off its pan) is checked on its lift and put-down
//! with its own spot (the carry family). When no program does, a consensus over the demos
//! (samples: each demo left out, then each demo alone) keeps the largest majority one program
//! reproduces and names the others as outliers.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point3};

use fmimic_shared::model::KeypointFrame;
use fmimic_shared::model::{ObjectProperties, SemanticConstraint, SkillProgram, Waypoint};
use fmimic_shared::program::{ProgramInputs, ProgramLimits, run_program};
use fmimic_shared::reasoner::{
    ManipulationConstraint, ManipulationConstraintRequest, Reasoner, ReasonerError,
};
use fmimic_shared::validate::Validate;

use crate::reasoner::offline::trajectory_families::{
    carry, free_offset, free_parameter, path_distance,
};

use super::constrained_motion::{constrained_part, held_program, object_frame_motion};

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
    /// Each demo's reproduction error (m), outliers included.
    pub reproduction_errors_m: Vec<f64>,
    /// Demos (0-based) the accepted program does not reproduce: left out by the consensus.
    pub outlier_demos: Vec<usize>,
}

/// Coordinate search for a program's free parameters ([`free_parameter`]): passes over the
/// parameters, and grid steps across each one's range.
const FREE_SEARCH_PASSES: usize = 2;
const FREE_SEARCH_STEPS: u32 = 12;

fn positions(w: &[Waypoint]) -> Vec<Point3<f64>> {
    w.iter()
        .map(|w| Point3::from(w.master_keypoint_from_slave_keypoint.translation.vector))
        .collect()
}

fn is_held(demo: &ManipulationDemo) -> bool {
    demo.slave.category == "gripper"
}

/// The waypoints a program must reproduce for `demo`: the constrained part of its motion
/// ([`constrained_part`]) onto a master, the whole held motion (a carry with a free spot: its
/// lift and put-down, [`carry::carried_part`], in [`reproduction_errors`]).
pub fn target_waypoints(demo: &ManipulationDemo) -> Vec<Waypoint> {
    if is_held(demo) {
        demo.interaction.waypoints.clone()
    } else {
        constrained_part(&demo.interaction.waypoints)
    }
}

/// The waypoints the reasoner fits for `demo`: the target ones, a held motion as the motion of
/// the object frame ([`object_frame_motion`]).
fn fit_waypoints(demo: &ManipulationDemo) -> Vec<Waypoint> {
    if is_held(demo) {
        object_frame_motion(
            &demo.interaction.waypoints,
            &demo.interaction.master_keypoint,
        )
    } else {
        constrained_part(&demo.interaction.waypoints)
    }
}

fn inputs_of(d: &ManipulationDemo, params: BTreeMap<String, f64>) -> ProgramInputs {
    ProgramInputs {
        master: d.master.clone(),
        slave: d.slave.clone(),
        master_keypoint: d.interaction.master_keypoint,
        slave_keypoint: d.interaction.slave_keypoint,
        params,
    }
}

/// Runs `program` on every demo's objects (with the demo's own placement offset when the
/// program has one, [`free_offset`], and the values of its free parameters in their declared
/// ranges that reproduce the demo best, [`free_parameter`]); each demo's reproduction error
/// (mean path distance to its target waypoints), or why the program failed.
pub fn reproduction_errors(
    program: &SkillProgram,
    demos: &[ManipulationDemo],
) -> Result<Vec<f64>, String> {
    let limits = ProgramLimits::default();
    let has_offset = free_offset::OFFSET_PARAMS
        .iter()
        .all(|p| program.source.contains(&format!("given.{p}")));
    let free = free_parameter::declared(&program.source);
    demos
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let run = |params| {
                run_program(program, &inputs_of(d, params), &limits)
                    .map_err(|e| format!("program error on demo {}: {e}", i + 1))
            };
            let mut target = target_waypoints(d);
            let mut base: BTreeMap<String, f64> = BTreeMap::new();
            let mut out = run(BTreeMap::new())?;
            if has_offset {
                // This demo's offset: where its path ends against where the program's does,
                // across the master keypoint frame — for a held motion (a carry), across the
                // object frame, in which its program places the object.
                let g = &d.interaction.master_keypoint;
                let in_offset_frame = |w: &[Waypoint]| {
                    if is_held(d) {
                        object_frame_motion(w, g)
                    } else {
                        w.to_vec()
                    }
                };
                let target_motion = in_offset_frame(&target);
                let (want, got) = (
                    free_offset::lateral_end(&target_motion),
                    free_offset::lateral_end(&in_offset_frame(&out)),
                );
                if is_held(d) {
                    // A carry is checked on its lift and put-down: the transit is free space.
                    target = carry::carried_part(&target, &positions(&target_motion));
                }
                base = free_offset::OFFSET_PARAMS
                    .iter()
                    .zip([want[0] - got[0], want[1] - got[1]])
                    .map(|(k, v)| ((*k).to_owned(), v))
                    .collect();
                out = run(base.clone())?;
            }
            let error = |out: &[Waypoint]| path_distance(&positions(out), &positions(&target));
            if free.is_empty() {
                return Ok(error(&out));
            }
            // Free parameters: this demo's values, by coordinate search over each one's range
            // (the offset, if any, as found above).
            let mut params = base;
            let mut best = error(&out);
            for _ in 0..FREE_SEARCH_PASSES {
                for (name, lo, hi) in &free {
                    for j in 0..=FREE_SEARCH_STEPS {
                        let v = lo + (hi - lo) * f64::from(j) / f64::from(FREE_SEARCH_STEPS);
                        let mut trial = params.clone();
                        trial.insert(name.clone(), v);
                        let e = error(&run(trial.clone())?);
                        if e < best {
                            best = e;
                            params = trial;
                        }
                    }
                }
            }
            Ok(best)
        })
        .collect()
}

/// The mean of [`reproduction_errors`].
pub fn reproduction_error(
    program: &SkillProgram,
    demos: &[ManipulationDemo],
) -> Result<f64, String> {
    let e = reproduction_errors(program, demos)?;
    Ok(e.iter().sum::<f64>() / e.len().max(1) as f64)
}

/// The reasoner's request for the demos `subset` of `demos`.
fn request_for(
    subtask_text: &str,
    demos: &[ManipulationDemo],
    subset: &[usize],
) -> ManipulationConstraintRequest {
    let first = &demos[0];
    let keypoint = |object: &ObjectProperties, pose| KeypointFrame {
        index: 0,
        object: object.name.clone(),
        object_from_keypoint: pose,
    };
    // A held motion is fitted in the object frame itself.
    let master_keypoint = if is_held(first) {
        Isometry3::identity()
    } else {
        first.interaction.master_keypoint
    };
    ManipulationConstraintRequest {
        subtask_text: subtask_text.to_owned(),
        master: first.master.clone(),
        slave: first.slave.clone(),
        master_keypoint: keypoint(&first.master, master_keypoint),
        slave_keypoint: keypoint(&first.slave, first.interaction.slave_keypoint),
        demos: subset.iter().map(|&i| fit_waypoints(&demos[i])).collect(),
        demo_objects: subset
            .iter()
            .map(|&i| (demos[i].master.clone(), demos[i].slave.clone()))
            .collect(),
        image_png: None,
        feedback: None,
    }
}

/// A reasoner's answer and each demo's reproduction error of it (or why it could not run).
type Checked = (ManipulationConstraint, Result<Vec<f64>, String>);

/// One reasoner round: its answer (a held motion's program turned into the grasp frame) and
/// every demo's reproduction error; `Ok(None)` when the reasoner has no answer (its reason is
/// pushed on `reasons`).
fn attempt(
    request: &ManipulationConstraintRequest,
    demos: &[ManipulationDemo],
    reasoner: &dyn Reasoner,
    reasons: &mut Vec<String>,
) -> Result<Option<Checked>, ReasonerError> {
    let mut answer = match reasoner.manipulation_constraint(request) {
        Ok(a) => a,
        Err(ReasonerError::NoAnswer { reason, .. }) => {
            reasons.push(reason);
            return Ok(None);
        }
        Err(e) => return Err(e),
    };
    if let Err(e) = answer.validate() {
        return Ok(Some((answer, Err(format!("invalid answer: {e}")))));
    }
    if is_held(&demos[0]) {
        answer.program.source = held_program(&answer.program.source);
    }
    let errors = reproduction_errors(&answer.program, demos);
    Ok(Some((answer, errors)))
}

fn learned(
    answer: ManipulationConstraint,
    errors: &[f64],
    inliers: &[usize],
    attempts: usize,
) -> LearnedConstraints {
    let kept: Vec<f64> = inliers.iter().map(|&i| errors[i]).collect();
    LearnedConstraints {
        semantic: answer.semantic,
        program: Some(answer.program),
        high_precision: answer.high_precision,
        reproduction_error_m: Some(kept.iter().sum::<f64>() / kept.len().max(1) as f64),
        program_error: None,
        attempts,
        reproduction_errors_m: errors.to_vec(),
        outlier_demos: (0..errors.len()).filter(|i| !inliers.contains(i)).collect(),
    }
}

pub fn learn_manipulation_constraints(
    subtask_text: &str,
    demos: &[ManipulationDemo],
    reasoner: &dyn Reasoner,
    params: &ProgramCheckParams,
) -> Result<LearnedConstraints, ReasonerError> {
    let tol = params.reproduction_tolerance_m;
    let all: Vec<usize> = (0..demos.len()).collect();
    let mut request = request_for(subtask_text, demos, &all);
    let mut reasons: Vec<String> = Vec::new();
    let mut last_semantic = SemanticConstraint::default();
    let mut high_precision = false;
    let mut attempts = 0;
    let none = |reasons: &[String], semantic, high_precision, attempts| LearnedConstraints {
        semantic,
        program: None,
        high_precision,
        reproduction_error_m: None,
        program_error: Some(reasons.join("; ")),
        attempts,
        reproduction_errors_m: vec![],
        outlier_demos: vec![],
    };
    // Every demo: the program must reproduce each of them within the tolerance.
    for _ in 1..=params.max_attempts.max(1) {
        attempts += 1;
        let Some((answer, errors)) = attempt(&request, demos, reasoner, &mut reasons)? else {
            break;
        };
        last_semantic = answer.semantic.clone();
        high_precision = answer.high_precision;
        let family = answer.program.family.clone();
        match errors {
            Ok(e) if e.iter().all(|e| *e <= tol) => {
                return Ok(learned(answer, &e, &all, attempts));
            }
            Ok(e) => reasons.push(format!(
                "family {family}: reproduction error {} mm exceeds {:.1} mm",
                e.iter()
                    .map(|e| format!("{:.1}", e * 1e3))
                    .collect::<Vec<_>>()
                    .join(" / "),
                tol * 1e3
            )),
            Err(e) => reasons.push(format!("family {family}: {e}")),
        }
        request.feedback = Some(reasons.join("; "));
    }
    // Consensus over the demos (RANSAC): the program of a sample of the demos is checked on
    // all; the largest set it reproduces, if a majority, is fitted again and the demos outside
    // it are reported as outliers (a grounding slip, a demo done otherwise), not silently
    // averaged in. The samples: every demo left out once (one outlier), then each demo alone.
    // One demo alone is not enough where the demos differ in a free parameter (a carry's spot:
    // one demo's own path fits it exactly, and that path reproduces no other demo).
    if demos.len() >= 3 {
        let n = demos.len();
        let leave_one_out = (0..n).map(|i| (0..n).filter(|&k| k != i).collect::<Vec<_>>());
        let alone = (0..n).map(|i| vec![i]);
        let mut best: Vec<usize> = vec![];
        for sample in leave_one_out.chain(alone) {
            if sample.len() == 1 && best.len() + 1 >= n {
                break;
            }
            attempts += 1;
            let one = request_for(subtask_text, demos, &sample);
            let mut quiet = Vec::new();
            if let Some((_, Ok(e))) = attempt(&one, demos, reasoner, &mut quiet)? {
                let inliers: Vec<usize> = (0..n).filter(|&k| e[k] <= tol).collect();
                if inliers.len() > best.len() {
                    best = inliers;
                }
            }
        }
        if 2 * best.len() > demos.len() {
            attempts += 1;
            let subset = request_for(subtask_text, demos, &best);
            if let Some((answer, Ok(e))) = attempt(&subset, demos, reasoner, &mut reasons)?
                && best.iter().all(|&k| e[k] <= tol)
            {
                return Ok(learned(answer, &e, &best, attempts));
            }
            reasons.push(format!(
                "the {} demos one program reproduces ({:?}) give no common program",
                best.len(),
                best.iter().map(|k| k + 1).collect::<Vec<_>>()
            ));
        } else {
            reasons.push(format!(
                "no program of one demo reproduces a majority of the {} demos",
                demos.len()
            ));
        }
    }
    Ok(none(&reasons, last_semantic, high_precision, attempts))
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
            perceived_symmetry: None,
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
