//! Offline iterative comparison: the adapted waypoints χ^i are compared with the reference χ̂
//! by their extent relative to each master's bounding-box diagonal. Extents that agree within
//! 15 % mean the program scales with the objects as the reference did: converged, with the
//! comparison in the note. A larger discrepancy is reported as no answer — the offline
//! reasoner does not rewrite programs; the caller keeps the skill as it is and says so.

use fmimic_shared::model::{ObjectProperties, Waypoint};
use fmimic_shared::reasoner::{ComparisonAnswer, ComparisonRequest, ReasonerError};
use nalgebra::Vector3;

const RELATIVE_TOLERANCE: f64 = 0.15;

fn extent(waypoints: &[Waypoint]) -> f64 {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for w in waypoints {
        let p = w.master_keypoint_from_slave_keypoint.translation.vector;
        lo = lo.inf(&p);
        hi = hi.sup(&p);
    }
    if waypoints.is_empty() {
        0.0
    } else {
        (hi - lo).norm()
    }
}

fn diagonal(o: &ObjectProperties) -> f64 {
    Vector3::from(o.bbox_size_m).norm().max(1e-6)
}

pub(super) fn compare(request: &ComparisonRequest) -> Result<ComparisonAnswer, ReasonerError> {
    let reference = extent(&request.reference_waypoints) / diagonal(&request.reference_master);
    let adapted = extent(&request.waypoints) / diagonal(&request.master);
    if reference <= 1e-9 {
        return Err(ReasonerError::MissingInput {
            call: "iterative comparison",
            what: "reference waypoints that move",
        });
    }
    let ratio = adapted / reference;
    let note = format!(
        "adapted extent {:.2}× the master's diagonal, reference {:.2}× (ratio {ratio:.2})",
        adapted, reference
    );
    if (ratio - 1.0).abs() > RELATIVE_TOLERANCE {
        return Err(ReasonerError::NoAnswer {
            call: "iterative comparison",
            reason: format!("{note}: outside ±{:.0} %", RELATIVE_TOLERANCE * 100.0),
        });
    }
    Ok(ComparisonAnswer {
        converged: true,
        semantic: request.semantic.clone(),
        program: request.program.clone(),
        note,
    })
}
