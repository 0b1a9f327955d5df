//! Subtask recognition (paper "Subtask recognition"): every segment τ_i gets a text T_τi, a phase
//! (grasp or manipulation) and its master O_m and slave O_s, decided from the interacting
//! entities and their motion. One call labels the whole video so that a manipulation can be
//! told from the grasp that holds its object.

use serde::{Deserialize, Serialize};

use crate::model::Phase;
use crate::validate::{self as v, Validate, ValidationError};

/// A contact interval from video parsing: entities `a` and `b` within ε from `begin_frame` (t_b)
/// to `end_frame` (t_e).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactSummary {
    pub a: String,
    pub b: String,
    pub begin_frame: u64,
    pub end_frame: u64,
    /// Path length of the hand over the interval, metres (segments under γ are already dropped).
    pub hand_path_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubtaskRecognitionRequest {
    pub task_text: String,
    /// The demonstrator entity (`hand` or `gripper`).
    pub hand: String,
    pub fps: f64,
    pub contacts: Vec<ContactSummary>,
    /// A keyframe of the demo as PNG, for backends that look.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keyframe_png: Option<Vec<u8>>,
}

/// One labelled segment; `contact` indexes the request's contacts. Contacts that are no
/// interaction of the demonstrator are left out of the answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubtaskLabel {
    pub contact: usize,
    pub text: String,
    pub phase: Phase,
    pub master: String,
    pub slave: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubtaskRecognition {
    pub segments: Vec<SubtaskLabel>,
}

impl SubtaskRecognition {
    /// Checks the answer against its request: indices in range, roles among the contact's
    /// entities, a grasp's slave the hand.
    pub fn check(&self, request: &SubtaskRecognitionRequest) -> Result<(), ValidationError> {
        self.validate()?;
        for (i, s) in self.segments.iter().enumerate() {
            let field = |f: &str| format!("segments[{i}].{f}");
            let Some(c) = request.contacts.get(s.contact) else {
                return Err(ValidationError::Invalid {
                    field: field("contact"),
                    reason: format!("{} of {} contacts", s.contact, request.contacts.len()),
                });
            };
            let pair = [&c.a, &c.b];
            if !pair.contains(&&s.master) || !pair.contains(&&s.slave) || s.master == s.slave {
                return Err(ValidationError::Invalid {
                    field: field("master"),
                    reason: format!(
                        "{} / {} are not the contact's entities {} and {}",
                        s.master, s.slave, c.a, c.b
                    ),
                });
            }
            if s.phase == Phase::Grasp && s.slave != request.hand {
                return Err(ValidationError::Invalid {
                    field: field("slave"),
                    reason: format!("a grasp's slave is the {}, not {}", request.hand, s.slave),
                });
            }
        }
        Ok(())
    }
}

impl Validate for SubtaskRecognition {
    fn validate(&self) -> Result<(), ValidationError> {
        v::items("segments", self.segments.len(), 10_000)?;
        for (i, s) in self.segments.iter().enumerate() {
            v::text(&format!("segments[{i}].text"), &s.text, v::MAX_TEXT_BYTES)?;
            v::name(&format!("segments[{i}].master"), &s.master)?;
            v::name(&format!("segments[{i}].slave"), &s.slave)?;
        }
        Ok(())
    }
}
