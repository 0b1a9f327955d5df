//! The offline reasoner (deterministic, no network): real answers from geometry, motion and
//! the given text, one file per call.

mod failure_correction;
mod grasp_grouping;
mod iterative_comparison;
mod manipulation_constraint;
mod planning;
mod semantic_filter;
mod subtask_recognition;
mod task_recognition;
pub mod trajectory_families;

use fmimic_shared::reasoner::{
    ComparisonAnswer, ComparisonRequest, Correction, CorrectionRequest, GraspGrouping,
    GraspGroupingRequest, ManipulationConstraint, ManipulationConstraintRequest, PlanAnswer,
    PlanningRequest, Reasoner, ReasonerError, SemanticFilter, SemanticFilterRequest,
    SubtaskRecognition, SubtaskRecognitionRequest, TaskRecognition, TaskRecognitionRequest,
};

pub use failure_correction::MAX_CORRECTIONS;
pub use grasp_grouping::part_label;
pub use subtask_recognition::{label_contacts, mentions, release_gap_frames};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OfflineReasoner {
    /// Task recognition: "on" when A's bottom is within this of B's top (m).
    pub contact_m: f64,
    /// Task recognition: "near" when the boxes are closer than this (m).
    pub near_m: f64,
    /// Manipulation constraints: a trajectory family must fit every demo within this RMS (m).
    pub fit_tolerance_m: f64,
}

impl Default for OfflineReasoner {
    fn default() -> Self {
        Self {
            contact_m: 0.02,
            near_m: 0.05,
            fit_tolerance_m: 0.003,
        }
    }
}

impl Reasoner for OfflineReasoner {
    fn name(&self) -> String {
        "offline".into()
    }

    fn recognize_task(
        &self,
        request: &TaskRecognitionRequest,
    ) -> Result<TaskRecognition, ReasonerError> {
        self.task_recognition(request)
    }

    fn recognize_subtasks(
        &self,
        request: &SubtaskRecognitionRequest,
    ) -> Result<SubtaskRecognition, ReasonerError> {
        Ok(label_contacts(request))
    }

    fn group_grasps(&self, request: &GraspGroupingRequest) -> Result<GraspGrouping, ReasonerError> {
        grasp_grouping::group_grasps(request)
    }

    fn manipulation_constraint(
        &self,
        request: &ManipulationConstraintRequest,
    ) -> Result<ManipulationConstraint, ReasonerError> {
        manipulation_constraint::manipulation_constraint(request, self.fit_tolerance_m)
    }

    fn plan(&self, request: &PlanningRequest) -> Result<PlanAnswer, ReasonerError> {
        planning::plan(request)
    }

    fn filter_semantic(
        &self,
        request: &SemanticFilterRequest,
    ) -> Result<SemanticFilter, ReasonerError> {
        Ok(semantic_filter::filter(request))
    }

    fn compare(&self, request: &ComparisonRequest) -> Result<ComparisonAnswer, ReasonerError> {
        iterative_comparison::compare(request)
    }

    fn correct(&self, request: &CorrectionRequest) -> Result<Correction, ReasonerError> {
        Ok(failure_correction::correct(request))
    }
}
