//! Video parsing on sim recordings, checked against the recordings' ground-truth contacts
//! (`/gt/contacts`): every hand–object and object–object interaction the sim reports must be
//! found, ends within ±3 frames, begins within the lead that ε allows (see the constants), and
//! nothing else but re-contacts right after a release.
//!
//! Ground truth is physical contact (distance 0); ours is `dist() < ε = 2 cm`, so our t_b may
//! lead and our t_e lag by a frame or two.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use fmimic_cloud::grounding::{ContactInterval, VideoParsingParams, parse_video};
use fmimic_cloud::ingest::{McapEvent, McapStream};

/// Our t_e against the ground truth's end, frames (measured: 0 to +2 at 10 fps).
const END_TOLERANCE_FRAMES: i64 = 3;
/// Our t_b may lead the ground truth's begin by this many frames (measured: 3 to 5 at 10 fps).
/// The scripted grasp lowers the open fingers around the object and then closes them: `dist()`
/// is 3–17 mm for about half a second before the fingers touch, so the 2 cm threshold fires
/// early; no threshold on the visible surfaces can tell 3 mm from contact at this resolution.
const BEGIN_LEAD_FRAMES: i64 = 6;
/// … and lag it by at most this many (measured: never).
const BEGIN_LAG_FRAMES: i64 = 3;

fn record(task: &str, out: &Path) {
    let output = fmimic::env::python_module("fmimic_sim")
        .args([
            "record",
            "--task",
            task,
            "--variant",
            "seen",
            "--seed",
            "5",
            "--fps",
            "10",
        ])
        .args(["--width", "320", "--height", "240"])
        .arg("--out")
        .arg(out)
        .output()
        .expect("start the sim recorder (run infra/setup.sh)");
    assert!(
        output.status.success(),
        "{task}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// Ground-truth contact intervals `(a, b, begin, end)` from the `/gt/contacts` events.
fn gt_contacts(path: &Path) -> Vec<(String, String, u64, u64)> {
    let mut stream = McapStream::open(path).unwrap();
    let mut open = std::collections::BTreeMap::new();
    let mut intervals = Vec::new();
    while let Some(event) = stream.next_event() {
        let McapEvent::Message { channel, data, .. } = event.unwrap() else {
            continue;
        };
        if channel.topic != "/gt/contacts" {
            continue;
        }
        let v: serde_json::Value = serde_json::from_slice(&data).unwrap();
        let text = |k: &str| v[k].as_str().unwrap().to_owned();
        let (a, b) = (text("a"), text("b"));
        let frame = v["frame_index"].as_u64().unwrap();
        match v["event"].as_str().unwrap() {
            "begin" => {
                open.insert((a, b), frame);
            }
            "end" => {
                let begin = open.remove(&(a.clone(), b.clone())).unwrap();
                intervals.push((a, b, begin, frame));
            }
            other => panic!("unknown contact event {other}"),
        }
    }
    assert!(open.is_empty(), "unterminated contacts: {open:?}");
    intervals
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
/// as a re-contact of a matched pair starting within `END_TOLERANCE_FRAMES` of its end: the
/// opening fingers hover around ε as they leave the object (measured: one, in stack_block).
fn compare(task: &str, ours: &[ContactInterval], expected: &[Expected]) -> Vec<(i64, i64)> {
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
            (-BEGIN_LEAD_FRAMES..=BEGIN_LAG_FRAMES).contains(&db)
                && de.abs() <= END_TOLERANCE_FRAMES,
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
                && extra.begin_frame as i64 - o.end_frame as i64 <= END_TOLERANCE_FRAMES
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
    let tasks = ["pick_up_cup", "stack_block", "put_fruit_on_plate"];
    let dir = std::env::temp_dir();
    let paths: Vec<_> = tasks
        .iter()
        .map(|task| dir.join(format!("fmimic-vp-{}-{task}.mcap", std::process::id())))
        .collect();
    std::thread::scope(|s| {
        for (task, path) in tasks.iter().zip(&paths) {
            s.spawn(move || record(task, path));
        }
    });
    let params = VideoParsingParams::default();
    let mut errors = Vec::new();
    for (task, path) in tasks.iter().zip(&paths) {
        let ours = parse_video(path, params.clone()).unwrap();
        let expected = expected(&gt_contacts(path), &params);
        assert!(
            expected
                .iter()
                .any(|e| e.a == "gripper" || e.b == "gripper"),
            "{task}: no grasp in the ground truth"
        );
        errors.extend(compare(task, &ours, &expected));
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
