//! Subtask recognition (paper: "Subtask recognition"): each segment τ_i gets a text, a phase
//! (grasp or manipulation) and its master O_m and slave O_s. This is the offline reasoner's
//! rule, decided from the interacting entities and the timing of their contacts:
//!
//! - a hand/gripper–object interval is a **grasp** of that object: O_m = the object,
//!   O_s = the hand or gripper;
//! - an object–object interval while one of the two is held (its grasp interval overlaps, or
//!   ended at most `release_gap_frames` before: an object let go just above its goal) is a
//!   **manipulation**: O_m = the held object, O_s = the other one;
//! - an object–object interval with neither held is no interaction of the demonstrator and is
//!   left out (things knocked into each other).
//!
//! Texts: a grasp reads "grasp the {O_m}"; a manipulation takes the task instruction T_t when
//! it names both objects (one-step tasks), else "move the {O_m} to the {O_s}".

use fmimic_shared::model::Phase;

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
}

/// Whether `grasp` holds its object during `contact`, allowing a release just before it.
fn held(grasp: &ContactInterval, contact: &ContactInterval, release_gap_frames: u64) -> bool {
    grasp.begin_frame <= contact.end_frame
        && contact.begin_frame <= grasp.end_frame + release_gap_frames
}

/// How many frames a release may precede the contact it causes: 0.3 s at `fps`.
pub fn release_gap_frames(fps: f64) -> u64 {
    (0.3 * fps).ceil().max(1.0) as u64
}

/// Labels contact intervals; `hand` names the demonstrator entity (`gripper` or `hand`).
/// Segments come out in order of their first frame.
pub fn recognize_subtasks(
    intervals: &[ContactInterval],
    hand: &str,
    task_text: Option<&str>,
    release_gap_frames: u64,
) -> Vec<SubtaskLabel> {
    let partner = |i: &ContactInterval| -> Option<String> {
        match (i.a == hand, i.b == hand) {
            (true, false) => Some(i.b.clone()),
            (false, true) => Some(i.a.clone()),
            _ => None,
        }
    };
    let grasps: Vec<(&ContactInterval, String)> = intervals
        .iter()
        .filter_map(|i| partner(i).map(|o| (i, o)))
        .collect();
    let held_during = |object: &str, interval: &ContactInterval| {
        grasps
            .iter()
            .any(|(g, o)| o == object && held(g, interval, release_gap_frames))
    };
    let mentions = |text: &str, name: &str| {
        let words: Vec<String> = text
            .to_lowercase()
            .split(|c: char| !c.is_alphanumeric())
            .map(str::to_owned)
            .collect();
        let name = name.to_lowercase();
        words.contains(&name) || name.split('_').all(|part| words.iter().any(|w| w == part))
    };
    let mut labels = Vec::new();
    for interval in intervals {
        if let Some(object) = partner(interval) {
            labels.push(SubtaskLabel {
                begin_frame: interval.begin_frame,
                end_frame: interval.end_frame,
                phase: Phase::Grasp,
                text: format!("grasp the {}", object.replace('_', " ")),
                master: object,
                slave: hand.to_owned(),
            });
            continue;
        }
        let (master, slave) = match (
            held_during(&interval.a, interval),
            held_during(&interval.b, interval),
        ) {
            (true, false) => (&interval.a, &interval.b),
            (false, true) => (&interval.b, &interval.a),
            // Both held is one object handed against another held one: the first grasped leads.
            (true, true) => (&interval.a, &interval.b),
            (false, false) => continue,
        };
        let text = match task_text {
            Some(t) if mentions(t, master) && mentions(t, slave) => t.to_owned(),
            _ => format!(
                "move the {} to the {}",
                master.replace('_', " "),
                slave.replace('_', " ")
            ),
        };
        labels.push(SubtaskLabel {
            begin_frame: interval.begin_frame,
            end_frame: interval.end_frame,
            phase: Phase::Manipulation,
            master: master.clone(),
            slave: slave.clone(),
            text,
        });
    }
    labels.sort_by_key(|l| (l.begin_frame, l.end_frame));
    labels
}

#[cfg(test)]
mod tests {
    use super::*;

    fn interval(a: &str, b: &str, begin: u64, end: u64) -> ContactInterval {
        ContactInterval {
            a: a.into(),
            b: b.into(),
            begin_frame: begin,
            end_frame: end,
            hand_path_m: 0.2,
        }
    }

    #[test]
    fn grasp_then_place_is_two_segments_with_the_right_roles() {
        let intervals = [
            interval("fruit", "gripper", 10, 60),
            interval("fruit", "plate", 50, 90),
        ];
        let labels =
            recognize_subtasks(&intervals, "gripper", Some("put the fruit on the plate"), 3);
        assert_eq!(labels.len(), 2);
        assert_eq!(
            (
                labels[0].phase,
                labels[0].master.as_str(),
                labels[0].slave.as_str()
            ),
            (Phase::Grasp, "fruit", "gripper")
        );
        assert_eq!(labels[0].text, "grasp the fruit");
        assert_eq!(
            (
                labels[1].phase,
                labels[1].master.as_str(),
                labels[1].slave.as_str()
            ),
            (Phase::Manipulation, "fruit", "plate")
        );
        assert_eq!(labels[1].text, "put the fruit on the plate");
    }

    #[test]
    fn the_held_object_is_the_master_whatever_the_name_order() {
        let intervals = [
            interval("block", "gripper", 5, 40),
            interval("base_block", "block", 30, 50),
        ];
        let labels = recognize_subtasks(
            &intervals,
            "gripper",
            Some("stack the small block on the large block"),
            3,
        );
        assert_eq!(labels[1].master, "block");
        assert_eq!(labels[1].slave, "base_block");
        // "base_block" is not named word for word in the instruction: a generic text.
        assert_eq!(labels[1].text, "move the block to the base block");
    }

    #[test]
    fn a_release_just_before_the_contact_still_counts_as_held() {
        let intervals = [
            interval("fruit", "gripper", 10, 48),
            interval("fruit", "plate", 50, 90),
        ];
        assert_eq!(recognize_subtasks(&intervals, "gripper", None, 3).len(), 2);
        assert_eq!(recognize_subtasks(&intervals, "gripper", None, 1).len(), 1);
        assert_eq!(release_gap_frames(30.0), 9);
    }

    #[test]
    fn contacts_without_the_demonstrator_are_left_out() {
        let intervals = [
            interval("cup", "plate", 0, 10),
            interval("cup", "hand", 20, 30),
        ];
        let labels = recognize_subtasks(&intervals, "hand", None, 3);
        assert_eq!(labels.len(), 1);
        assert_eq!(labels[0].phase, Phase::Grasp);
        assert_eq!(labels[0].slave, "hand");
    }
}
