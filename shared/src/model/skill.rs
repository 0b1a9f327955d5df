//! Skill records of the knowledge bank B: immutable versions with a lifecycle status.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::{
    ContentHash, GraspRegion, KeypointFrame, ObjectProperties, Phase, SemanticConstraint,
    SkillProgram, SubtaskGoal, Symmetry, Waypoint,
};
use crate::validate::{self as v, Validate, ValidationError};

/// Lifecycle of a skill version: learned → checked in simulation → sent to the fleet → withdrawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SkillStatus {
    Candidate,
    Validated,
    Published,
    Retired,
}

/// What a skill is, independent of its lifecycle: hashed into [`Skill::content_hash`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkillContent {
    /// T_t of the demo the skill came from, and the subtask text of the segment.
    pub task_text: String,
    pub subtask_text: String,
    pub phase: Phase,
    /// O_m and O_s with their properties P_o.
    pub master: ObjectProperties,
    pub slave: ObjectProperties,
    /// ℱ: the uniform keypoint frames of the skill (from the first demo).
    pub keypoint_frames: Vec<KeypointFrame>,
    /// χ of each source demo, in the master keypoint frame.
    pub demo_waypoints: Vec<Vec<Waypoint>>,
    /// Φ_s.
    pub semantic: SemanticConstraint,
    /// Φ_g of a grasp phase: bounded regions on the master object.
    pub grasp_regions: Vec<GraspRegion>,
    /// Φ_g of a manipulation phase: the skill program (f_p, f_s).
    pub program: Option<SkillProgram>,
    /// Whether execution needs contact-based pose refinement first (peg insertion and the like).
    pub high_precision: bool,
    /// Content hashes of the demo recordings the skill was learned from.
    pub source_demos: Vec<ContentHash>,
    /// Whether the gripper opens when the motion is done (the demonstrator let go).
    #[serde(default)]
    pub release_after: bool,
    /// Mean distance of the program's waypoints from each demo's, run on that demo's objects
    /// (metres), when the program was accepted.
    #[serde(default)]
    pub reproduction_error_m: Option<f64>,
    /// Why the reasoner's programs were rejected, when no program was accepted.
    #[serde(default)]
    pub program_error: Option<String>,
    /// A grasp's finger opening before it closes (m): the grasped part's width across the
    /// fingers with clearance, short of the object's next part (a drawer front behind its handle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub open_width_m: Option<f64>,
    /// The skill's objects whose models are rotationally symmetric: their keypoint frames are in
    /// the canonical frame (`canonical_pose`), and so must the perceived poses be.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub symmetries: BTreeMap<String, Symmetry>,
    /// Of a symmetric object's equal frames, the turn about its z axis (`[x, y, z, w]`) from
    /// the one its keypoint frames are in to the one nearest its partner's at the end of the
    /// demo's motion, when that is not the same (`learner::symmetric_turn::mating_turn`): the
    /// frame a scene object is met in when the model the robot perceives it with keeps none of
    /// the symmetry's turns (an arch peg, where the demo's was hexagonal). Mating parts share
    /// their frame convention, a peg's model and its hole's.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub mating_turns: BTreeMap<String, [f64; 4]>,
    /// A sweep's goal: the small objects the tool (O_s) pushes into the region O_m (the
    /// demos' segments' `gathered`). After the motion the executor checks that they lie in
    /// O_m's bounding box and corrects the stroke towards one left short (docs/EXECUTOR.md).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gathered: Vec<String>,
    /// The end state the demos reached at t_e, which the executor checks after the subtask
    /// (`goal.rs`, docs/EXECUTOR.md "End-state checks"); none in skills learned before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<SubtaskGoal>,
}

/// Outcome of a simulation validation job attached to a skill version.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValidationSummary {
    pub episodes: u32,
    pub successes: u32,
    pub first_seed: u64,
    pub backend: String,
}

/// One immutable version of a skill. A new version supersedes, never overwrites.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Skill {
    pub schema_version: u32,
    pub skill_id: String,
    pub version: u32,
    pub status: SkillStatus,
    /// BLAKE3 of `content`.
    pub content_hash: ContentHash,
    pub created_unix_ms: u64,
    pub supersedes: Option<u32>,
    pub content: SkillContent,
    pub validation: Option<ValidationSummary>,
}

impl Skill {
    /// A new candidate version holding `content`, hashed.
    pub fn new_candidate(
        skill_id: String,
        version: u32,
        created_unix_ms: u64,
        content: SkillContent,
    ) -> Self {
        Self {
            schema_version: v::SCHEMA_VERSION,
            skill_id,
            version,
            status: SkillStatus::Candidate,
            content_hash: ContentHash::of(&content),
            created_unix_ms,
            supersedes: version.checked_sub(1).filter(|&p| p > 0),
            content,
            validation: None,
        }
    }
}

impl Validate for SkillContent {
    fn validate(&self) -> Result<(), ValidationError> {
        v::text("task_text", &self.task_text, v::MAX_TEXT_BYTES)?;
        v::text("subtask_text", &self.subtask_text, v::MAX_TEXT_BYTES)?;
        self.master.validate().map_err(|e| v::prefix("master", e))?;
        self.slave.validate().map_err(|e| v::prefix("slave", e))?;
        v::each("keypoint_frames", &self.keypoint_frames, 1024)?;
        v::items("demo_waypoints", self.demo_waypoints.len(), 1024)?;
        for (i, demo) in self.demo_waypoints.iter().enumerate() {
            v::each(&format!("demo_waypoints[{i}]"), demo, v::MAX_ITEMS)?;
        }
        self.semantic
            .validate()
            .map_err(|e| v::prefix("semantic", e))?;
        v::each("grasp_regions", &self.grasp_regions, 1024)?;
        if let Some(p) = &self.program {
            p.validate().map_err(|e| v::prefix("program", e))?;
        }
        v::each("source_demos", &self.source_demos, 1024)?;
        if let Some(e) = self.reproduction_error_m {
            v::in_range("reproduction_error_m", e, 0.0, 10.0)?;
        }
        if let Some(e) = &self.program_error {
            v::text("program_error", e, v::MAX_TEXT_BYTES)?;
        }
        if let Some(w) = self.open_width_m {
            v::in_range("open_width_m", w, 0.0, 1.0)?;
        }
        v::items("gathered", self.gathered.len(), 1024)?;
        for name in &self.gathered {
            v::name("gathered", name)?;
        }
        v::items("symmetries", self.symmetries.len(), 1024)?;
        for name in self.symmetries.keys() {
            v::name(&format!("symmetries[{name:?}]"), name)?;
        }
        if let Some(g) = &self.goal {
            g.validate().map_err(|e| v::prefix("goal", e))?;
        }
        Ok(())
    }
}

impl Validate for Skill {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("Skill", self.schema_version)?;
        v::name("skill_id", &self.skill_id)?;
        if self.version == 0 {
            return Err(ValidationError::Invalid {
                field: "version".into(),
                reason: "versions start at 1".into(),
            });
        }
        self.content
            .validate()
            .map_err(|e| v::prefix("content", e))?;
        let expected = ContentHash::of(&self.content);
        if self.content_hash != expected {
            return Err(ValidationError::Invalid {
                field: "content_hash".into(),
                reason: format!("does not match the content (expected {expected})"),
            });
        }
        if let Some(s) = &self.validation {
            if s.successes > s.episodes {
                return Err(ValidationError::Invalid {
                    field: "validation.successes".into(),
                    reason: format!("{} successes in {} episodes", s.successes, s.episodes),
                });
            }
            v::text("validation.backend", &s.backend, v::MAX_NAME_BYTES)?;
        }
        Ok(())
    }
}
