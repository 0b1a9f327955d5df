//! Offline manipulation constraints: trajectory-family fitting with model selection
//! ([`super::trajectory_families`]). The simplest family whose fit explains every demo within
//! `fit_tolerance_m` writes the program; a family named in the learner's feedback (its program
//! was rejected) is passed over. Φ_s is the family's description in words.
//!
//! A manipulation of one object onto another (not a held motion of the gripper) gets a free
//! placement offset across the master keypoint frame ([`free_offset`]) when the demos need
//! one: each family is fitted first to the demos as they are, then to the demos moved onto
//! their mean end point, where the program takes each demo's offset as a parameter (eq. for
//! Φ_g: the parameters the object properties do not explain stay free, bounded by the demos'
//! range). A family that explains the demos without the offset is the simpler answer and is
//! taken first: a spiral's end point is wherever its last turn stopped, so "shifting the demos
//! onto one end point" would move each spiral off its centre.

use fmimic_shared::model::{ProgramLanguage, SemanticConstraint, SkillProgram};
use fmimic_shared::reasoner::{
    ManipulationConstraint, ManipulationConstraintRequest, ReasonerError,
};

use super::trajectory_families::free_offset;
use super::trajectory_families::{DemoPath, FamilyFit, fit_all};

/// Each demo's waypoints with its objects (the request's when it names none).
fn demo_paths<'a>(
    request: &'a ManipulationConstraintRequest,
    all: &'a [Vec<fmimic_shared::model::Waypoint>],
) -> Vec<DemoPath<'a>> {
    all.iter()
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
        .collect()
}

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
    let held = request.slave.category == "gripper";
    let offsets: Vec<[f64; 2]> = if held {
        vec![[0.0; 2]; request.demos.len()]
    } else {
        free_offset::offsets(&request.demos)
    };
    let placed: Vec<Vec<fmimic_shared::model::Waypoint>> = request
        .demos
        .iter()
        .zip(&offsets)
        .map(|(w, o)| free_offset::shifted(w, *o))
        .collect();
    let rejected = |family: &str| {
        request
            .feedback
            .as_deref()
            .is_some_and(|f| f.contains(&format!("family {family}")))
    };
    let keypoint = &request.master_keypoint.object_from_keypoint;
    // (fit, needs the free offset): each family as the demos are, then with the offset.
    let as_they_are = if held {
        vec![]
    } else {
        fit_all(&demo_paths(request, &request.demos), keypoint)
    };
    let mut fits: Vec<(FamilyFit, bool)> = Vec::new();
    for f in fit_all(&demo_paths(request, &placed), keypoint) {
        if let Some(raw) = as_they_are.iter().find(|r| r.family == f.family) {
            fits.push((raw.clone(), false));
        }
        fits.push((f, !held));
    }
    let summary = fits
        .iter()
        .map(|(f, offset)| {
            let with = if *offset { " with offset" } else { "" };
            format!("{}{with} {:.1} mm", f.family, f.rms_m * 1e3)
        })
        .collect::<Vec<_>>()
        .join(", ");
    let (chosen, with_offset) = fits
        .into_iter()
        .filter(|(f, _)| !rejected(f.family))
        .find(|(f, _)| f.rms_m <= fit_tolerance_m)
        .ok_or_else(|| ReasonerError::NoAnswer {
            call: "manipulation constraint",
            reason: format!(
                "no trajectory family fits within {:.1} mm ({summary})",
                fit_tolerance_m * 1e3
            ),
        })?;
    let (source, placement) = if !with_offset {
        (chosen.source, String::new())
    } else {
        let spread = free_offset::spread_m(&offsets);
        (
            free_offset::wrap(&chosen.source, &offsets),
            format!(
                "; placed anywhere within {:.0} × {:.0} mm across the {} (the demos' spread)",
                spread[0] * 1e3,
                spread[1] * 1e3,
                request.master.name
            ),
        )
    };
    Ok(ManipulationConstraint {
        semantic: SemanticConstraint {
            text: format!("{}: {}{placement}", request.subtask_text, chosen.semantic),
            groups: vec![chosen.family.to_owned()],
        },
        program: SkillProgram {
            language: ProgramLanguage::Rhai,
            source,
            family: chosen.family.to_owned(),
        },
        high_precision: chosen.high_precision,
    })
}
