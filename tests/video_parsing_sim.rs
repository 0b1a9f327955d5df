//! Video parsing on sim recordings, checked against the recordings' ground-truth contacts
//! (`/gt/contacts`): every hand–object and object–object interaction the sim reports must be
//! found, with boundaries within the tolerances below (robot demos: ends within ±3 frames,
//! begins within the lead that ε allows), and nothing else but re-contacts right after a
//! release.
//!
//! Ground truth is physical contact (distance 0); ours is `dist() < ε = 2 cm`, so our t_b may
//! lead and our t_e lag by a frame or two.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use fmimic_cloud::grounding::{ContactInterval, VideoParsingParams, parse_video};

/// How far our boundaries may be from the ground truth's, frames.
#[derive(Debug, Clone, Copy)]
struct Tolerance {
    /// Our t_b may lead the ground truth's begin by this many frames … The scripted grasp
    /// lowers the open fingers around the object and then closes them: `dist()` is 3–17 mm for
    /// about half a second before they touch, so the 2 cm threshold fires early; no threshold
    /// on the visible surfaces can tell 3 mm from contact at this resolution.
    begin_lead: i64,
    /// … and lag it by at most this many.
    begin_lag: i64,
    /// Our t_e against the ground truth's end, either way.
    end: i64,
}

/// Robot demos; measured at 10 fps: t_b leads 3–5 frames, t_e lags 0–2.
const ROBOT: Tolerance = Tolerance {
    begin_lead: 6,
    begin_lag: 3,
    end: 3,
};
/// Hand demos: the hand's cloud (palm and fingers around the grasp) stays within ε of the
/// object longer after release; measured: t_b leads 5 frames, t_e lags 4.
const HAND: Tolerance = Tolerance { end: 5, ..ROBOT };

fn record(task: &str, extra_args: &[&str], out: &Path) {
    let request = fmimic::sim::RecordRequest {
        task,
        variant: "seen",
        seed: 5,
        width: 320,
        height: 240,
        fps: 10.0,
        extra: extra_args,
    };
    assert!(
        fmimic::sim::record(&request, out).unwrap(),
        "{task}: demonstrator failed"
    );
}

/// Ground-truth contact intervals `(a, b, begin, end)` from the `/gt/contacts` events, the
/// demonstrator named by its mask label.
fn gt_contacts(path: &Path, demonstrator: &str) -> Vec<(String, String, u64, u64)> {
    fmimic_cloud::grounding::evaluation::true_contacts(path, demonstrator)
        .unwrap()
        .into_iter()
        .map(|c| (c.a, c.b, c.begin_frame, c.end_frame))
        .collect()
}

/// The ground truth restricted to what video parsing reports: pairs of the hand and objects
/// (not the table or background), object–object contact only when it begins after frame 0.
fn expected(gt: &[(String, String, u64, u64)], params: &VideoParsingParams) -> Vec<Expected> {
    let hand = |n: &str| params.hand_entities.iter().any(|h| h == n);
    let ignored = |n: &str| params.ignored_entities.iter().any(|h| h == n);
    gt.iter()
        .filter(|(a, b, begin, _)| !ignored(a) && !ignored(b) && (hand(a) || hand(b) || *begin > 0))
        .map(|(a, b, begin, end)| Expected {
            a: a.clone(),
            b: b.clone(),
            begin: *begin,
            end: *end,
        })
        .collect()
}

#[derive(Debug)]
struct Expected {
    a: String,
    b: String,
    begin: u64,
    end: u64,
}

/// Matches each expected contact to one of ours and returns the (t_b, t_e) errors in frames.
///
/// Every expected contact must be found. An interval of ours that matches none is allowed only
/// as a re-contact of a matched pair starting within the end tolerance of its end: the
/// opening fingers hover around ε as they leave the object (measured: one, in stack_block).
fn compare(
    task: &str,
    ours: &[ContactInterval],
    expected: &[Expected],
    tolerance: Tolerance,
) -> Vec<(i64, i64)> {
    let mut errors = Vec::new();
    let mut matched = vec![false; ours.len()];
    for e in expected {
        let (i, found) = ours
            .iter()
            .enumerate()
            .find(|(_, o)| {
                o.a == e.a && o.b == e.b && o.begin_frame <= e.end && e.begin <= o.end_frame
            })
            .unwrap_or_else(|| panic!("{task}: no interval for {e:?} in {ours:#?}"));
        matched[i] = true;
        let db = found.begin_frame as i64 - e.begin as i64;
        let de = found.end_frame as i64 - e.end as i64;
        eprintln!(
            "{task}: {}–{}: ours [{}, {}] gt [{}, {}]: t_b {db:+}, t_e {de:+} frames; hand path {:.3} m",
            e.a, e.b, found.begin_frame, found.end_frame, e.begin, e.end, found.hand_path_m
        );
        assert!(
            (-tolerance.begin_lead..=tolerance.begin_lag).contains(&db)
                && de.abs() <= tolerance.end,
            "{task}: {found:?} vs {e:?}"
        );
        errors.push((db, de));
    }
    for (extra, _) in ours.iter().zip(&matched).filter(|(_, m)| !**m) {
        eprintln!("{task}: unmatched {extra:?}");
        let recontact = ours.iter().zip(&matched).any(|(o, m)| {
            *m && o.a == extra.a
                && o.b == extra.b
                && o.end_frame <= extra.begin_frame
                && extra.begin_frame as i64 - o.end_frame as i64 <= tolerance.end
        });
        assert!(
            recontact,
            "{task}: spurious {extra:?}\nground truth {expected:#?}"
        );
    }
    errors
}

#[test]
fn contact_intervals_match_ground_truth_contacts() {
    // (task, recorder flags, demonstrator's mask label): robot demos with a static camera, and
    // one hand demo seen by a moving camera.
    let demos: [(&str, &[&str], &str, Tolerance); 4] = [
        ("pick_up_cup", &[], "gripper", ROBOT),
        ("stack_block", &[], "gripper", ROBOT),
        ("put_fruit_on_plate", &[], "gripper", ROBOT),
        (
            "put_fruit_on_plate",
            &["--hand", "--moving-camera"],
            "hand",
            HAND,
        ),
    ];
    let dir = std::env::temp_dir();
    let paths: Vec<_> = demos
        .iter()
        .map(|(task, _, hand, _)| {
            dir.join(format!(
                "fmimic-vp-{}-{task}-{hand}.mcap",
                std::process::id()
            ))
        })
        .collect();
    std::thread::scope(|s| {
        for ((task, flags, _, _), path) in demos.iter().zip(&paths) {
            s.spawn(move || record(task, flags, path));
        }
    });
    let params = VideoParsingParams::default();
    let mut errors = Vec::new();
    for ((task, _, hand, tolerance), path) in demos.iter().zip(&paths) {
        let ours = parse_video(path, params.clone()).unwrap();
        let expected = expected(&gt_contacts(path, hand), &params);
        assert!(
            expected.iter().any(|e| e.a == *hand || e.b == *hand),
            "{task}: no grasp in the ground truth"
        );
        let label = format!("{task} ({hand})");
        errors.extend(compare(&label, &ours, &expected, *tolerance));
        std::fs::remove_file(path).ok();
    }
    let max_abs = |f: fn(&(i64, i64)) -> i64| errors.iter().map(|e| f(e).abs()).max();
    eprintln!(
        "{} intervals; max |t_b error| {:?}, max |t_e error| {:?} frames",
        errors.len(),
        max_abs(|e| e.0),
        max_abs(|e| e.1)
    );
}
