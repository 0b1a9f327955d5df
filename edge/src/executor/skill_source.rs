//! Where the executor finds skills and plans: the knowledge bank B as the edge sees it. The
//! edge's local cache implements [`SkillSource`]; [`InMemorySkills`] holds a learned task file
//! or a test's skills.

use fmimic_shared::model::{Plan, SkillContent, SkillStatus};

use super::ExecutorError;

/// One skill version the edge can use.
#[derive(Debug, Clone, PartialEq)]
pub struct SkillRecord {
    pub skill_id: String,
    pub version: u32,
    pub status: SkillStatus,
    pub content: SkillContent,
}

/// The skills (every version the edge holds) and the high-level plans of the bank.
pub trait SkillSource {
    fn skills(&self) -> Result<Vec<SkillRecord>, ExecutorError>;
    fn plans(&self) -> Result<Vec<Plan>, ExecutorError>;
}

/// Skills and plans in memory.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct InMemorySkills {
    pub skills: Vec<SkillRecord>,
    pub plans: Vec<Plan>,
}

impl InMemorySkills {
    /// A learned task (`fmimic learn --out`): its plan and its skills as version 1 candidates.
    pub fn from_learned(plan: Plan, skills: &[(String, SkillContent)]) -> Self {
        Self {
            skills: skills
                .iter()
                .map(|(skill_id, content)| SkillRecord {
                    skill_id: skill_id.clone(),
                    version: 1,
                    status: SkillStatus::Candidate,
                    content: content.clone(),
                })
                .collect(),
            plans: vec![plan],
        }
    }

    /// Adds another learned task's plan and skills.
    pub fn extend(&mut self, other: InMemorySkills) {
        self.skills.extend(other.skills);
        self.plans.extend(other.plans);
    }
}

impl SkillSource for InMemorySkills {
    fn skills(&self) -> Result<Vec<SkillRecord>, ExecutorError> {
        Ok(self.skills.clone())
    }

    fn plans(&self) -> Result<Vec<Plan>, ExecutorError> {
        Ok(self.plans.clone())
    }
}
