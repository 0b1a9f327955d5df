//! The true segments of sim recordings (`evaluation::expected_segments`): video parsing's rules
//! on the true geometry, checked against what each scripted demonstrator does, and against the
//! sim's physical contacts where the two must agree (a grasp: the fingers close on the object).
//!
//! Regressions of the physical-contact reference: a tool that acts without touching (the brush
//! skims the pan 2 mm above its bottom: 1 segment there, 2 here), a lid that bounces on its
//! saucepan in the first frames (a "placement" there), beads that rattle inside a cup (many
//! contacts there, none seen here).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod ingest_support;

use std::path::{Path, PathBuf};

use fmimic_cloud::grounding::evaluation::{expected_segments, true_contacts, true_segments};
use fmimic_cloud::grounding::{SegmentReference, VideoParsingParams};
use fmimic_shared::model::Phase;

const FPS: f64 = 10.0;

fn record(task: &str, seed: u64) -> PathBuf {
    let path = std::env::temp_dir().join(format!(
        "fmimic-true-segments-{}-{task}-{seed}.mcap",
        std::process::id()
    ));
    let request = fmimic::sim::RecordRequest {
        task,
        variant: "seen",
        seed,
        width: 320,
        height: 240,
        fps: FPS,
        extra: &[],
    };
    assert!(
        fmimic::sim::record(&request, &path).unwrap(),
        "{task}: demonstrator failed"
    );
    path
}

type Roles = Vec<(Phase, String, String)>;

/// (segments as (t_b, t_e), roles, reference) of a recording.
fn truth(path: &Path, task_text: &str) -> (Vec<(u64, u64)>, Roles, SegmentReference) {
    let (segments, reference) = expected_segments(
        path,
        "gripper",
        Some(task_text),
        FPS,
        &VideoParsingParams::default(),
    )
    .unwrap();
    (
        segments
            .iter()
            .map(|s| (s.begin_frame, s.end_frame))
            .collect(),
        segments
            .iter()
            .map(|s| (s.phase, s.master.clone(), s.slave.clone()))
            .collect(),
        reference,
    )
}

fn roles(r: &[(Phase, &str, &str)]) -> Roles {
    r.iter()
        .map(|(p, m, s)| (*p, (*m).to_owned(), (*s).to_owned()))
        .collect()
}

/// The physical gripper–object contact `[begin, end]` of `object` (the first).
fn physical_grasp(path: &Path, object: &str) -> (u64, u64) {
    let c = true_contacts(path, "gripper")
        .unwrap()
        .into_iter()
        .find(|c| {
            let pair = (c.a.as_str(), c.b.as_str());
            pair == (object, "gripper") || pair == ("gripper", object)
        })
        .unwrap_or_else(|| panic!("no physical contact of the gripper with {object}"));
    (c.begin_frame, c.end_frame)
}

/// The grasp's markers come from the fingers closing on the object and opening again: the
/// physical contact begins and ends within a frame of them (10 Hz).
const GRASP_FRAMES: u64 = 1;

#[test]
fn a_brush_skimming_the_pan_brushes_it() {
    let path = record("brush_pan", 0);
    let (spans, labels, reference) = truth(&path, "brush the pan");
    assert_eq!(reference, SegmentReference::TrueGeometry);
    assert_eq!(
        labels,
        roles(&[
            (Phase::Grasp, "brush", "gripper"),
            (Phase::Manipulation, "pan", "brush"),
        ]),
        "{spans:?}"
    );
    // The stroke lies within the hold.
    assert!(
        spans[0].0 < spans[1].0 && spans[1].1 <= spans[0].1,
        "{spans:?}"
    );
    let (b, e) = physical_grasp(&path, "brush");
    assert!(
        spans[0].0.abs_diff(b) <= GRASP_FRAMES && spans[0].1.abs_diff(e) <= GRASP_FRAMES,
        "true grasp {:?}, physical [{b}, {e}]",
        spans[0]
    );
    // The physical contacts see no brushing at all.
    let physical = true_segments(
        &true_contacts(&path, "gripper").unwrap(),
        "gripper",
        Some("brush the pan"),
        FPS,
    );
    assert_eq!(physical.len(), 1, "{physical:?}");

    // Without the gripper's true poses (an older recording) the physical contacts are the
    // reference.
    let old = path.with_extension("old.mcap");
    ingest_support::rewrite(&path, &old, |m| {
        if m.topic == "/gt/gripper" {
            ingest_support::Edit::Drop
        } else {
            ingest_support::Edit::Keep
        }
    });
    let (_, labels, reference) = truth(&old, "brush the pan");
    assert!(
        matches!(reference, SegmentReference::PhysicalContacts { .. }),
        "{reference:?}"
    );
    assert_eq!(labels.len(), 1);
    for p in [path, old] {
        std::fs::remove_file(p).ok();
    }
}

#[test]
fn a_lid_bouncing_on_its_pan_is_no_placement() {
    let path = record("take_lid_off_saucepan", 0);
    let (spans, labels, _) = truth(&path, "take the lid off the saucepan");
    assert_eq!(
        labels,
        roles(&[(Phase::Grasp, "lid", "gripper")]),
        "{spans:?}"
    );
    let (b, e) = physical_grasp(&path, "lid");
    assert!(
        spans[0].0.abs_diff(b) <= GRASP_FRAMES && spans[0].1.abs_diff(e) <= GRASP_FRAMES,
        "true grasp {:?}, physical [{b}, {e}]",
        spans[0]
    );
    std::fs::remove_file(path).ok();
}

#[test]
fn beads_hidden_in_the_cups_are_no_subtasks() {
    let path = record("pour_cup_to_cup", 0);
    let (spans, labels, _) = truth(&path, "pour the beads into the other cup");
    // Grasp the source cup; bring it over the target cup and pour (an approach marker, to the
    // end of the hold).
    assert_eq!(
        labels,
        roles(&[
            (Phase::Grasp, "source_cup", "gripper"),
            (Phase::Manipulation, "target_cup", "source_cup"),
        ]),
        "{spans:?}"
    );
    assert_eq!(spans[1].1, spans[0].1, "{spans:?}");
    std::fs::remove_file(path).ok();
}
