//! Video parsing (paper: human-object interaction grounding, "Video parsing"): the demo is cut
//! at interaction markers, the frames where two entities start or stop touching.
//!
//! Per frame, each entity's mask (objects and the gripper or hand) is back-projected into a
//! cloud and voxel-downsampled. `d = dist(P)` is the minimum point-to-point distance between
//! two clouds (a k-d tree over one, queried with the other); an entity that is not visible
//! gives `d = +∞` for that frame. Markers (paper Eq. of video parsing):
//!
//! ```text
//! t_b = { t | d^{t-1} > ε ∧ d^t < ε },   t_e = { t | d^{t-1} < ε ∧ d^t > ε }
//! ```
//!
//! `d = ε` counts as apart. A pair already within ε at the first frame begins there; one still
//! within ε at the last frame ends there. Each interval `[t_b, t_e]` carries the path length of
//! the hand over it; intervals whose hand path is below γ are dropped ("segments with hand
//! motion trajectory lengths below γ are filtered out"). For object–object intervals this is
//! the hand's motion during that interval, as for hand–object ones: an object moved by the
//! hand into contact keeps its interval, contact changes while the hand rests do not. The
//! hand's position is the recorded gripper pose, else the midpoint of the thumb and index tips
//! (hand demos), else the centroid of its cloud; in the world frame when the camera pose is
//! known, so a moving camera adds no path.
//!
//! A grasp whose ε contact is lost for a while with the fingers still closed on the object (the
//! hand hides it, or its visible side turns away from the fingers) is one contact
//! ([`join_grasp_gaps`]); so is one whose ε contact ends before the fingers open, which
//! lasts to the release ([`hold_to_release`]).
//!
//! As in the paper, the threshold has no hysteresis: a distance hovering around ε (fingers
//! opening next to an object) can give a short re-contact right after a release.
//!
//! **Approach markers.** A held object may be brought to another without touching it (a cup
//! poured into another from above its rim, a watering can over a plant): its interaction with
//! that object is no contact, yet it is what the hand does with the object. For each hold (a
//! hand–object interval) the candidates are the objects seen apart from the held object (at
//! least ε off) when the hold begins, at d₀; ε_a = `approach_extents` times the held object's
//! extent (the largest diagonal of its cloud's bounding box over the demo: "brought next to
//! it"), and a candidate's radius is r = min(ε_a, d₀ / 2): one that starts nearer than 2 ε_a is
//! brought next to the held object when it comes within half its first distance. One the held
//! object starts against (a lid lifted off its pan) is no candidate: in depth noise its first
//! distance is a few millimetres, and noise alone crosses half of that. When the held object
//! has no kept ε interval with any of them in the hold (it is put on or against it, which the ε
//! markers describe; a graze shorter than γ is no such interval), the candidate it comes
//! nearest to, if within its r, gets an interval from the first frame within r (t_b of the
//! marker equation with r for ε) to the end of the hold: what the held object does there until
//! it is let go (a tilt, a pour) is the interaction, even where it moves away again. Objects
//! not seen when the hold begins (contents hidden inside the held object) are no candidates.
//! These intervals pass the γ filter like the others.
//!
//! **Tool sweeps.** A held tool may push several small objects at once towards a region (a
//! brush sweeping crumbs onto a dustpan mark, a spatula pushing pieces into a pan): each small
//! object touches the tool for a while, so the ε markers give one interval per object, yet the
//! hand does one thing — a stroke of the tool into the region. Within a hold of a tool, its
//! kept contacts with other objects are chained into strokes (a contact that begins at most
//! `sweep_join_s` after the stroke so far ends belongs to it). A partner is *moved* by a contact
//! when its cloud's centroid, last seen at or before t_b and first seen at or after t_e, moved
//! more than ε; the others stay put. An object the recording describes as fixed to the world
//! (a mark on the table, a cabinet: [`VideoParser::with_fixed`]) always stays put: the tool and
//! the objects it pushes hide part of it, and the centroid of what is left of it shifts (by
//! 3 cm for a sweep's 20 cm target zone half hidden by the brush). When the tool moved at least two distinct objects in the
//! hold and touched one that stays put, that one is the region the objects are pushed to (the
//! one touched longest over the hold; the latest of a tie): each stroke that moved an object
//! becomes one interval of the tool with the region, from the stroke's first t_b to its last
//! t_e, in place of its per-object intervals. Subtask recognition then reads it as a
//! manipulation whose O_m is the region and whose O_s the tool (the paper's roles of a tool
//! acting towards a target), and the small objects become no subtasks of their own. These
//! intervals pass the γ filter like the others.
//!
//! **Completed contacts.** A held tool's working side may face away from the camera (a brush's
//! bristles), so its visible cloud reaches an object later than the tool does. Once interaction
//! estimation has tracked the tool, the pipeline moves the begin of each of its sweep strokes
//! back over the frames in which the tool's posed model ([`model_cloud_distance`]) is already
//! within ε ([`earlier_begin`]; `ground.rs`, `complete_contact_begins`).
//!
//! Pairs: the hand against every object, and every two objects. The table and the background
//! are ignored by default (everything rests on the table). Object–object contact present from
//! the first frame is scene layout, not an interaction (objects resting on or in each other,
//! such as a lid on its pot): by default such intervals are dropped, which is what the paper's
//! γ filter achieves for its "initial brush-bowl separation"; later contacts of the same pair
//! are kept.

use std::collections::BTreeMap;
use std::path::Path;

use fmimic_shared::geometry::{
    BackProjectionOptions, GeometryError, InstanceMask, KdTree3, PointCloud, back_project_depth,
    voxel_downsample,
};
use nalgebra::{Isometry3, Point3};
use thiserror::Error;

use crate::ingest::{ChannelMap, Frame, FrameReader, IngestError};

/// Parameters of video parsing; ε and γ carry the paper's defaults (implementation details).
#[derive(Debug, Clone, PartialEq)]
pub struct VideoParsingParams {
    /// Contact threshold ε on `dist()`, metres (paper: 2 cm).
    pub epsilon_m: f64,
    /// Minimum hand path length γ of a kept interval, metres (paper: 5 cm).
    pub gamma_m: f64,
    /// Voxel edge of the per-entity clouds, metres.
    pub voxel_size_m: f64,
    /// An entity with fewer back-projected points counts as not visible (`d = +∞`).
    pub min_points: usize,
    /// Mask labels that are not entities of interest.
    pub ignored_entities: Vec<String>,
    /// Mask labels of the demonstrator (robot gripper or human hand); exactly one must be in
    /// the recording.
    pub hand_entities: Vec<String>,
    /// Keep object–object intervals that begin at the first frame.
    pub keep_initial_object_contacts: bool,
    /// Entities are back-projected on a pixel grid about this wide: every k-th pixel of each
    /// row and column, k = image width / this (at least 1). The clouds are voxel-downsampled to
    /// `voxel_size_m` anyway; at 640×480 and 0.7 m a pixel spans about 1.2 mm, so every
    /// second pixel (2.4 mm) keeps every 5 mm voxel filled at a quarter of the cost.
    pub sampling_width_px: usize,
    /// Grasp markers from the gripper opening (see [`grip_markers`]): the fingers count as
    /// closed on the object within this of their narrowest opening over the interval, metres.
    /// `None` keeps the ε markers as they are.
    pub grip_tolerance_m: Option<f64>,
    /// ε_a of the approach markers in extents of the held object (see the module docs);
    /// `None` finds none.
    pub approach_extents: Option<f64>,
    /// Tool sweeps (see the module docs): a tool's contact that begins at most this long after
    /// the stroke so far ends, seconds, belongs to the same stroke; `None` finds no sweeps.
    pub sweep_join_s: Option<f64>,
}

impl Default for VideoParsingParams {
    fn default() -> Self {
        Self {
            epsilon_m: 0.02,
            gamma_m: 0.05,
            voxel_size_m: 0.005,
            min_points: 5,
            ignored_entities: vec!["background".into(), "table".into()],
            hand_entities: vec!["gripper".into(), "hand".into()],
            keep_initial_object_contacts: false,
            sampling_width_px: 320,
            grip_tolerance_m: Some(0.002),
            approach_extents: Some(1.0),
            sweep_join_s: Some(0.3),
        }
    }
}

impl VideoParsingParams {
    /// The back-projection stride for images `width_px` wide.
    pub fn pixel_stride(&self, width_px: usize) -> usize {
        (width_px / self.sampling_width_px.max(1)).max(1)
    }
}

/// One interaction: entities `a < b` (names, as the mask labels give them) within ε from
/// `begin_frame` (t_b) until `end_frame` (t_e, the first frame apart, or the last frame).
#[derive(Debug, Clone, PartialEq)]
pub struct ContactInterval {
    pub a: String,
    pub b: String,
    pub begin_frame: u64,
    pub end_frame: u64,
    /// Path length of the hand from `begin_frame` to `end_frame`, metres.
    pub hand_path_m: f64,
    /// A tool sweep's small objects (see the module docs), sorted; empty for other intervals.
    pub gathered: Vec<String>,
}

#[derive(Debug, Error)]
pub enum VideoParsingError {
    #[error(transparent)]
    Ingest(#[from] IngestError),
    #[error("frame {frame}: {source}")]
    Geometry {
        frame: u64,
        #[source]
        source: GeometryError,
    },
    #[error("frame {frame} has no instance mask")]
    NoMask { frame: u64 },
    #[error("frame {frame} does not follow frame {previous}")]
    FrameOrder { frame: u64, previous: u64 },
    #[error("mask labels name {found} demonstrators ({names:?}); expected one of {expected:?}")]
    Demonstrator {
        found: usize,
        names: Vec<String>,
        expected: Vec<String>,
    },
    #[error("parameter {name} = {value}: expected {expected}")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        expected: &'static str,
    },
    #[error("the recording has no frames")]
    NoFrames,
    #[error(
        "frame {frame}: {distances} distances for {pairs} pairs (or not one extent and centroid for each of {entities} entities)"
    )]
    MeasurementShape {
        frame: u64,
        distances: usize,
        pairs: usize,
        entities: usize,
    },
}

/// Frame ranges `[t_b, t_e]` (sequence indices) where `d < ε`, per the marker equation. A run
/// in contact at index 0 begins at 0; one in contact at the end ends at the last index.
pub fn contact_markers(distances_m: &[f64], epsilon_m: f64) -> Vec<(usize, usize)> {
    let in_contact = |d: f64| d < epsilon_m;
    let mut intervals = Vec::new();
    let mut begin = None;
    for (t, &d) in distances_m.iter().enumerate() {
        match (begin, in_contact(d)) {
            // t_b: d^{t-1} > ε ∧ d^t < ε (or already in contact at t = 0).
            (None, true) => begin = Some(t),
            // t_e: d^{t-1} < ε ∧ d^t > ε.
            (Some(t_b), false) => {
                intervals.push((t_b, t));
                begin = None;
            }
            _ => {}
        }
    }
    if let Some(t_b) = begin {
        intervals.push((t_b, distances_m.len() - 1));
    }
    intervals
}

/// Grasp markers from the gripper opening `openings` (metres per frame, `None` unknown) within
/// the ε markers `[t_b, t_e]` of a hand–object pair. The ε threshold fires while the open
/// fingers are lowered around the object (dist() is 3–17 mm for about half a second before
/// they touch) and stays on while the opened fingers leave it; the fingers themselves tell when
/// they hold it. With w the narrowest opening over the interval:
///
/// - when the fingers were open at t_b (wider than w + `tolerance_m`), t_b moves on to the
///   first frame they are within `tolerance_m` of w (closed on the object);
/// - t_e moves back to the first frame after that at which they open wider than w +
///   `tolerance_m` again (the release), if that comes before t_e.
///
/// A contact made with closed fingers (a push) keeps its ε markers, as does one without a
/// known opening. Returns the (possibly narrowed) markers, `t_b ≤ t_e`.
pub fn grip_markers(
    openings: &[Option<f64>],
    t_b: usize,
    t_e: usize,
    tolerance_m: f64,
) -> (usize, usize) {
    let known = || {
        (t_b..=t_e.min(openings.len().saturating_sub(1)))
            .filter_map(|t| openings.get(t).copied().flatten().map(|w| (t, w)))
    };
    let Some(narrowest) = known().map(|(_, w)| w).min_by(f64::total_cmp) else {
        return (t_b, t_e);
    };
    let closed = |w: f64| w <= narrowest + tolerance_m;
    let begin = match known().next() {
        Some((_, w)) if !closed(w) => known().find(|(_, w)| closed(*w)).map_or(t_b, |(t, _)| t),
        _ => t_b,
    };
    let end = known()
        .find(|(t, w)| *t > begin && !closed(*w))
        .map_or(t_e, |(t, _)| t.min(t_e));
    (begin, end.max(begin))
}

/// Whether the fingers closed on the object in the hand–object interval `[t_b, t_e]`: with w
/// their narrowest opening over it, they were open wider than w + `tolerance_m` at some frame
/// from the start of the approach (the run of frames up to t_b in which the pair is within
/// `near_m`, `distances_m`) to t_b. Fingers open as the ε contact begins close on it; so do
/// fingers that closed as the hand came within ε (a held peg's grip block hides in the
/// fingers, and the visible shaft below stays 2 cm off). Fingers closed all the way in (a
/// push) did not, nor did any without a known opening.
pub fn closes_on(
    distances_m: &[f64],
    openings: &[Option<f64>],
    (t_b, t_e): (usize, usize),
    tolerance_m: f64,
    near_m: f64,
) -> bool {
    let known = |range: std::ops::RangeInclusive<usize>| {
        range.filter_map(|t| openings.get(t).copied().flatten())
    };
    let narrowest = known(t_b..=t_e).fold(f64::INFINITY, f64::min);
    let mut approach = t_b;
    while approach > 0 && distances_m.get(approach - 1).is_some_and(|d| *d < near_m) {
        approach -= 1;
    }
    known(approach..=t_b).any(|w| w > narrowest + tolerance_m)
}

/// Hand–object markers `[t_b, t_e]` (in order, ε markers) with the gaps of a grasp joined:
/// when the fingers closed on the object in the first interval (`grasped(t_b, t_e)`, see
/// [`closes_on`]) and stayed closed to the next one (every known opening from the first
/// interval's end to the next t_b within `tolerance_m` of their narrowest over it), the
/// object never left the hand — the hand hid it, or its visible side turned away from the
/// fingers. A push with closed fingers, and fingers that open between, keep their intervals.
pub fn join_grasp_gaps(
    markers: &[(usize, usize)],
    openings: &[Option<f64>],
    tolerance_m: f64,
    grasped: impl Fn(usize, usize) -> bool,
) -> Vec<(usize, usize)> {
    let known = |range: std::ops::Range<usize>| -> Vec<f64> {
        range
            .filter_map(|t| openings.get(t).copied().flatten())
            .collect()
    };
    let mut out: Vec<(usize, usize)> = Vec::with_capacity(markers.len());
    for &(t_b, t_e) in markers {
        if let Some(last) = out.last_mut() {
            let (b, e) = *last;
            let narrowest = known(b..e).iter().copied().fold(f64::INFINITY, f64::min);
            let gap = known(e.saturating_sub(1)..t_b + 1);
            let closed = !gap.is_empty() && gap.iter().all(|w| *w <= narrowest + tolerance_m);
            if closed && grasped(b, e) {
                last.1 = t_e;
                continue;
            }
        }
        out.push((t_b, t_e));
    }
    out
}

/// Hand–object markers `[t_b, t_e]` (in order) whose grasp outlasts its ε contact: when the
/// fingers closed on the object in an interval (`grasped(t_b, t_e)`, and `closed_on(t)` at the
/// first frame t they are within `tolerance_m` of their narrowest opening w over it: the object
/// is the one they closed on, not one they passed near), were stopped by it (w wider than
/// `tolerance_m`: fingers that close on nothing shut) and are still closed at its t_e, the
/// object is still in the hand; the hand hides the part it holds (a drawer pulled by its
/// handle shows only its front, 4 cm behind the fingers). t_e moves on to the release, the
/// first frame the fingers open wider than w + `tolerance_m` (the same frame [`grip_markers`]
/// ends a grasp at), or to the last frame when they never do, though not past the next
/// interval's t_b. A push with closed fingers, and fingers that opened before t_e, keep their
/// markers.
pub fn hold_to_release(
    markers: &[(usize, usize)],
    openings: &[Option<f64>],
    tolerance_m: f64,
    grasped: impl Fn(usize, usize) -> bool,
    closed_on: impl Fn(usize) -> bool,
) -> Vec<(usize, usize)> {
    let known = |range: std::ops::Range<usize>| {
        range.filter_map(|t| openings.get(t).copied().flatten().map(|w| (t, w)))
    };
    let mut out = markers.to_vec();
    for k in 0..out.len() {
        let (t_b, t_e) = out[k];
        let last = out
            .get(k + 1)
            .map_or(openings.len().saturating_sub(1), |next| next.0);
        let narrowest = known(t_b..t_e + 1)
            .map(|(_, w)| w)
            .fold(f64::INFINITY, f64::min);
        let closed = |w: f64| w <= narrowest + tolerance_m;
        let held_at_end = openings.get(t_e).copied().flatten().is_some_and(closed);
        let closed_on_it = known(t_b..t_e + 1)
            .find(|(_, w)| closed(*w))
            .is_some_and(|(t, _)| closed_on(t));
        if last <= t_e
            || !held_at_end
            || narrowest <= tolerance_m
            || !grasped(t_b, t_e)
            || !closed_on_it
        {
            continue;
        }
        out[k].1 = known(t_e + 1..last + 1)
            .find(|(_, w)| !closed(*w))
            .map_or(last, |(t, _)| t);
    }
    out
}

/// The approach to an object in which closing fingers still grasp it ([`closes_on`]): within
/// this many ε of it.
const APPROACH_EPSILONS: f64 = 2.0;

/// The approach marker of one hold `[h_b, h_e]` (sequence indices) of an object against another
/// object, from their distances `distances_m`: the first index in the hold within r =
/// min(`radius_m`, d₀ / 2), d₀ the distance as the hold begins (the other object must be
/// seen then). r is ε_a for an object seen at least 2 ε_a off; one that starts nearer (two cups
/// on a table 0.9 extents apart) is brought next to the held one when it comes within half its
/// first distance, and one the held object starts against (a lid lifted off its pan) never is.
/// r is continuous in d₀, so two measurements of the same scene agree on the marker even
/// where d₀ lies near ε_a. Returns `(t_b, the nearest distance in the hold)`.
pub fn approach_marker(
    distances_m: &[f64],
    hold: (usize, usize),
    radius_m: f64,
) -> Option<(usize, f64)> {
    let (h_b, h_e) = hold;
    let d = distances_m.get(h_b..=h_e.min(distances_m.len().checked_sub(1)?))?;
    let d0 = *d.first()?;
    if !d0.is_finite() {
        return None;
    }
    let radius_m = radius_m.min(d0 / 2.0);
    let t_b = d.iter().position(|&x| x < radius_m)?;
    let nearest = d.iter().copied().fold(f64::INFINITY, f64::min);
    Some((h_b + t_b, nearest))
}

/// Length of the polyline through the known positions from index `from` to `to` (inclusive);
/// unknown positions (`None`) are skipped.
pub fn path_length(positions: &[Option<Point3<f64>>], from: usize, to: usize) -> f64 {
    let mut length = 0.0;
    let mut last: Option<Point3<f64>> = None;
    for p in positions
        .iter()
        .take(to.saturating_add(1))
        .skip(from)
        .flatten()
    {
        if let Some(q) = last {
            length += (p - q).norm();
        }
        last = Some(*p);
    }
    length
}

/// A kept contact of a held tool with another object in one hold: the partner (an entity
/// index), its markers `[t_b, t_e]` (sequence indices) and whether it moved the partner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ToolContact {
    pub partner: usize,
    pub t_b: usize,
    pub t_e: usize,
    pub moved: bool,
}

/// The sweeps of one hold (see the module docs): `None` unless the tool moved at least two
/// distinct objects and touched one that stays put; else the region and, per stroke that moved
/// an object, its span `[t_b, t_e]` and the indices into `contacts` it replaces. `join` is the
/// longest gap (in sequence indices) between a stroke's end and a contact that continues it.
pub fn tool_sweeps(contacts: &[ToolContact], join: usize) -> Option<(usize, Vec<Sweep>)> {
    let mut moved: Vec<usize> = contacts
        .iter()
        .filter(|c| c.moved)
        .map(|c| c.partner)
        .collect();
    moved.sort_unstable();
    moved.dedup();
    if moved.len() < 2 {
        return None;
    }
    // The region: touched and never moved, the longest in contact (the latest of a tie).
    let mut touched: BTreeMap<usize, (usize, usize)> = BTreeMap::new();
    for c in contacts.iter().filter(|c| !moved.contains(&c.partner)) {
        let e = touched.entry(c.partner).or_default();
        e.0 += c.t_e - c.t_b;
        e.1 = e.1.max(c.t_e);
    }
    let region = touched
        .into_iter()
        .max_by_key(|&(_, (frames, last))| (frames, last))
        .map(|(partner, _)| partner)?;
    let mut order: Vec<usize> = (0..contacts.len()).collect();
    order.sort_by_key(|&i| (contacts[i].t_b, contacts[i].t_e));
    let mut strokes: Vec<Sweep> = Vec::new();
    for i in order {
        let c = contacts[i];
        match strokes.last_mut() {
            Some(s) if c.t_b <= s.t_e + join => {
                s.t_e = s.t_e.max(c.t_e);
                s.contacts.push(i);
            }
            _ => strokes.push(Sweep {
                t_b: c.t_b,
                t_e: c.t_e,
                contacts: vec![i],
            }),
        }
    }
    strokes.retain(|s| s.contacts.iter().any(|&i| contacts[i].moved));
    Some((region, strokes))
}

/// One stroke of a tool sweep: its span (sequence indices) and the contacts it replaces.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Sweep {
    pub t_b: usize,
    pub t_e: usize,
    pub contacts: Vec<usize>,
}

/// How far an entity's centroid moved over `[t_b, t_e]`: from the last position known at or
/// before t_b to the first known at or after t_e (`None` when either is unknown).
pub fn displacement(positions: &[Option<Point3<f64>>], t_b: usize, t_e: usize) -> Option<f64> {
    let before = positions
        .get(..=t_b.min(positions.len().checked_sub(1)?))?
        .iter()
        .rev()
        .find_map(|p| *p)?;
    let after = positions.get(t_e..)?.iter().find_map(|p| *p)?;
    Some((after - before).norm())
}

/// `dist()`: the minimum point-to-point distance between two clouds, `+∞` if either is empty.
pub fn cloud_distance(tree_a: Option<&KdTree3>, points_b: &[Point3<f64>]) -> f64 {
    let Some(tree) = tree_a else {
        return f64::INFINITY;
    };
    points_b
        .iter()
        .map(|p| tree.nearest(p).distance_sq)
        .fold(f64::INFINITY, f64::min)
        .sqrt()
}

#[derive(Debug, Clone)]
struct Pair {
    /// Indices into the entity list, ordered so that the names are `a < b`.
    a: usize,
    b: usize,
    involves_hand: bool,
    distances_m: Vec<f64>,
}

/// `dist()` of a registered object model and a cloud: the model's surface sample in a k-d tree
/// of the object frame (`model_tree`), queried with the cloud brought into that frame by the
/// object's pose. `+∞` when the cloud is empty.
pub fn model_cloud_distance(
    model_tree: &KdTree3,
    camera_from_object: &Isometry3<f64>,
    points_in_camera: &[Point3<f64>],
) -> f64 {
    let object_from_camera = camera_from_object.inverse();
    points_in_camera
        .iter()
        .map(|p| model_tree.nearest(&(object_from_camera * p)).distance_sq)
        .fold(f64::INFINITY, f64::min)
        .sqrt()
}

/// A contact's begin t_b moved back over the frames just before it in which `in_contact` holds,
/// down to `floor` at the earliest (both frame indices): the first frame of the run of contact
/// frames that ends at t_b.
pub fn earlier_begin(begin: u64, floor: u64, mut in_contact: impl FnMut(u64) -> bool) -> u64 {
    let mut t_b = begin;
    while t_b > floor && in_contact(t_b - 1) {
        t_b -= 1;
    }
    t_b
}

/// What video parsing takes from one frame ([`VideoParser::push_measurement`]).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameMeasurement {
    /// The frame's index in the recording.
    pub index: u64,
    pub log_time_ns: u64,
    /// `dist()` of every pair, in the order of [`VideoParser::pairs`], metres (`+∞`: one of
    /// the two is not seen).
    pub distances_m: Vec<f64>,
    /// Per entity: the diagonal of its cloud's bounding box, metres (0 when not seen).
    pub extents_m: Vec<f64>,
    /// Per entity: its cloud's centroid (world frame when the camera pose is known).
    pub centroids: Vec<Option<Point3<f64>>>,
    /// The hand position (gripper pose, grasp point or hand centroid), same frame.
    pub hand_position: Option<Point3<f64>>,
    /// The gripper opening (width channel, or thumb-tip to index-tip), metres.
    pub opening_m: Option<f64>,
}

/// Video parsing over a stream of frames: [`VideoParser::push`] each frame, then
/// [`VideoParser::finish`].
#[derive(Debug, Clone)]
pub struct VideoParser {
    params: VideoParsingParams,
    /// (mask id, name) of each entity of interest; the hand first.
    entities: Vec<(u16, String)>,
    pairs: Vec<Pair>,
    frame_indices: Vec<u64>,
    /// Hand position per frame (world frame when the camera pose is known).
    hand_positions: Vec<Option<Point3<f64>>>,
    /// Gripper opening per frame: the width channel, else the thumb-tip to index-tip distance.
    openings: Vec<Option<f64>>,
    /// Per entity: the largest bounding-box diagonal of its cloud so far (m).
    extents_m: Vec<f64>,
    /// Per entity, per frame: its cloud's centroid (world frame when the camera pose is known).
    centroids: Vec<Vec<Option<Point3<f64>>>>,
    /// Log time of each frame, nanoseconds.
    times_ns: Vec<u64>,
    /// Per entity: fixed to the world (never moved by a contact, see the module docs).
    fixed: Vec<bool>,
}

impl VideoParser {
    /// Sets up the entities and pairs from the mask labels (id → name).
    pub fn new(
        mask_labels: &BTreeMap<u16, String>,
        params: VideoParsingParams,
    ) -> Result<Self, VideoParsingError> {
        let positive = |name, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(VideoParsingError::InvalidParameter {
                    name,
                    value,
                    expected: "a finite, positive length in metres",
                })
            }
        };
        positive("epsilon_m", params.epsilon_m)?;
        positive("voxel_size_m", params.voxel_size_m)?;
        if !(params.gamma_m.is_finite() && params.gamma_m >= 0.0) {
            return Err(VideoParsingError::InvalidParameter {
                name: "gamma_m",
                value: params.gamma_m,
                expected: "a finite, non-negative length in metres",
            });
        }
        if let Some(join) = params.sweep_join_s
            && !(join.is_finite() && join >= 0.0)
        {
            return Err(VideoParsingError::InvalidParameter {
                name: "sweep_join_s",
                value: join,
                expected: "a finite, non-negative time in seconds",
            });
        }
        let hands: Vec<(u16, String)> = mask_labels
            .iter()
            .filter(|(_, name)| params.hand_entities.contains(name))
            .map(|(&id, name)| (id, name.clone()))
            .collect();
        let [hand] = hands.as_slice() else {
            return Err(VideoParsingError::Demonstrator {
                found: hands.len(),
                names: hands.into_iter().map(|(_, n)| n).collect(),
                expected: params.hand_entities.clone(),
            });
        };
        let mut entities = vec![hand.clone()];
        entities.extend(
            mask_labels
                .iter()
                .filter(|(_, name)| {
                    !params.ignored_entities.contains(name) && !params.hand_entities.contains(name)
                })
                .map(|(&id, name)| (id, name.clone())),
        );
        let mut pairs = Vec::new();
        for i in 0..entities.len() {
            for j in i + 1..entities.len() {
                let (a, b) = if entities[i].1 <= entities[j].1 {
                    (i, j)
                } else {
                    (j, i)
                };
                pairs.push(Pair {
                    a,
                    b,
                    involves_hand: i == 0,
                    distances_m: Vec::new(),
                });
            }
        }
        Ok(Self {
            params,
            pairs,
            frame_indices: Vec::new(),
            hand_positions: Vec::new(),
            openings: Vec::new(),
            extents_m: vec![0.0; entities.len()],
            centroids: vec![Vec::new(); entities.len()],
            times_ns: Vec::new(),
            fixed: vec![false; entities.len()],
            entities,
        })
    }

    /// Marks the entities named by `fixed` (objects whose joint is `fixed`) as fixed to the
    /// world: a tool's contact never moves them.
    pub fn with_fixed<'a>(mut self, fixed: impl IntoIterator<Item = &'a str>) -> Self {
        for name in fixed {
            for (k, (_, entity)) in self.entities.iter().enumerate() {
                if entity == name {
                    self.fixed[k] = true;
                }
            }
        }
        self
    }

    /// The entity names of interest, the hand first.
    pub fn entity_names(&self) -> impl Iterator<Item = &str> {
        self.entities.iter().map(|(_, name)| name.as_str())
    }

    /// `dist()` per frame of every pair `(a, b)` pushed so far (`+∞`: one is not visible).
    pub fn pair_distances(&self) -> impl Iterator<Item = (&str, &str, &[f64])> {
        self.pairs.iter().map(|p| {
            (
                self.entities[p.a].1.as_str(),
                self.entities[p.b].1.as_str(),
                p.distances_m.as_slice(),
            )
        })
    }

    /// The pairs `(a, b)` whose distances a [`FrameMeasurement`] lists, in its order (entity
    /// indices into [`VideoParser::entity_names`], named `a < b`).
    pub fn pairs(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.pairs.iter().map(|p| (p.a, p.b))
    }

    /// Adds one frame: back-projects every entity and records the pair distances and the hand
    /// position.
    pub fn push(&mut self, frame: &Frame) -> Result<(), VideoParsingError> {
        if let Some(&previous) = self.frame_indices.last()
            && frame.index <= previous
        {
            return Err(VideoParsingError::FrameOrder {
                frame: frame.index,
                previous,
            });
        }
        let measurement = self.measure(frame)?;
        self.push_measurement(measurement)
    }

    /// What video parsing measures in one frame of a recording: the entities' clouds from
    /// their masks, `dist()` of every pair, the hand position and the gripper opening.
    fn measure(&self, frame: &Frame) -> Result<FrameMeasurement, VideoParsingError> {
        let geometry = |source| VideoParsingError::Geometry {
            frame: frame.index,
            source,
        };
        let mask = frame
            .mask
            .as_deref()
            .ok_or(VideoParsingError::NoMask { frame: frame.index })?;
        let depth = frame.depth.as_image();
        // An entity's cloud from its mask, back-projected on every `stride`-th pixel.
        let cloud_of = |mask_id: u16, stride: usize| -> Result<PointCloud, VideoParsingError> {
            let options = BackProjectionOptions {
                stride,
                mask: Some(InstanceMask {
                    labels: mask,
                    label: mask_id,
                }),
            };
            let points = back_project_depth(&frame.intrinsics, depth, &options)
                .map_err(geometry)?
                .points_in_camera;
            if points.len() < self.params.min_points {
                Ok(PointCloud::default())
            } else {
                voxel_downsample(&PointCloud::new(points), self.params.voxel_size_m)
                    .map_err(geometry)
            }
        };
        let stride = self.params.pixel_stride(frame.intrinsics.width);
        let clouds = self
            .entities
            .iter()
            .map(|(mask_id, _)| cloud_of(*mask_id, stride))
            .collect::<Result<Vec<_>, _>>()?;
        let extents_m = clouds
            .iter()
            .map(|c| c.bounds().map_or(0.0, |(lo, hi)| (hi - lo).norm()))
            .collect();
        // A k-d tree per cloud (none for an empty one).
        let trees_of = |clouds: &[PointCloud]| {
            clouds
                .iter()
                .map(|c| (!c.is_empty()).then(|| KdTree3::new(&c.points)).transpose())
                .collect::<Result<Vec<_>, _>>()
                .map_err(geometry)
        };
        let trees = trees_of(&clouds)?;
        // Query the smaller cloud against the larger one's tree.
        let pair_distance = |clouds: &[PointCloud], trees: &[Option<KdTree3>], pair: &Pair| {
            let (tree, query) = if clouds[pair.a].len() >= clouds[pair.b].len() {
                (pair.a, pair.b)
            } else {
                (pair.b, pair.a)
            };
            cloud_distance(trees[tree].as_ref(), &clouds[query].points)
        };
        let mut distances_m: Vec<f64> = self
            .pairs
            .iter()
            .map(|pair| pair_distance(&clouds, &trees, pair))
            .collect();
        // Near ε the markers hang on a few millimetres, and a sparser cloud's nearest points
        // lie farther apart: a fruit put on its plate at 640 × 480 touched 2 frames later on
        // every second pixel than on every pixel. A pair within a voxel of ε is measured
        // again from every pixel, so that the markers do not depend on the sampling.
        if stride > 1 {
            let band = self.params.voxel_size_m;
            let near_epsilon: Vec<usize> = (0..self.pairs.len())
                .filter(|&k| (distances_m[k] - self.params.epsilon_m).abs() <= band)
                .collect();
            if !near_epsilon.is_empty() {
                let mut full: Vec<Option<PointCloud>> = vec![None; self.entities.len()];
                for &k in &near_epsilon {
                    let pair = &self.pairs[k];
                    for e in [pair.a, pair.b] {
                        if full[e].is_none() {
                            full[e] = Some(cloud_of(self.entities[e].0, 1)?);
                        }
                    }
                }
                let full: Vec<PointCloud> =
                    full.into_iter().map(Option::unwrap_or_default).collect();
                let full_trees = trees_of(&full)?;
                for &k in &near_epsilon {
                    distances_m[k] = pair_distance(&full, &full_trees, &self.pairs[k]);
                }
            }
        }
        let to_world = |p: Point3<f64>| match &frame.world_from_camera {
            Some(world_from_camera) => world_from_camera * p,
            None => p,
        };
        // Hand position: the recorded gripper pose, else the grasp point between thumb and
        // index tips, else the centroid of the hand's cloud.
        let hand_in_camera = frame
            .camera_from_gripper
            .map(|camera_from_gripper| Point3::from(camera_from_gripper.translation.vector))
            .or_else(|| {
                let keypoints = frame.hand_keypoints_in_camera.as_ref()?;
                let (thumb, index) = (keypoints.get(4)?, keypoints.get(8)?);
                Some(nalgebra::center(thumb, index))
            })
            .or_else(|| clouds[0].centroid());
        let opening_m = frame.gripper_width_m.or_else(|| {
            let keypoints = frame.hand_keypoints_in_camera.as_ref()?;
            Some((keypoints.get(4)? - keypoints.get(8)?).norm())
        });
        Ok(FrameMeasurement {
            index: frame.index,
            log_time_ns: frame.log_time_ns,
            distances_m,
            extents_m,
            centroids: clouds.iter().map(|c| c.centroid().map(to_world)).collect(),
            hand_position: hand_in_camera.map(to_world),
            opening_m,
        })
    }

    /// Adds one frame's measurement (from a recording's clouds, [`VideoParser::push`], or from
    /// another source of the same quantities, such as a sim's true geometry).
    pub fn push_measurement(&mut self, m: FrameMeasurement) -> Result<(), VideoParsingError> {
        if let Some(&previous) = self.frame_indices.last()
            && m.index <= previous
        {
            return Err(VideoParsingError::FrameOrder {
                frame: m.index,
                previous,
            });
        }
        let (pairs, entities) = (self.pairs.len(), self.entities.len());
        if m.distances_m.len() != pairs
            || m.extents_m.len() != entities
            || m.centroids.len() != entities
        {
            return Err(VideoParsingError::MeasurementShape {
                frame: m.index,
                distances: m.distances_m.len(),
                pairs,
                entities,
            });
        }
        for (extent, e) in self.extents_m.iter_mut().zip(&m.extents_m) {
            *extent = extent.max(*e);
        }
        for (pair, d) in self.pairs.iter_mut().zip(m.distances_m) {
            pair.distances_m.push(d);
        }
        self.hand_positions.push(m.hand_position);
        for (track, c) in self.centroids.iter_mut().zip(m.centroids) {
            track.push(c);
        }
        self.times_ns.push(m.log_time_ns);
        self.openings.push(m.opening_m.filter(|w| w.is_finite()));
        self.frame_indices.push(m.index);
        Ok(())
    }

    /// How many frame periods (the recording's mean) fit in `seconds`, rounded up; 0 for a
    /// recording of one frame or without times.
    fn frames_within(&self, seconds: f64) -> usize {
        let (Some(first), Some(last)) = (self.times_ns.first(), self.times_ns.last()) else {
            return 0;
        };
        let n = self.times_ns.len();
        if n < 2 || last <= first {
            return 0;
        }
        let period_s = (last - first) as f64 * 1e-9 / (n - 1) as f64;
        (seconds / period_s).ceil().max(0.0) as usize
    }

    /// The kept contact intervals, sorted by begin frame (then end, then names).
    pub fn finish(self) -> Result<Vec<ContactInterval>, VideoParsingError> {
        if self.frame_indices.is_empty() {
            return Err(VideoParsingError::NoFrames);
        }
        let mut intervals = Vec::new();
        // Holds: (held entity, t_b, t_e) of the kept hand–object intervals, sequence indices.
        let mut holds: Vec<(usize, usize, usize)> = Vec::new();
        // Kept object–object contacts: (a, b, t_b, t_e), and the index of each's interval.
        let mut contacts: Vec<(usize, usize, usize, usize)> = Vec::new();
        let mut contact_intervals: Vec<usize> = Vec::new();
        let interval = |pair: &Pair, t_b: usize, t_e: usize, hand_path_m: f64| ContactInterval {
            a: self.entities[pair.a].1.clone(),
            b: self.entities[pair.b].1.clone(),
            begin_frame: self.frame_indices[t_b],
            end_frame: self.frame_indices[t_e],
            hand_path_m,
            gathered: Vec::new(),
        };
        // Per frame, the object nearest the hand (within ε), which closing fingers close on.
        let nearest_to_hand: Vec<Option<usize>> = (0..self.frame_indices.len())
            .map(|t| {
                let d = |p: &Pair| p.distances_m.get(t).copied().unwrap_or(f64::INFINITY);
                self.pairs
                    .iter()
                    .filter(|p| p.involves_hand && d(p) < self.params.epsilon_m)
                    .min_by(|x, y| d(x).total_cmp(&d(y)))
                    .map(|p| p.a.max(p.b))
            })
            .collect();
        for pair in &self.pairs {
            let mut markers = contact_markers(&pair.distances_m, self.params.epsilon_m);
            if pair.involves_hand
                && let Some(tolerance) = self.params.grip_tolerance_m
            {
                let near_m = APPROACH_EPSILONS * self.params.epsilon_m;
                let grasped = |t_b: usize, t_e: usize| {
                    closes_on(
                        &pair.distances_m,
                        &self.openings,
                        (t_b, t_e),
                        tolerance,
                        near_m,
                    )
                };
                markers = join_grasp_gaps(&markers, &self.openings, tolerance, grasped);
                // The object the fingers closed on is the nearest to the hand then.
                let held = pair.a.max(pair.b);
                markers = hold_to_release(&markers, &self.openings, tolerance, grasped, |t| {
                    nearest_to_hand.get(t).copied().flatten() == Some(held)
                });
            }
            for (t_b, t_e) in markers {
                if !pair.involves_hand && t_b == 0 && !self.params.keep_initial_object_contacts {
                    continue;
                }
                let hand_path_m = path_length(&self.hand_positions, t_b, t_e);
                if hand_path_m < self.params.gamma_m {
                    continue;
                }
                let (t_b, t_e) = match self.params.grip_tolerance_m {
                    Some(tolerance) if pair.involves_hand => {
                        grip_markers(&self.openings, t_b, t_e, tolerance)
                    }
                    _ => (t_b, t_e),
                };
                if pair.involves_hand {
                    // The hand is entity 0: the other one is held.
                    holds.push((pair.a.max(pair.b), t_b, t_e));
                } else {
                    contacts.push((pair.a, pair.b, t_b, t_e));
                    contact_intervals.push(intervals.len());
                }
                intervals.push(interval(pair, t_b, t_e, hand_path_m));
            }
        }
        if let Some(extents) = self.params.approach_extents {
            for &(held, h_b, h_e) in &holds {
                let radius = extents * self.extents_m[held];
                let other_held = |e: usize| {
                    holds
                        .iter()
                        .any(|&(o, b, t)| o == e && b <= h_e && t >= h_b)
                };
                // The candidates: objects seen apart from it (at least ε off) as the hold begins.
                let candidates: Vec<&Pair> = self
                    .pairs
                    .iter()
                    .filter(|p| !p.involves_hand && (p.a == held || p.b == held))
                    .filter(|p| !other_held(if p.a == held { p.b } else { p.a }))
                    .filter(|p| {
                        p.distances_m
                            .get(h_b)
                            .is_some_and(|d0| d0.is_finite() && *d0 >= self.params.epsilon_m)
                    })
                    .collect();
                // Put on or against one of them: the ε markers describe it.
                let touches = |p: &Pair| {
                    contacts
                        .iter()
                        .any(|&(a, b, t_b, t_e)| (a, b) == (p.a, p.b) && t_b <= h_e && t_e >= h_b)
                };
                if candidates.iter().any(|p| touches(p)) {
                    continue;
                }
                let nearest = candidates
                    .iter()
                    .filter_map(|p| {
                        approach_marker(&p.distances_m, (h_b, h_e), radius)
                            .map(|(t_b, d)| (*p, t_b, d))
                    })
                    .min_by(|x, y| x.2.total_cmp(&y.2));
                if let Some((pair, t_b, _)) = nearest {
                    let hand_path_m = path_length(&self.hand_positions, t_b, h_e);
                    if hand_path_m >= self.params.gamma_m {
                        intervals.push(interval(pair, t_b, h_e, hand_path_m));
                    }
                }
            }
        }
        if let Some(join_s) = self.params.sweep_join_s {
            let join = self.frames_within(join_s);
            let mut replaced = vec![false; intervals.len()];
            let mut sweeps = Vec::new();
            for &(held, h_b, h_e) in &holds {
                // The tool's kept contacts in this hold, by index into `contacts`.
                let of_hold: Vec<usize> = (0..contacts.len())
                    .filter(|&k| {
                        let (a, b, t_b, t_e) = contacts[k];
                        (a == held || b == held) && t_b <= h_e && t_e >= h_b
                    })
                    .collect();
                let tool_contacts: Vec<ToolContact> = of_hold
                    .iter()
                    .map(|&k| {
                        let (a, b, t_b, t_e) = contacts[k];
                        let partner = if a == held { b } else { a };
                        let moved = !self.fixed[partner]
                            && displacement(&self.centroids[partner], t_b, t_e)
                                .is_some_and(|d| d > self.params.epsilon_m);
                        ToolContact {
                            partner,
                            t_b,
                            t_e,
                            moved,
                        }
                    })
                    .collect();
                let Some((region, strokes)) = tool_sweeps(&tool_contacts, join) else {
                    continue;
                };
                // Every object the tool pushed in this hold (touched, not the region).
                let mut gathered: Vec<String> = tool_contacts
                    .iter()
                    .filter(|c| c.partner != region)
                    .map(|c| self.entities[c.partner].1.clone())
                    .collect();
                gathered.sort();
                gathered.dedup();
                let (a, b) = if self.entities[held].1 <= self.entities[region].1 {
                    (held, region)
                } else {
                    (region, held)
                };
                for stroke in strokes {
                    let hand_path_m = path_length(&self.hand_positions, stroke.t_b, stroke.t_e);
                    if hand_path_m < self.params.gamma_m {
                        continue;
                    }
                    for i in &stroke.contacts {
                        replaced[contact_intervals[of_hold[*i]]] = true;
                    }
                    sweeps.push(ContactInterval {
                        a: self.entities[a].1.clone(),
                        b: self.entities[b].1.clone(),
                        begin_frame: self.frame_indices[stroke.t_b],
                        end_frame: self.frame_indices[stroke.t_e],
                        hand_path_m,
                        gathered: gathered.clone(),
                    });
                }
            }
            let mut kept: Vec<ContactInterval> = intervals
                .into_iter()
                .zip(replaced)
                .filter_map(|(c, r)| (!r).then_some(c))
                .collect();
            kept.extend(sweeps);
            intervals = kept;
        }
        intervals.sort_by(|x, y| {
            (x.begin_frame, x.end_frame, &x.a, &x.b).cmp(&(y.begin_frame, y.end_frame, &y.a, &y.b))
        });
        Ok(intervals)
    }
}

/// The intervals less those between an object and the body it is jointed to (a door and its
/// cabinet, a drawer and its chest; `parent` in the recording's object descriptions). The two
/// touch at the joint throughout, so their contact is structure, not an interaction, as for
/// contacts present from the first frame; but an arm passing in front of the pair hides one of
/// them for a frame (`d = +∞`) and the contact would seem to begin again mid-demo, and the
/// reasoner would then read the pull of a held door as a placement of the door on its cabinet.
///
/// An entity's contact with a body overlapping its contact with a part jointed to that body is
/// dropped too: fingers pressing a button's cap come within ε of the base around it, and a
/// hand on a drawer's handle may come within ε of the chest, but what they act on is the part
/// that moves.
pub fn without_joint_contacts(
    intervals: Vec<ContactInterval>,
    objects: &[crate::ingest::ObjectDescription],
) -> Vec<ContactInterval> {
    let jointed = |part: &str, body: &str| {
        objects
            .iter()
            .any(|o| !o.parent.is_empty() && o.name == part && o.parent == body)
    };
    fn other<'c>(c: &'c ContactInterval, e: &str) -> Option<&'c str> {
        (c.a == e)
            .then_some(c.b.as_str())
            .or_else(|| (c.b == e).then_some(c.a.as_str()))
    }
    // Whether `c` is an entity's contact with a body while it touches a part of that body.
    let on_a_part = |c: &ContactInterval| {
        [(&c.a, &c.b), (&c.b, &c.a)]
            .into_iter()
            .any(|(entity, body)| {
                intervals.iter().any(|d| {
                    d.begin_frame <= c.end_frame
                        && c.begin_frame <= d.end_frame
                        && other(d, entity).is_some_and(|part| jointed(part, body))
                })
            })
    };
    let keep: Vec<bool> = intervals
        .iter()
        .map(|c| !jointed(&c.a, &c.b) && !jointed(&c.b, &c.a) && !on_a_part(c))
        .collect();
    intervals
        .into_iter()
        .zip(keep)
        .filter_map(|(c, k)| k.then_some(c))
        .collect()
}

/// The objects of a recording fixed to the world (joint `fixed`).
pub fn fixed_objects(metadata: &crate::ingest::DemoMetadata) -> impl Iterator<Item = &str> {
    metadata
        .objects
        .iter()
        .filter(|o| o.joint == "fixed")
        .map(|o| o.name.as_str())
}

/// Parses a recorded demo (never reads the ground truth).
pub fn parse_video(
    path: &Path,
    params: VideoParsingParams,
) -> Result<Vec<ContactInterval>, VideoParsingError> {
    let metadata = crate::ingest::read_demo_metadata(path)?;
    let mut parser =
        VideoParser::new(&metadata.mask_labels, params)?.with_fixed(fixed_objects(&metadata));
    for frame in FrameReader::open(path, ChannelMap::default(), false)? {
        parser.push(&frame?)?;
    }
    parser.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ingest::DepthBuffer;
    use approx::assert_relative_eq;

    const EPS: f64 = 0.02;

    #[test]
    fn markers_of_one_contact() {
        let d = [0.10, 0.05, 0.01, 0.0, 0.0, 0.015, 0.03, 0.2];
        assert_eq!(contact_markers(&d, EPS), vec![(2, 6)]);
    }

    #[test]
    fn markers_at_the_ends_of_the_sequence() {
        // In contact from frame 0 and still at the last frame.
        let d = [0.0, 0.0, 0.05, 0.05, 0.01, 0.0];
        assert_eq!(contact_markers(&d, EPS), vec![(0, 2), (4, 5)]);
        assert_eq!(contact_markers(&[0.0; 4], EPS), vec![(0, 3)]);
        assert!(contact_markers(&[], EPS).is_empty());
        assert!(contact_markers(&[0.5; 3], EPS).is_empty());
    }

    #[test]
    fn threshold_and_invisible_frames_count_as_apart() {
        // d = ε is not contact; +∞ (entity not visible) ends a contact.
        let d = [0.05, EPS, 0.0, f64::INFINITY, 0.0, 0.0, EPS];
        assert_eq!(contact_markers(&d, EPS), vec![(2, 3), (4, 6)]);
    }

    #[test]
    fn several_contacts_in_sequence() {
        let d: Vec<f64> = (0..30)
            .map(|t| {
                if (5..10).contains(&t) || (20..25).contains(&t) {
                    0.0
                } else {
                    0.1
                }
            })
            .collect();
        assert_eq!(contact_markers(&d, EPS), vec![(5, 10), (20, 25)]);
    }

    #[test]
    fn grip_markers_follow_the_fingers() {
        let tol = 0.002;
        // Open at 8 cm, closing from frame 3, on the 4 cm object from frame 6 to 14, opening
        // from frame 15; ε markers [2, 18].
        let openings: Vec<Option<f64>> = (0..20)
            .map(|t| {
                Some(match t {
                    0..=2 => 0.08,
                    3..=5 => 0.08 - 0.012 * (t - 2) as f64,
                    6..=14 => 0.0405 - 0.0001 * (t % 2) as f64,
                    _ => 0.05 + 0.01 * (t - 15) as f64,
                })
            })
            .collect();
        assert_eq!(grip_markers(&openings, 2, 18, tol), (6, 15));
        // Held to the end of the recording: the end stays.
        assert_eq!(grip_markers(&openings[..14], 2, 13, tol), (6, 13));
        // A push with closed fingers: both markers stay.
        let closed = vec![Some(0.0); 20];
        assert_eq!(grip_markers(&closed, 4, 12, tol), (4, 12));
        // No opening known (a recording without the channel): unchanged.
        assert_eq!(grip_markers(&[None; 20], 4, 12, tol), (4, 12));
        assert_eq!(grip_markers(&[], 4, 12, tol), (4, 12));
        // Unknown frames are skipped; a release after t_e leaves t_e.
        let mut gaps = openings.clone();
        gaps[6] = None;
        assert_eq!(grip_markers(&gaps, 2, 12, tol), (7, 12));
    }

    #[test]
    fn a_tools_contacts_with_pushed_objects_are_read_as_strokes_into_the_region() {
        let c = |partner, t_b, t_e, moved| ToolContact {
            partner,
            t_b,
            t_e,
            moved,
        };
        // Entity 1 is the region (touched, never moved), 3–6 small objects; two strokes,
        // frames 49–61 and 79–89, the second 18 frames after the first (join: 3 frames).
        let contacts = [
            c(1, 54, 61, false),
            c(1, 83, 89, false),
            c(3, 79, 89, true),
            c(4, 49, 54, false),
            c(5, 49, 60, true),
            c(6, 52, 56, false),
        ];
        let (region, strokes) = tool_sweeps(&contacts, 3).unwrap();
        assert_eq!(region, 1);
        let spans: Vec<(usize, usize)> = strokes.iter().map(|s| (s.t_b, s.t_e)).collect();
        assert_eq!(spans, vec![(49, 61), (79, 89)]);
        // Each stroke replaces all of its contacts, the region's included.
        let mut first = strokes[0].contacts.clone();
        first.sort_unstable();
        assert_eq!(first, vec![0, 3, 4, 5]);
        let mut second = strokes[1].contacts.clone();
        second.sort_unstable();
        assert_eq!(second, vec![1, 2]);
        // One object moved is no sweep (a tool put on one thing, brushing one pan).
        assert!(tool_sweeps(&[c(1, 10, 20, false), c(3, 12, 18, true)], 3).is_none());
        // Objects moved but nothing that stays put: no region, no sweep.
        assert!(tool_sweeps(&[c(3, 10, 20, true), c(4, 12, 18, true)], 3).is_none());
        // A stroke that moved nothing keeps its contacts.
        let (_, strokes) = tool_sweeps(
            &[
                c(1, 5, 8, false),
                c(3, 20, 30, true),
                c(4, 22, 31, true),
                c(1, 28, 32, false),
            ],
            3,
        )
        .unwrap();
        assert_eq!(strokes.len(), 1);
        assert_eq!((strokes[0].t_b, strokes[0].t_e), (20, 32));
    }

    #[test]
    fn displacement_from_the_last_seen_before_to_the_first_seen_after() {
        let p = |x: f64| Some(Point3::new(x, 0.0, 0.0));
        let track = [p(0.0), p(0.01), None, None, p(0.05), p(0.06)];
        // Hidden over [2, 3]: from frame 1 to frame 4.
        assert_relative_eq!(displacement(&track, 2, 3).unwrap(), 0.04, epsilon = 1e-12);
        assert_relative_eq!(displacement(&track, 0, 5).unwrap(), 0.06, epsilon = 1e-12);
        assert!(displacement(&[None, p(0.0)], 0, 1).is_none());
        assert!(displacement(&track, 0, 9).is_none());
        assert!(displacement(&[], 0, 0).is_none());
    }

    #[test]
    fn path_length_skips_unknown_positions() {
        let p = |x: f64| Some(Point3::new(x, 0.0, 0.0));
        let positions = [p(0.0), p(0.1), None, p(0.4), p(0.4), p(1.0)];
        assert_relative_eq!(path_length(&positions, 0, 5), 1.0);
        assert_relative_eq!(path_length(&positions, 1, 3), 0.3);
        assert_relative_eq!(path_length(&positions, 3, 4), 0.0);
        assert_relative_eq!(path_length(&positions, 4, 99), 0.6);
    }

    #[test]
    fn cloud_distance_is_the_closest_pair() {
        let a = [Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)];
        let b = [Point3::new(1.0, 0.3, 0.0), Point3::new(5.0, 0.0, 0.0)];
        let tree = KdTree3::new(&a).unwrap();
        assert_relative_eq!(cloud_distance(Some(&tree), &b), 0.3, epsilon = 1e-12);
        assert_eq!(cloud_distance(None, &b), f64::INFINITY);
        assert_eq!(cloud_distance(Some(&tree), &[]), f64::INFINITY);
    }

    #[test]
    fn model_cloud_distance_poses_the_model() {
        // A model point at the object origin; the object 1 m along camera x, turned a quarter
        // about z: a camera point at (1, 0.3, 0) is 0.3 m from it.
        let tree = KdTree3::new(&[Point3::origin(), Point3::new(0.0, 2.0, 0.0)]).unwrap();
        let pose = Isometry3::new(
            nalgebra::Vector3::x(),
            nalgebra::Vector3::z() * std::f64::consts::FRAC_PI_2,
        );
        let cloud = [Point3::new(1.0, 0.3, 0.0), Point3::new(9.0, 0.0, 0.0)];
        assert_relative_eq!(
            model_cloud_distance(&tree, &pose, &cloud),
            0.3,
            epsilon = 1e-12
        );
        // The model's second point lies at camera (-1, 0, 0).
        assert_relative_eq!(
            model_cloud_distance(&tree, &pose, &[Point3::new(-1.0, 0.0, 0.1)]),
            0.1,
            epsilon = 1e-12
        );
        assert_eq!(model_cloud_distance(&tree, &pose, &[]), f64::INFINITY);
    }

    #[test]
    fn a_begin_moves_back_over_the_contact_frames_before_it() {
        let contact = [false, true, false, true, true, true, false];
        let near = |f: u64| contact[f as usize];
        assert_eq!(earlier_begin(6, 0, near), 3);
        assert_eq!(earlier_begin(5, 0, near), 3);
        // Not before the floor, and not over a frame apart.
        assert_eq!(earlier_begin(6, 4, near), 4);
        assert_eq!(earlier_begin(3, 0, near), 3);
        assert_eq!(earlier_begin(0, 0, |_| true), 0);
    }

    #[test]
    fn approach_marker_of_a_held_object_brought_near_another() {
        let r = 0.05;
        // Carried from 12 cm to 3 cm, tilted away to 9 cm, back to 3 cm.
        let d = [0.12, 0.12, 0.08, 0.045, 0.03, 0.06, 0.09, 0.03, 0.07];
        assert_eq!(approach_marker(&d, (1, 8), r), Some((3, 0.03)));
        // Starting nearer than 2 ε_a: within half the first distance (from 8 cm, under 4).
        assert_eq!(approach_marker(&d, (2, 8), r), Some((4, 0.03)));
        // Starting the hold against it (a lid lifted off its pan) or never near: none.
        assert_eq!(approach_marker(&[0.0, 0.02, 0.01], (0, 2), r), None);
        assert_eq!(approach_marker(&d, (4, 8), r), None);
        assert_eq!(approach_marker(&[0.2, 0.1, 0.06], (0, 2), r), None);
        // An object not seen as the hold begins is no candidate.
        assert_eq!(approach_marker(&[f64::INFINITY, 0.04], (0, 1), r), None);
        assert_eq!(approach_marker(&d, (7, 20), r), None);
    }

    #[test]
    fn a_grasp_whose_contact_the_hand_hides_lasts_to_the_release() {
        let (tol, near) = (0.002, 0.04);
        // Open 3 cm, closed on a 1.2 cm handle from frame 2, open again from frame 9; the ε
        // contact [0, 5] is lost at frame 5 (the hand hides the handle, the front 3 cm off).
        let openings: Vec<Option<f64>> = (0..12)
            .map(|t| Some(if (2..9).contains(&t) { 0.012 } else { 0.03 }))
            .collect();
        let d = [
            0.015, 0.01, 0.005, 0.005, 0.01, 0.03, 0.03, 0.03, 0.03, 0.03, 0.08, 0.1,
        ];
        let grasped = |o: &[Option<f64>]| {
            let o = o.to_vec();
            move |b: usize, e: usize| closes_on(&d, &o, (b, e), tol, near)
        };
        let release = |m: &[(usize, usize)], o: &[Option<f64>]| {
            hold_to_release(m, o, tol, grasped(o), |_| true)
        };
        assert_eq!(release(&[(0, 5)], &openings), vec![(0, 9)]);
        // Still closed at the last frame: the hold lasts to it.
        assert_eq!(release(&[(0, 5)], &openings[..8]), vec![(0, 7)]);
        // Not past the next contact.
        assert_eq!(
            release(&[(0, 5), (7, 10)], &openings),
            vec![(0, 7), (7, 10)]
        );
        // Opened before the contact ended: as it was.
        assert_eq!(release(&[(0, 10)], &openings), vec![(0, 10)]);
        // A push with closed fingers, fingers shut on nothing, no known opening: as they were.
        assert_eq!(release(&[(0, 5)], &[Some(0.012); 12]), vec![(0, 5)]);
        let shut: Vec<Option<f64>> = (0..12)
            .map(|t| Some(if t < 2 { 0.03 } else { 0.0 }))
            .collect();
        assert_eq!(release(&[(0, 5)], &shut), vec![(0, 5)]);
        assert_eq!(release(&[(0, 5)], &[None; 12]), vec![(0, 5)]);
    }

    #[test]
    fn fingers_close_on_an_object_when_they_close_as_the_hand_comes_near_it() {
        let (tol, near) = (0.002, 0.04);
        // Closing from 4.6 to 3.3 cm at frames 2-4 while 2.2-2.5 cm off: the ε contact begins
        // at frame 4 with the fingers closed, yet they closed on the object.
        let openings: Vec<Option<f64>> = [0.046, 0.046, 0.041, 0.035, 0.033, 0.033, 0.033, 0.033]
            .map(Some)
            .to_vec();
        let d = [0.06, 0.022, 0.025, 0.024, 0.019, 0.019, 0.019, 0.019];
        assert!(closes_on(&d, &openings, (4, 7), tol, near));
        // Closed already when the hand came near (a push): no.
        let far = [0.06, 0.05, 0.045, 0.041, 0.019, 0.019, 0.019, 0.019];
        assert!(!closes_on(&far, &openings, (4, 7), tol, near));
        assert!(!closes_on(&d, &[None; 8], (4, 7), tol, near));
    }

    #[test]
    fn a_grasp_lost_for_a_moment_with_closed_fingers_is_one_hold() {
        let tol = 0.002;
        let near = vec![0.01; 8];
        let join = |m: &[(usize, usize)], o: &[Option<f64>]| {
            join_grasp_gaps(m, o, tol, |b, e| closes_on(&near, o, (b, e), tol, 0.04))
        };
        // Open 8 cm at the contact, closed on 6 cm from frame 1 on.
        let grasp: Vec<Option<f64>> = (0..8)
            .map(|t| Some(if t == 0 { 0.08 } else { 0.06 }))
            .collect();
        assert_eq!(join(&[(0, 3), (5, 7)], &grasp), vec![(0, 7)]);
        // The fingers open in the gap: let go and grasped again.
        let mut reopened = grasp.clone();
        reopened[4] = Some(0.08);
        assert_eq!(join(&[(0, 3), (5, 7)], &reopened), vec![(0, 3), (5, 7)]);
        // Closed fingers all along (a push, twice): two contacts.
        assert_eq!(
            join(&[(0, 3), (5, 7)], &[Some(0.0); 8]),
            vec![(0, 3), (5, 7)]
        );
        // Without a known opening nothing is joined.
        assert_eq!(join(&[(0, 3), (5, 7)], &[None; 8]), vec![(0, 3), (5, 7)]);
    }

    /// Spans (a, b, t_b, t_e) with owned names.
    fn owned(spans: &[(&str, &str, u64, u64)]) -> Vec<(String, String, u64, u64)> {
        spans
            .iter()
            .map(|&(a, b, t_b, t_e)| (a.to_owned(), b.to_owned(), t_b, t_e))
            .collect()
    }

    /// The intervals `parser_with(distances, openings)` finds, as (a, b, t_b, t_e).
    fn parsed_spans(
        distances: &[(&str, &str, Vec<f64>)],
        openings: Vec<f64>,
    ) -> Vec<(String, String, u64, u64)> {
        parser_with(distances, openings)
            .finish()
            .unwrap()
            .into_iter()
            .map(|i| (i.a, i.b, i.begin_frame, i.end_frame))
            .collect()
    }

    /// A parser over gripper, source, target and a distractor with given distances per pair.
    fn parser_with(distances: &[(&str, &str, Vec<f64>)], openings: Vec<f64>) -> VideoParser {
        let labels: BTreeMap<u16, String> =
            [(1, "gripper"), (2, "source"), (3, "target"), (4, "vase")]
                .into_iter()
                .map(|(id, n)| (id, n.to_owned()))
                .collect();
        let mut parser = VideoParser::new(&labels, VideoParsingParams::default()).unwrap();
        let n = openings.len();
        for pair in &mut parser.pairs {
            let (a, b) = (&parser.entities[pair.a].1, &parser.entities[pair.b].1);
            pair.distances_m = distances
                .iter()
                .find(|(x, y, _)| {
                    (x, y) == (&a.as_str(), &b.as_str()) || (y, x) == (&a.as_str(), &b.as_str())
                })
                .map_or(vec![1.0; n], |(_, _, d)| d.clone());
        }
        parser.frame_indices = (0..n as u64).collect();
        // The hand moves 2 cm a frame.
        parser.hand_positions = (0..n)
            .map(|t| Some(Point3::new(0.02 * t as f64, 0.0, 0.0)))
            .collect();
        parser.openings = openings.into_iter().map(Some).collect();
        // Every object is 5 cm across: ε_a = 5 cm.
        parser.extents_m = vec![0.05; parser.entities.len()];
        parser
    }

    #[test]
    fn a_held_object_brought_over_another_gets_an_interval_to_the_end_of_the_hold() {
        // Grasped at frame 2 (the fingers close on 5 cm), held to the end; carried from 10 cm
        // off the target to 3 cm at frame 6, tilted away (8 cm), back; the vase stays 20 cm off
        // then passes at 4.5 cm — the target comes nearer.
        let openings = vec![
            0.08, 0.08, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05,
        ];
        let grip = vec![0.05, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let to_target = vec![
            0.1, 0.1, 0.1, 0.1, 0.08, 0.06, 0.03, 0.05, 0.08, 0.08, 0.04, 0.03,
        ];
        let to_vase = vec![0.2, 0.2, 0.2, 0.2, 0.2, 0.1, 0.045, 0.1, 0.2, 0.2, 0.2, 0.2];
        let spans_of = |vase: Vec<f64>, target: Vec<f64>| {
            parsed_spans(
                &[
                    ("gripper", "source", grip.clone()),
                    ("source", "target", target),
                    ("source", "vase", vase),
                ],
                openings.clone(),
            )
        };
        let poured = vec![
            ("gripper".to_owned(), "source".to_owned(), 2, 11),
            ("source".to_owned(), "target".to_owned(), 6, 11),
        ];
        assert_eq!(spans_of(to_vase, to_target.clone()), poured);
        // Something hidden as the hold begins (contents of the held object) that shows next to
        // it later is no candidate, and its contact (an ε interval of its own) puts the held
        // object nowhere.
        let mut contents = vec![f64::INFINITY; 12];
        contents[7..].fill(0.005);
        let spans = spans_of(contents, to_target.clone());
        assert!(spans.contains(&poured[1]), "{spans:?}");
        // A graze of the target shorter than γ (one frame, 2 cm of hand path) is no placement.
        let mut grazed = to_target.clone();
        grazed[6] = 0.015;
        assert_eq!(spans_of(vec![0.2; 12], grazed), poured);
        // Put down on the target (a contact in the hold): only the ε interval of the contact.
        let mut placed = to_target;
        placed[8..].fill(0.005);
        assert_eq!(
            parsed_spans(
                &[("gripper", "source", grip), ("source", "target", placed)],
                openings
            ),
            owned(&[("gripper", "source", 2, 11), ("source", "target", 8, 11)])
        );
    }

    #[test]
    fn only_the_object_the_fingers_closed_on_is_held_past_its_contact() {
        // The fingers close on a drawer's handle (frames 3-8) next to its cabinet, which is
        // within ε but farther; the hand then hides the handle (the drawer's front 3 cm off from
        // frame 5) until the fingers open at frame 9.
        let openings = vec![
            0.03, 0.03, 0.03, 0.012, 0.012, 0.012, 0.012, 0.012, 0.012, 0.03, 0.03, 0.03,
        ];
        let drawer = vec![
            0.05, 0.015, 0.01, 0.005, 0.005, 0.03, 0.03, 0.03, 0.03, 0.05, 0.08, 0.1,
        ];
        let cabinet = vec![
            0.05, 0.018, 0.015, 0.012, 0.03, 0.05, 0.05, 0.05, 0.05, 0.05, 0.1, 0.1,
        ];
        assert_eq!(
            parsed_spans(
                &[
                    ("gripper", "source", drawer),
                    ("gripper", "target", cabinet)
                ],
                openings
            ),
            owned(&[("gripper", "target", 3, 4), ("gripper", "source", 3, 9)])
        );
    }

    /// An interval as (a, b, t_b, t_e, gathered).
    type Span = (String, String, u64, u64, Vec<String>);

    /// A brush grasped at frame 2 sweeps two crumbs onto a zone (contacts 6–12, 7–12, 9–13):
    /// the crumbs' centroids move 10 cm; the zone's shifts 3 cm as the brush hides part of it.
    fn sweep(fixed: &[&str]) -> Result<Vec<Span>, VideoParsingError> {
        let labels: BTreeMap<u16, String> = [
            (1, "zone"),
            (2, "crumb0"),
            (3, "crumb1"),
            (4, "brush"),
            (5, "gripper"),
        ]
        .into_iter()
        .map(|(id, n)| (id, n.to_owned()))
        .collect();
        let mut parser = VideoParser::new(&labels, VideoParsingParams::default())?
            .with_fixed(fixed.iter().copied());
        let names: Vec<String> = parser.entity_names().map(str::to_owned).collect();
        let pairs: Vec<(String, String)> = parser
            .pairs()
            .map(|(a, b)| (names[a].clone(), names[b].clone()))
            .collect();
        for t in 0..20u64 {
            let within = |range: std::ops::Range<u64>| if range.contains(&t) { 0.0 } else { 1.0 };
            let distances_m = pairs
                .iter()
                .map(|(a, b)| match (a.as_str(), b.as_str()) {
                    ("brush", "gripper") => within(1..20),
                    ("brush", "crumb0") | ("crumb0", "brush") => within(6..12),
                    ("brush", "crumb1") | ("crumb1", "brush") => within(7..12),
                    ("brush", "zone") => within(9..13),
                    _ => 1.0,
                })
                .collect();
            let centroids = names
                .iter()
                .map(|n| {
                    let x = match n.as_str() {
                        "crumb0" | "crumb1" => 0.1 * ((t.clamp(6, 12) - 6) as f64 / 6.0),
                        "zone" if t >= 13 => 0.03,
                        _ => 0.0,
                    };
                    Some(Point3::new(x, 0.0, 0.0))
                })
                .collect();
            parser.push_measurement(FrameMeasurement {
                index: t,
                log_time_ns: t * 100_000_000,
                distances_m,
                extents_m: vec![0.05; names.len()],
                centroids,
                hand_position: Some(Point3::new(0.02 * t as f64, 0.0, 0.0)),
                opening_m: Some(if t < 2 { 0.08 } else { 0.03 }),
            })?;
        }
        Ok(parser
            .finish()?
            .into_iter()
            .map(|i| (i.a, i.b, i.begin_frame, i.end_frame, i.gathered))
            .collect())
    }

    #[test]
    fn a_fixed_zone_half_hidden_by_the_brush_still_receives_the_sweep() {
        let crumbs = vec!["crumb0".to_owned(), "crumb1".to_owned()];
        let grasp = ("brush".to_owned(), "gripper".to_owned(), 2, 19, Vec::new());
        assert_eq!(
            sweep(&["zone"]).unwrap(),
            vec![
                grasp.clone(),
                ("brush".to_owned(), "zone".to_owned(), 6, 13, crumbs)
            ]
        );
        // Not known to be fixed, the zone seems moved: no region, one contact per object.
        let spans: Vec<(String, String)> = sweep(&[])
            .unwrap()
            .into_iter()
            .map(|(a, b, ..)| (a, b))
            .collect();
        assert_eq!(spans.len(), 4, "{spans:?}");
        assert!(spans.contains(&("brush".to_owned(), "crumb0".to_owned())));
    }

    #[test]
    fn a_measurement_of_the_wrong_shape_is_an_error() {
        let mut parser = VideoParser::new(&labels(), VideoParsingParams::default()).unwrap();
        let m = FrameMeasurement {
            index: 0,
            log_time_ns: 0,
            distances_m: vec![0.1, 0.2],
            extents_m: vec![0.0; 2],
            centroids: vec![None; 2],
            hand_position: None,
            opening_m: None,
        };
        assert!(matches!(
            parser.push_measurement(m.clone()),
            Err(VideoParsingError::MeasurementShape {
                distances: 2,
                pairs: 1,
                ..
            })
        ));
        parser
            .push_measurement(FrameMeasurement {
                distances_m: vec![0.1],
                ..m.clone()
            })
            .unwrap();
        assert!(matches!(
            parser.push_measurement(FrameMeasurement {
                distances_m: vec![0.1],
                ..m
            }),
            Err(VideoParsingError::FrameOrder { .. })
        ));
    }

    fn labels() -> BTreeMap<u16, String> {
        [(0, "background"), (1, "table"), (2, "cup"), (3, "gripper")]
            .into_iter()
            .map(|(id, n)| (id, n.to_owned()))
            .collect()
    }

    #[test]
    fn entities_skip_ignored_labels() {
        let parser = VideoParser::new(&labels(), VideoParsingParams::default()).unwrap();
        assert_eq!(
            parser.entity_names().collect::<Vec<_>>(),
            ["gripper", "cup"]
        );
        let params = VideoParsingParams {
            ignored_entities: vec!["background".into()],
            ..VideoParsingParams::default()
        };
        let parser = VideoParser::new(&labels(), params).unwrap();
        assert_eq!(
            parser.entity_names().collect::<Vec<_>>(),
            ["gripper", "table", "cup"]
        );
    }

    #[test]
    fn bad_labels_and_parameters_are_errors() {
        let mut no_hand = labels();
        no_hand.remove(&3);
        assert!(matches!(
            VideoParser::new(&no_hand, VideoParsingParams::default()),
            Err(VideoParsingError::Demonstrator { found: 0, .. })
        ));
        let mut two_hands = labels();
        two_hands.insert(4, "hand".into());
        assert!(matches!(
            VideoParser::new(&two_hands, VideoParsingParams::default()),
            Err(VideoParsingError::Demonstrator { found: 2, .. })
        ));
        let params = VideoParsingParams {
            epsilon_m: -1.0,
            ..VideoParsingParams::default()
        };
        assert!(matches!(
            VideoParser::new(&labels(), params),
            Err(VideoParsingError::InvalidParameter {
                name: "epsilon_m",
                ..
            })
        ));
        let parser = VideoParser::new(&labels(), VideoParsingParams::default()).unwrap();
        assert!(matches!(parser.finish(), Err(VideoParsingError::NoFrames)));
    }

    /// Synthetic pairs and hand track: the γ filter and the initial object–object rule.
    #[test]
    fn intervals_are_filtered_by_hand_path_and_initial_contact() {
        let mut labels = labels();
        labels.insert(4, "plate".into());
        let mut parser = VideoParser::new(&labels, VideoParsingParams::default()).unwrap();
        let n = 20;
        parser.frame_indices = (0..n as u64).collect();
        // The hand moves 1 cm a frame during frames 0..10, then rests.
        parser.hand_positions = (0..n)
            .map(|t| Some(Point3::new(0.01 * (t.min(10) as f64), 0.0, 0.0)))
            .collect();
        for pair in &mut parser.pairs {
            let names = (
                parser.entities[pair.a].1.as_str(),
                parser.entities[pair.b].1.as_str(),
            );
            pair.distances_m = (0..n)
                .map(|t| {
                    let touching = match names {
                        // Grasp while moving: 2..9, 7 cm of hand path: kept.
                        ("cup", "gripper") => (2..9).contains(&t),
                        // In contact from frame 0 (layout) and later while resting (12..15,
                        // no hand motion): both dropped.
                        ("cup", "plate") => t < 4 || (12..15).contains(&t),
                        // Touches the hand for 3 frames (3 cm): dropped.
                        ("gripper", "plate") => (5..8).contains(&t),
                        _ => false,
                    };
                    if touching { 0.0 } else { 0.1 }
                })
                .collect();
        }
        let intervals = parser.finish().unwrap();
        assert_eq!(intervals.len(), 1, "{intervals:?}");
        let grasp = &intervals[0];
        assert_eq!(
            (
                grasp.a.as_str(),
                grasp.b.as_str(),
                grasp.begin_frame,
                grasp.end_frame
            ),
            ("cup", "gripper", 2, 9)
        );
        assert_relative_eq!(grasp.hand_path_m, 0.07, epsilon = 1e-12);
    }

    /// A 4×2 image at 1 m depth (pixels 1 cm apart): the gripper at pixel (0, 0), the cup at
    /// `cup_u` of row 0 (or absent), the gripper pose at `x_m`.
    fn frame(index: u64, cup_u: Option<usize>, x_m: f64) -> Frame {
        let mut mask = vec![0u16; 8];
        mask[0] = 3;
        if let Some(u) = cup_u {
            mask[u] = 2;
        }
        Frame {
            index,
            log_time_ns: index * 100_000_000,
            intrinsics: fmimic_shared::geometry::PinholeIntrinsics::new(
                100.0, 100.0, 1.5, 0.5, 4, 2,
            )
            .unwrap(),
            depth: DepthBuffer::Millimetres(vec![1000; 8]),
            color: None,
            mask: Some(mask),
            world_from_camera: None,
            camera_from_gripper: Some(nalgebra::Isometry3::translation(x_m, 0.0, 0.0)),
            gripper_width_m: None,
            hand_keypoints_in_camera: None,
            gt_camera_from_object: BTreeMap::new(),
            gt_camera_from_gripper: None,
        }
    }

    #[test]
    fn frames_give_distances_and_intervals() {
        let params = VideoParsingParams {
            min_points: 1,
            ..VideoParsingParams::default()
        };
        let mut parser = VideoParser::new(&labels(), params).unwrap();
        // Apart (3 cm), touching (1 cm) while the gripper moves 3 cm a frame, then the cup is
        // not visible.
        let cups = [Some(3), Some(1), Some(1), Some(1), None, Some(3)];
        for (t, cup) in cups.into_iter().enumerate() {
            parser.push(&frame(t as u64, cup, 0.03 * t as f64)).unwrap();
        }
        let (a, b, d) = parser.pair_distances().next().unwrap();
        assert_eq!((a, b), ("cup", "gripper"));
        for (got, want) in d.iter().zip([0.03, 0.01, 0.01, 0.01, f64::INFINITY, 0.03]) {
            assert_relative_eq!(*got, want, epsilon = 1e-9);
        }
        let intervals = parser.finish().unwrap();
        assert_eq!(intervals.len(), 1);
        assert_eq!((intervals[0].begin_frame, intervals[0].end_frame), (1, 4));
        assert_relative_eq!(intervals[0].hand_path_m, 0.09, epsilon = 1e-9);
    }

    /// A 640×2 image at 1 m depth, pixels 3.5 mm apart: the gripper at pixel (0, 0), the cup
    /// at `cup` of row 0. At 640 wide the parser samples every second pixel.
    fn wide_frame(index: u64, cup: &[usize]) -> Frame {
        let mut f = frame(index, None, 0.0);
        let mut mask = vec![0u16; 640 * 2];
        mask[0] = 3;
        for &u in cup {
            mask[u] = 2;
        }
        f.mask = Some(mask);
        f.depth = DepthBuffer::Millimetres(vec![1000; 640 * 2]);
        f.intrinsics = fmimic_shared::geometry::PinholeIntrinsics::new(
            1.0 / 0.0035,
            1.0 / 0.0035,
            0.0,
            0.5,
            640,
            2,
        )
        .unwrap();
        f
    }

    #[test]
    fn distances_near_epsilon_do_not_depend_on_the_sampling() {
        let params = VideoParsingParams {
            min_points: 1,
            ..VideoParsingParams::default()
        };
        assert_eq!(params.pixel_stride(640), 2);
        let mut parser = VideoParser::new(&labels(), params.clone()).unwrap();
        // The cup's pixels 5 and 6: every second pixel sees only 6 (21 mm off, just past
        // ε = 2 cm); every pixel sees both, one 5 mm voxel at 19.25 mm (in contact). Pixels 8
        // and 9: 28 mm from the sampled pixel 8, more than a voxel past ε, kept.
        parser.push(&wide_frame(0, &[5, 6])).unwrap();
        parser.push(&wide_frame(1, &[8, 9])).unwrap();
        let (_, _, d) = parser.pair_distances().next().unwrap();
        assert_relative_eq!(d[0], 0.01925, epsilon = 1e-9);
        assert_relative_eq!(d[1], 0.028, epsilon = 1e-9);
        // The same as on every pixel.
        let every_pixel = VideoParsingParams {
            sampling_width_px: 640,
            ..params
        };
        let mut parser = VideoParser::new(&labels(), every_pixel).unwrap();
        parser.push(&wide_frame(0, &[5, 6])).unwrap();
        let (_, _, d) = parser.pair_distances().next().unwrap();
        assert_relative_eq!(d[0], 0.01925, epsilon = 1e-9);
    }

    #[test]
    fn bad_frames_are_errors() {
        let mut parser = VideoParser::new(&labels(), VideoParsingParams::default()).unwrap();
        let mut no_mask = frame(0, Some(3), 0.0);
        no_mask.mask = None;
        assert!(matches!(
            parser.push(&no_mask),
            Err(VideoParsingError::NoMask { frame: 0 })
        ));
        let mut short_mask = frame(0, Some(3), 0.0);
        short_mask.mask = Some(vec![3; 5]);
        assert!(matches!(
            parser.push(&short_mask),
            Err(VideoParsingError::Geometry { frame: 0, .. })
        ));
        parser.push(&frame(5, Some(3), 0.0)).unwrap();
        assert!(matches!(
            parser.push(&frame(5, Some(3), 0.0)),
            Err(VideoParsingError::FrameOrder {
                frame: 5,
                previous: 5
            })
        ));
    }

    #[test]
    fn contacts_between_jointed_bodies_and_with_a_body_while_on_its_part_are_dropped() {
        let object = |name: &str, parent: &str, joint: &str| crate::ingest::ObjectDescription {
            name: name.into(),
            mask_id: 1,
            joint: joint.into(),
            parent: parent.into(),
            pieces: Vec::new(),
        };
        let objects = [
            object("microwave", "", "fixed"),
            object("microwave_door", "microwave", "hinge"),
            object("cup", "", "free"),
        ];
        let interval = |a: &str, b: &str, begin_frame| ContactInterval {
            a: a.into(),
            b: b.into(),
            begin_frame,
            end_frame: begin_frame + 10,
            hand_path_m: 0.2,
            gathered: Vec::new(),
        };
        let kept = without_joint_contacts(
            vec![
                interval("gripper", "microwave_door", 19),
                // The door seen apart from its body for a frame, then touching it again.
                interval("microwave", "microwave_door", 30),
                interval("cup", "microwave", 40),
                // The fingers near the body while on the door; later, on the body alone.
                interval("gripper", "microwave", 25),
                interval("gripper", "microwave", 60),
            ],
            &objects,
        );
        let pairs: Vec<(&str, &str, u64)> =
            kept.iter().map(|c| (&*c.a, &*c.b, c.begin_frame)).collect();
        assert_eq!(
            pairs,
            vec![
                ("gripper", "microwave_door", 19),
                ("cup", "microwave", 40),
                ("gripper", "microwave", 60)
            ]
        );
    }
}
