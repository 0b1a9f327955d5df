//! Subtask recognition (paper "Subtask recognition"): each segment τ_i gets a text T_τi, a phase
//! (grasp or manipulation) and its master O_m and slave O_s. The contact intervals of video
//! parsing go to the reasoner in one call; its answer is checked against them (indices, roles
//! among the contact's entities, a grasp's slave the hand) before it is used.

use fmimic_shared::model::Phase;
use fmimic_shared::reasoner::{ContactSummary, Reasoner, ReasonerError, SubtaskRecognitionRequest};

use super::video_parsing::ContactInterval;

/// A labelled segment: the frames it spans and what happens in it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SubtaskLabel {
    pub begin_frame: u64,
    pub end_frame: u64,
    pub phase: Phase,
    pub master: String,
    pub slave: String,
    pub text: String,
    /// The interval's gathered objects (a tool sweep's, see video parsing); else empty.
    pub gathered: Vec<String>,
}

/// The request the reasoner sees for these intervals.
pub fn subtask_request(
    intervals: &[ContactInterval],
    hand: &str,
    task_text: Option<&str>,
    fps: f64,
) -> SubtaskRecognitionRequest {
    SubtaskRecognitionRequest {
        task_text: task_text.unwrap_or_default().to_owned(),
        hand: hand.to_owned(),
        fps,
        contacts: intervals
            .iter()
            .map(|i| ContactSummary {
                a: i.a.clone(),
                b: i.b.clone(),
                begin_frame: i.begin_frame,
                end_frame: i.end_frame,
                hand_path_m: i.hand_path_m,
            })
            .collect(),
        keyframe_png: None,
    }
}

/// Labels contact intervals through the reasoner; `hand` names the demonstrator entity
/// (`gripper` or `hand`). Segments come out in order of their first frame.
pub fn recognize_subtasks(
    intervals: &[ContactInterval],
    hand: &str,
    task_text: Option<&str>,
    fps: f64,
    reasoner: &dyn Reasoner,
) -> Result<Vec<SubtaskLabel>, ReasonerError> {
    let request = subtask_request(intervals, hand, task_text, fps);
    let answer = reasoner.recognize_subtasks(&request)?;
    answer
        .check(&request)
        .map_err(|e| ReasonerError::InvalidAnswer {
            call: "subtask recognition",
            reason: e.to_string(),
        })?;
    let mut labels: Vec<SubtaskLabel> = answer
        .segments
        .into_iter()
        .map(|s| {
            let c = &intervals[s.contact];
            SubtaskLabel {
                begin_frame: c.begin_frame,
                end_frame: c.end_frame,
                phase: s.phase,
                master: s.master,
                slave: s.slave,
                text: s.text,
                gathered: c.gathered.clone(),
            }
        })
        .collect();
    labels.sort_by_key(|l| (l.begin_frame, l.end_frame));
    Ok(labels)
}
