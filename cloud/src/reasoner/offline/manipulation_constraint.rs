//! Offline manipulation constraints: trajectory-family fitting with model selection
//! ([`super::trajectory_families`]). The simplest family whose fit explains every demo within
//! `fit_tolerance_m` writes the program; a family named in the learner's feedback (its program
//! was rejected) is passed over. Φ_s is the family's description in words.

use fmimic_shared::model::{ProgramLanguage, SemanticConstraint, SkillProgram};
use fmimic_shared::reasoner::{
    ManipulationConstraint, ManipulationConstraintRequest, ReasonerError,
};

use super::trajectory_families::{DemoPath, fit_all};

pub(super) fn manipulation_constraint(
    request: &ManipulationConstraintRequest,
    fit_tolerance_m: f64,
) -> Result<ManipulationConstraint, ReasonerError> {
    if request.demos.is_empty() || request.demos.iter().any(|d| d.len() < 2) {
        return Err(ReasonerError::MissingInput {
            call: "manipulation constraint",
            what: "at least two waypoints per demo",
        });
    }
    let demos: Vec<DemoPath<'_>> = request
        .demos
        .iter()
        .enumerate()
        .map(|(i, w)| {
            let (master, slave) = request
                .demo_objects
                .get(i)
                .map(|(m, s)| (m, s))
                .unwrap_or((&request.master, &request.slave));
            DemoPath {
                waypoints: w,
                master,
                slave,
            }
        })
        .collect();
    let rejected = |family: &str| {
        request
            .feedback
            .as_deref()
            .is_some_and(|f| f.contains(&format!("family {family}")))
    };
    let fits = fit_all(&demos, &request.master_keypoint.object_from_keypoint);
    let summary = fits
        .iter()
        .map(|f| format!("{} {:.1} mm", f.family, f.rms_m * 1e3))
        .collect::<Vec<_>>()
        .join(", ");
    let chosen = fits
        .into_iter()
        .filter(|f| !rejected(f.family))
        .find(|f| f.rms_m <= fit_tolerance_m)
        .ok_or_else(|| ReasonerError::NoAnswer {
            call: "manipulation constraint",
            reason: format!(
                "no trajectory family fits within {:.1} mm ({summary})",
                fit_tolerance_m * 1e3
            ),
        })?;
    Ok(ManipulationConstraint {
        semantic: SemanticConstraint {
            text: format!("{}: {}", request.subtask_text, chosen.semantic),
            groups: vec![chosen.family.to_owned()],
        },
        program: SkillProgram {
            language: ProgramLanguage::Rhai,
            source: chosen.source,
            family: chosen.family.to_owned(),
        },
        high_precision: chosen.high_precision,
    })
}
