//! Evaluation of grounding against a sim recording's ground truth (`/gt/…` channels, which the
//! pipeline itself never reads): object and gripper track errors, segments against the true
//! segments, and per-step timings.
//!
//! The true segments are video parsing's rule (the ε markers, γ, grasp, approach and sweep
//! rules) on the true geometry (`true_geometry`), labelled by the reference labelling rule. A
//! recording without that geometry (no shapes or no gripper description, no true poses) is
//! scored against the sim's physical contact events instead (`/gt/contacts`): a tool that acts
//! without touching (a brush skimming a pan) or a bead rattling in its cup reads differently
//! there, so such a score measures the convention as well as the grounding.

use std::collections::BTreeMap;
use std::path::Path;

use fmimic_shared::model::GroundedDemo;
use nalgebra::Isometry3;
use serde::Serialize;

use super::ground::{GroundingError, GroundingTimings};
use super::object_model::ObjectModel;
use super::object_symmetry::ObjectSymmetry;
use super::subtask_recognition::{SubtaskLabel, subtask_request};
use super::true_geometry::{Missing, true_intervals};
use super::video_parsing::{ContactInterval, VideoParsingParams};
use crate::ingest::{
    ChannelMap, FrameReader, IngestError, McapEvent, McapStream, read_demo_metadata,
};
use crate::reasoner::offline::label_contacts;

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Stats {
    pub median: f64,
    pub p95: f64,
    pub count: usize,
}

impl Stats {
    fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Self {
                median: f64::NAN,
                p95: f64::NAN,
                count: 0,
            };
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
        Self {
            median: at(0.5),
            p95: at(0.95),
            count: v.len(),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct TrackErrors {
    /// Distance of the object origins; for a symmetric object, to the true origin moved by
    /// the symmetry that best explains the estimate.
    pub translation_mm: Stats,
    /// Rotation angle modulo the object's symmetry (`object_symmetry`): a cup or a plate has
    /// no true rotation about its axis, a box none between its half turns.
    pub rotation_deg: Stats,
    /// The plain rotation angle, symmetry ignored.
    pub rotation_raw_deg: Stats,
    /// The plain distance of the object origins, symmetry ignored: a symmetric copy whose
    /// origin is off the symmetry's centre (a box's origin at its base, turned over) shows here.
    pub translation_raw_mm: Stats,
    /// Angle between the estimated and the true object z axes (an object tracked upside down
    /// shows 180° here whatever its symmetry).
    pub tilt_deg: Stats,
}

/// What the segments were scored against.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SegmentReference {
    /// Video parsing on the true shapes at their true poses (`true_geometry`).
    TrueGeometry,
    /// The sim's physical contact events, for a recording without its geometry (`why`).
    PhysicalContacts { why: String },
}

#[derive(Debug, Clone, Serialize)]
pub struct SegmentScore {
    pub reference: SegmentReference,
    pub count: usize,
    pub expected_count: usize,
    /// Largest |t_b − true t_b| and |t_e − true t_e| over matched segments, frames.
    pub boundary_error_frames_max: u64,
    /// Every segment matches the ground-truth one in order, phase, master and slave.
    pub labels_correct: bool,
    /// The true segments, in order.
    pub expected: Vec<SegmentSpan>,
}

/// A segment's frames and roles.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SegmentSpan {
    pub begin_frame: u64,
    pub end_frame: u64,
    pub phase: fmimic_shared::model::Phase,
    pub master: String,
    pub slave: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct GroundingEvaluation {
    pub tracking: TrackErrors,
    /// Per object (translation, rotation) errors.
    pub objects: BTreeMap<String, TrackErrors>,
    pub gripper: TrackErrors,
    pub segments: SegmentScore,
    pub timing_s: GroundingTimings,
}

/// The true contact intervals of the recording, from its `/gt/contacts` begin / end events.
/// The sim calls the demonstrator `gripper` there, in hand demos too: it is renamed to
/// `demonstrator` (the mask label), and each pair ordered `a < b` as video parsing orders it.
pub fn true_contacts(path: &Path, demonstrator: &str) -> Result<Vec<ContactInterval>, IngestError> {
    let mut open: BTreeMap<(String, String), u64> = BTreeMap::new();
    let mut out = Vec::new();
    for event in McapStream::open(path)? {
        let McapEvent::Message {
            channel,
            data,
            log_time_ns,
        } = event?
        else {
            continue;
        };
        if channel.topic != "/gt/contacts" {
            continue;
        }
        let bad = |reason: String| IngestError::Message {
            path: path.to_owned(),
            topic: channel.topic.clone(),
            index: 0,
            log_time_ns,
            reason,
        };
        let v: serde_json::Value = serde_json::from_slice(&data).map_err(|e| bad(e.to_string()))?;
        let field = |k: &str| {
            v.get(k)
                .and_then(|x| x.as_str())
                .map(str::to_owned)
                .ok_or_else(|| bad(format!("no {k}")))
        };
        let rename = |n: String| {
            if n == "gripper" {
                demonstrator.to_owned()
            } else {
                n
            }
        };
        let (a, b, kind) = (rename(field("a")?), rename(field("b")?), field("event")?);
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        let frame = v
            .get("frame_index")
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| bad("no frame_index".into()))?;
        match kind.as_str() {
            "begin" => {
                open.insert((a, b), frame);
            }
            "end" => {
                let begin = open
                    .remove(&(a.clone(), b.clone()))
                    .ok_or_else(|| bad(format!("end of {a}–{b} without a begin")))?;
                out.push(ContactInterval {
                    a,
                    b,
                    begin_frame: begin,
                    end_frame: frame,
                    hand_path_m: f64::NAN,
                    gathered: Vec::new(),
                });
            }
            other => return Err(bad(format!("unknown contact event {other:?}"))),
        }
    }
    if let Some(((a, b), begin)) = open.into_iter().next() {
        return Err(IngestError::Metadata {
            path: path.to_owned(),
            reason: format!("/gt/contacts: contact {a}–{b} from frame {begin} never ends"),
        });
    }
    out.sort_by(|x, y| (x.begin_frame, &x.a, &x.b).cmp(&(y.begin_frame, &y.a, &y.b)));
    Ok(out)
}

/// The segments the physical contacts imply: true contacts of the demonstrator and the objects
/// (not the table or background; object–object contacts present from the first frame are the
/// scene's layout), labelled by the same rule as the pipeline.
pub fn true_segments(
    contacts: &[ContactInterval],
    hand: &str,
    task_text: Option<&str>,
    fps: f64,
) -> Vec<SubtaskLabel> {
    let ignored = ["table", "background"];
    let kept: Vec<ContactInterval> = contacts
        .iter()
        .filter(|c| !ignored.contains(&c.a.as_str()) && !ignored.contains(&c.b.as_str()))
        .filter(|c| c.a == hand || c.b == hand || c.begin_frame > 0)
        .cloned()
        .collect();
    labelled(&kept, hand, task_text, fps)
}

/// True intervals labelled by the reference rule (the offline reasoner's), so that a score
/// measures grounding, not a difference of convention; in order of their first frame.
pub fn labelled(
    kept: &[ContactInterval],
    hand: &str,
    task_text: Option<&str>,
    fps: f64,
) -> Vec<SubtaskLabel> {
    let request = subtask_request(kept, hand, task_text, fps);
    label_contacts(&request)
        .segments
        .into_iter()
        .map(|s| SubtaskLabel {
            begin_frame: kept[s.contact].begin_frame,
            end_frame: kept[s.contact].end_frame,
            phase: s.phase,
            master: s.master,
            slave: s.slave,
            text: s.text,
            gathered: kept[s.contact].gathered.clone(),
        })
        .collect()
}

/// The true segments of a recording and what they come from: video parsing (with `params`)
/// on its true geometry, else its physical contacts.
pub fn expected_segments(
    path: &Path,
    hand: &str,
    task_text: Option<&str>,
    fps: f64,
    params: &VideoParsingParams,
) -> Result<(Vec<SubtaskLabel>, SegmentReference), GroundingError> {
    Ok(match true_intervals(path, params)? {
        Ok(intervals) => (
            labelled(&intervals, hand, task_text, fps),
            SegmentReference::TrueGeometry,
        ),
        Err(Missing(why)) => (
            true_segments(&true_contacts(path, hand)?, hand, task_text, fps),
            SegmentReference::PhysicalContacts { why },
        ),
    })
}

/// (estimate, ground truth) pose pairs.
type PosePairs = Vec<(Isometry3<f64>, Isometry3<f64>)>;

/// Per pose pair: translation mm and rotation ° modulo symmetry, plain rotation °, plain
/// translation mm, tilt of the z axis °.
fn pair_errors(
    pairs: &[(Isometry3<f64>, Isometry3<f64>)],
    symmetry: &ObjectSymmetry,
) -> Vec<[f64; 5]> {
    pairs
        .iter()
        .map(|(e, g)| {
            let s = symmetry.pose_error(e, g);
            let z = nalgebra::Vector3::z();
            [
                s.translation_m * 1e3,
                s.rotation_rad.to_degrees(),
                e.rotation.angle_to(&g.rotation).to_degrees(),
                (e.translation.vector - g.translation.vector).norm() * 1e3,
                (e.rotation * z).angle(&(g.rotation * z)).to_degrees(),
            ]
        })
        .collect()
}

fn stats_of(errors: &[[f64; 5]]) -> TrackErrors {
    let column = |k: usize| errors.iter().map(|e| e[k]).collect::<Vec<f64>>();
    TrackErrors {
        translation_mm: Stats::of(&column(0)),
        rotation_deg: Stats::of(&column(1)),
        rotation_raw_deg: Stats::of(&column(2)),
        translation_raw_mm: Stats::of(&column(3)),
        tilt_deg: Stats::of(&column(4)),
    }
}

fn errors(pairs: &[(Isometry3<f64>, Isometry3<f64>)]) -> TrackErrors {
    stats_of(&pair_errors(pairs, &ObjectSymmetry::none()))
}

/// Each object's symmetry, from its model in the recording's metadata (none when the
/// recording describes no such object).
fn symmetries(
    path: &Path,
    names: impl Iterator<Item = String>,
) -> Result<BTreeMap<String, ObjectSymmetry>, GroundingError> {
    let metadata = read_demo_metadata(path)?;
    let mut out = BTreeMap::new();
    for name in names {
        let symmetry = match metadata.objects.iter().find(|o| o.name == name) {
            Some(o) => ObjectModel::from_description(o)
                .and_then(|m| ObjectSymmetry::of(&m))
                .map_err(|source| GroundingError::Geometry {
                    path: path.to_owned(),
                    frame: 0,
                    source,
                })?,
            None => ObjectSymmetry::none(),
        };
        out.insert(name, symmetry);
    }
    Ok(out)
}

/// Scores a grounded demo against the ground truth of its recording, whose topics `channels`
/// names (the `/gt/…` ones included), with the default video parsing parameters.
pub fn evaluate(
    path: &Path,
    demo: &GroundedDemo,
    timings: GroundingTimings,
    hand: &str,
    channels: &ChannelMap,
) -> Result<GroundingEvaluation, GroundingError> {
    evaluate_with(
        path,
        demo,
        timings,
        hand,
        channels,
        &VideoParsingParams::default(),
    )
}

/// [`evaluate`] for a demo grounded with video parsing parameters `params` (the true segments
/// follow the same rules).
pub fn evaluate_with(
    path: &Path,
    demo: &GroundedDemo,
    timings: GroundingTimings,
    hand: &str,
    channels: &ChannelMap,
    params: &VideoParsingParams,
) -> Result<GroundingEvaluation, GroundingError> {
    // Ground truth per frame time (ns).
    let mut gt_objects: BTreeMap<u64, BTreeMap<String, Isometry3<f64>>> = BTreeMap::new();
    let mut gt_gripper: BTreeMap<u64, Isometry3<f64>> = BTreeMap::new();
    for frame in FrameReader::open(path, channels.clone(), true)?.without_color() {
        let frame = frame?;
        if let Some(g) = frame.gt_camera_from_gripper {
            gt_gripper.insert(frame.log_time_ns, g);
        }
        gt_objects.insert(frame.log_time_ns, frame.gt_camera_from_object);
    }
    let ns = |t_s: f64| (t_s * 1e9).round() as u64;
    let mut object_pairs: BTreeMap<String, PosePairs> = BTreeMap::new();
    let mut gripper_pairs = Vec::new();
    for s in &demo.segments {
        for p in &s.gripper_in_camera {
            if let Some(g) = gt_gripper.get(&ns(p.t_s)) {
                gripper_pairs.push((p.pose, *g));
            }
        }
        for (name, track) in [
            (&s.master, &s.master_in_camera),
            (&s.slave, &s.slave_in_camera),
        ] {
            for p in track {
                if let Some(g) = gt_objects.get(&ns(p.t_s)).and_then(|m| m.get(name)) {
                    object_pairs
                        .entry(name.clone())
                        .or_default()
                        .push((p.pose, *g));
                }
            }
        }
    }
    let symmetry = symmetries(path, object_pairs.keys().cloned())?;
    let per_object: BTreeMap<String, Vec<[f64; 5]>> = object_pairs
        .iter()
        .map(|(name, pairs)| {
            let s = symmetry
                .get(name)
                .cloned()
                .unwrap_or_else(ObjectSymmetry::none);
            (name.clone(), pair_errors(pairs, &s))
        })
        .collect();
    let all: Vec<[f64; 5]> = per_object.values().flatten().copied().collect();
    let (expected, reference) =
        expected_segments(path, hand, demo.task_text.as_deref(), demo.fps, params)?;
    let mut boundary = 0u64;
    let mut correct = expected.len() == demo.segments.len();
    for (s, e) in demo.segments.iter().zip(&expected) {
        if (s.phase, &s.master, &s.slave) != (e.phase, &e.master, &e.slave) {
            correct = false;
            continue;
        }
        boundary = boundary
            .max(u64::from(s.begin_frame).abs_diff(e.begin_frame))
            .max(u64::from(s.end_frame).abs_diff(e.end_frame));
    }
    Ok(GroundingEvaluation {
        tracking: stats_of(&all),
        objects: per_object
            .iter()
            .map(|(k, v)| (k.clone(), stats_of(v)))
            .collect(),
        gripper: errors(&gripper_pairs),
        segments: SegmentScore {
            reference,
            count: demo.segments.len(),
            expected_count: expected.len(),
            boundary_error_frames_max: boundary,
            labels_correct: correct,
            expected: expected
                .iter()
                .map(|e| SegmentSpan {
                    begin_frame: e.begin_frame,
                    end_frame: e.end_frame,
                    phase: e.phase,
                    master: e.master.clone(),
                    slave: e.slave.clone(),
                })
                .collect(),
        },
        timing_s: timings,
    })
}
