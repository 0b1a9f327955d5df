//! A learned task into the bank: its plan (T_t → T_τ) and each skill as a candidate version
//! (DESIGN.md "Learn": the learner's output goes to the bank; "Validate" decides publication).

use fmimic_shared::model::Skill;

use super::{Bank, BankError};
use crate::learner::LearnedTask;

impl Bank {
    /// Stores the plan and every skill of `learned` (a new candidate version where the content
    /// changed, the stored version where it did not); returns the versions in plan order.
    pub fn insert_learned(
        &mut self,
        learned: &LearnedTask,
        now_unix_ms: u64,
    ) -> Result<Vec<Skill>, BankError> {
        self.insert_plan(&learned.plan)?;
        learned
            .skills
            .iter()
            .map(|s| self.insert_skill(&s.skill_id, s.content.clone(), &s.meshes, now_unix_ms))
            .collect()
    }
}
