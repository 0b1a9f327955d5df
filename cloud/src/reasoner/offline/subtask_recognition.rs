//! Offline subtask recognition, decided from the interacting entities and the timing of their
//! contacts (paper "Subtask recognition"; roles as in the paper's brush example):
//!
//! - a hand/gripper–object interval is a **grasp** of that object: O_m = the object,
//!   O_s = the hand or gripper;
//! - an object–object interval while one of the two is held (its grasp interval overlaps, or
//!   ended at most `release_gap_frames` before: an object let go just above its goal) is a
//!   **manipulation**: the held object is the tool, O_s, and the object it acts on is O_m
//!   ("put brush on pie": brush = O_s, pie = O_m);
//! - an object–object interval with neither held is no interaction of the demonstrator and is
//!   left out (things knocked into each other).
//!
//! Texts: a grasp reads "grasp the {O_m}"; a manipulation takes the task instruction T_t when
//! it names both objects (one-step tasks), else "move the {O_s} to the {O_m}".

use fmimic_shared::model::Phase;
use fmimic_shared::reasoner::{
    ContactSummary, SubtaskLabel, SubtaskRecognition, SubtaskRecognitionRequest,
};

/// How many frames a release may precede the contact it causes: 0.3 s at `fps`.
pub fn release_gap_frames(fps: f64) -> u64 {
    (0.3 * fps).ceil().max(1.0) as u64
}

/// Whether `grasp` holds its object during `contact`, allowing a release just before it.
fn held(grasp: &ContactSummary, contact: &ContactSummary, release_gap_frames: u64) -> bool {
    grasp.begin_frame <= contact.end_frame
        && contact.begin_frame <= grasp.end_frame + release_gap_frames
}

/// Whether `text` names the entity `name` (`base_block` needs "base" and "block").
pub fn mentions(text: &str, name: &str) -> bool {
    let words: Vec<String> = text
        .to_lowercase()
        .split(|c: char| !c.is_alphanumeric())
        .map(str::to_owned)
        .collect();
    let name = name.to_lowercase();
    words.contains(&name) || name.split('_').all(|part| words.iter().any(|w| w == part))
}

/// The rule above over every contact; segments come out in order of their first frame.
pub fn label_contacts(request: &SubtaskRecognitionRequest) -> SubtaskRecognition {
    let hand = request.hand.as_str();
    let gap = release_gap_frames(request.fps);
    let partner = |c: &ContactSummary| -> Option<String> {
        match (c.a == hand, c.b == hand) {
            (true, false) => Some(c.b.clone()),
            (false, true) => Some(c.a.clone()),
            _ => None,
        }
    };
    let grasps: Vec<(&ContactSummary, String)> = request
        .contacts
        .iter()
        .filter_map(|c| partner(c).map(|o| (c, o)))
        .collect();
    let held_during = |object: &str, contact: &ContactSummary| {
        grasps
            .iter()
            .any(|(g, o)| o == object && held(g, contact, gap))
    };
    let mut segments = Vec::new();
    for (index, contact) in request.contacts.iter().enumerate() {
        if let Some(object) = partner(contact) {
            segments.push(SubtaskLabel {
                contact: index,
                text: format!("grasp the {}", object.replace('_', " ")),
                phase: Phase::Grasp,
                master: object,
                slave: hand.to_owned(),
            });
            continue;
        }
        let (tool, target) = match (
            held_during(&contact.a, contact),
            held_during(&contact.b, contact),
        ) {
            (true, false) => (&contact.a, &contact.b),
            (false, true) => (&contact.b, &contact.a),
            // Both held is one object handed against another held one: the first grasped leads.
            (true, true) => (&contact.a, &contact.b),
            (false, false) => continue,
        };
        let text = if mentions(&request.task_text, tool) && mentions(&request.task_text, target) {
            request.task_text.clone()
        } else {
            format!(
                "move the {} to the {}",
                tool.replace('_', " "),
                target.replace('_', " ")
            )
        };
        segments.push(SubtaskLabel {
            contact: index,
            text,
            phase: Phase::Manipulation,
            master: target.clone(),
            slave: tool.clone(),
        });
    }
    let key = |s: &SubtaskLabel| {
        let c = &request.contacts[s.contact];
        (c.begin_frame, c.end_frame)
    };
    segments.sort_by_key(key);
    SubtaskRecognition { segments }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn contact(a: &str, b: &str, begin: u64, end: u64) -> ContactSummary {
        ContactSummary {
            a: a.into(),
            b: b.into(),
            begin_frame: begin,
            end_frame: end,
            hand_path_m: 0.2,
        }
    }

    fn request(
        contacts: Vec<ContactSummary>,
        hand: &str,
        task: &str,
        fps: f64,
    ) -> SubtaskRecognitionRequest {
        SubtaskRecognitionRequest {
            task_text: task.into(),
            hand: hand.into(),
            fps,
            contacts,
            keyframe_png: None,
        }
    }

    #[test]
    fn grasp_then_place_is_two_segments_with_the_papers_roles() {
        let r = request(
            vec![
                contact("fruit", "gripper", 10, 60),
                contact("fruit", "plate", 50, 90),
            ],
            "gripper",
            "put the fruit on the plate",
            10.0,
        );
        let labels = label_contacts(&r).segments;
        assert_eq!(labels.len(), 2);
        let roles = |l: &SubtaskLabel| (l.phase, l.master.clone(), l.slave.clone());
        assert_eq!(
            roles(&labels[0]),
            (Phase::Grasp, "fruit".into(), "gripper".into())
        );
        assert_eq!(labels[0].text, "grasp the fruit");
        // The held fruit is the slave; the plate it is put on is the master.
        assert_eq!(
            roles(&labels[1]),
            (Phase::Manipulation, "plate".into(), "fruit".into())
        );
        assert_eq!(labels[1].text, "put the fruit on the plate");
        assert!(label_contacts(&r).check(&r).is_ok());
    }

    #[test]
    fn the_held_object_is_the_slave_whatever_the_name_order() {
        let r = request(
            vec![
                contact("block", "gripper", 5, 40),
                contact("base_block", "block", 30, 50),
            ],
            "gripper",
            "stack the small block on the large block",
            10.0,
        );
        let labels = label_contacts(&r).segments;
        assert_eq!(labels[1].slave, "block");
        assert_eq!(labels[1].master, "base_block");
        // "base_block" is not named word for word in the instruction: a generic text.
        assert_eq!(labels[1].text, "move the block to the base block");
    }

    #[test]
    fn a_release_just_before_the_contact_still_counts_as_held() {
        let contacts = vec![
            contact("fruit", "gripper", 10, 48),
            contact("fruit", "plate", 50, 90),
        ];
        // 0.3 s at 10 Hz is 3 frames: a release 2 frames early is still held …
        assert_eq!(
            label_contacts(&request(contacts.clone(), "gripper", "", 10.0))
                .segments
                .len(),
            2
        );
        // … at 3 Hz the allowance is 1 frame.
        assert_eq!(
            label_contacts(&request(contacts, "gripper", "", 3.0))
                .segments
                .len(),
            1
        );
        assert_eq!(release_gap_frames(30.0), 9);
    }

    #[test]
    fn contacts_without_the_demonstrator_are_left_out() {
        let r = request(
            vec![
                contact("cup", "plate", 0, 10),
                contact("cup", "hand", 20, 30),
            ],
            "hand",
            "",
            10.0,
        );
        let labels = label_contacts(&r).segments;
        assert_eq!(labels.len(), 1);
        assert_eq!(labels[0].phase, Phase::Grasp);
        assert_eq!(labels[0].slave, "hand");
        assert_eq!(labels[0].contact, 1);
    }
}
