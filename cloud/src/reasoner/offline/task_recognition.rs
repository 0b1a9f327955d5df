//! Offline task recognition: T_t is the given instruction (from the user or the recording — without
//! one it refuses rather than invent a task); T_o are the detections with spatial relations
//! computed from their 3-D bounds in a z-up frame:
//! - A **in** B: A's footprint centre inside B's footprint, A's bottom more than 5 mm below B's
//!   top and not below B's bottom, and A's footprint smaller than B's;
//! - A **on** B: A's footprint centre over B's, A's bottom at most `contact_m` above B's top;
//! - A **near** B: the gap between the boxes is under `near_m` (and neither on nor in).
//!
//! Without a world frame (no camera pose), "up" is unknown and only "near" is reported.

use fmimic_shared::model::{Relation, RelationKind, TaskObject};
use fmimic_shared::reasoner::{Detection, ReasonerError, TaskRecognition, TaskRecognitionRequest};

use super::OfflineReasoner;

fn footprint_contains(outer: &Detection, x: f64, y: f64) -> bool {
    (outer.min[0]..=outer.max[0]).contains(&x) && (outer.min[1]..=outer.max[1]).contains(&y)
}

fn gap(a: &Detection, b: &Detection) -> f64 {
    (0..3)
        .map(|k| {
            (a.min[k] - b.max[k])
                .max(b.min[k] - a.max[k])
                .max(0.0)
                .powi(2)
        })
        .sum::<f64>()
        .sqrt()
}

impl OfflineReasoner {
    /// The relation of `a` to `b`, if any.
    pub fn relation(
        &self,
        a: &Detection,
        b: &Detection,
        world_frame: bool,
    ) -> Option<RelationKind> {
        let (cx, cy) = ((a.min[0] + a.max[0]) / 2.0, (a.min[1] + a.max[1]) / 2.0);
        if world_frame && footprint_contains(b, cx, cy) {
            let area = |d: &Detection| (d.max[0] - d.min[0]) * (d.max[1] - d.min[1]);
            // Bottoms more than 5 mm below B's top sit inside B; at or above it, on B.
            let below_top = a.min[2] < b.max[2] - 0.005;
            if below_top && a.min[2] >= b.min[2] - self.contact_m && area(a) < area(b) {
                return Some(RelationKind::In);
            }
            if !below_top && a.min[2] - b.max[2] <= self.contact_m {
                return Some(RelationKind::On);
            }
        }
        (gap(a, b) < self.near_m).then_some(RelationKind::Near)
    }
}

impl OfflineReasoner {
    pub(super) fn task_recognition(
        &self,
        request: &TaskRecognitionRequest,
    ) -> Result<TaskRecognition, ReasonerError> {
        let task_text = request
            .task_hint
            .clone()
            .filter(|t| !t.trim().is_empty())
            .ok_or(ReasonerError::MissingInput {
                call: "task recognition",
                what: "the task instruction (--task)",
            })?;
        let objects = request
            .detections
            .iter()
            .map(|a| TaskObject {
                name: a.label.clone(),
                relations: request
                    .detections
                    .iter()
                    .filter(|b| b.label != a.label)
                    .filter_map(|b| {
                        self.relation(a, b, request.world_frame)
                            .map(|kind| Relation {
                                kind,
                                other: b.label.clone(),
                            })
                    })
                    .collect(),
            })
            .collect();
        Ok(TaskRecognition { task_text, objects })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fmimic_shared::reasoner::Reasoner;

    fn det(label: &str, min: [f64; 3], max: [f64; 3]) -> Detection {
        Detection {
            label: label.into(),
            min,
            max,
            points: 100,
        }
    }

    #[test]
    fn on_in_and_near_from_bounds() {
        let r = OfflineReasoner::default();
        let plate = det("plate", [0.0, 0.0, 0.0], [0.2, 0.2, 0.02]);
        let pie = det("pie", [0.05, 0.05, 0.01], [0.15, 0.15, 0.04]);
        let lid = det("lid", [0.0, 0.0, 0.021], [0.2, 0.2, 0.03]);
        let cup = det("cup", [0.23, 0.0, 0.0], [0.3, 0.07, 0.1]);
        let far = det("box", [1.0, 1.0, 0.0], [1.1, 1.1, 0.1]);
        assert_eq!(r.relation(&pie, &plate, true), Some(RelationKind::In));
        assert_eq!(r.relation(&lid, &plate, true), Some(RelationKind::On));
        assert_eq!(r.relation(&cup, &plate, true), Some(RelationKind::Near));
        assert_eq!(r.relation(&far, &plate, true), None);
        // Without "up", only nearness is known.
        assert_eq!(r.relation(&lid, &plate, false), Some(RelationKind::Near));
    }

    #[test]
    fn refuses_to_invent_a_task() {
        let request = TaskRecognitionRequest {
            keyframes: vec![0],
            detections: vec![],
            world_frame: true,
            task_hint: None,
        };
        assert!(matches!(
            OfflineReasoner::default().recognize_task(&request),
            Err(ReasonerError::MissingInput { .. })
        ));
    }
}
