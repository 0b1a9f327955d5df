//! A demo made ready for keypoint-waypoint extraction:
//!
//! - the tracks of rotationally symmetric objects in their canonical frames (the tracker's
//!   rotation about the axis is arbitrary, [`super::object_symmetry`]);
//! - a grasped object, while it moves with the gripper, posed by the gripper carrying it
//!   rigidly from the grasp (`camera_from_gripper(t) · gripper_from_object(grasp)`): the gripper
//!   track is what the robot will follow, and a tracked rotation of a held ball or plate says
//!   nothing;
//! - the segments that hold an object (its grasp, a manipulation with it as the tool) end at
//!   the release — the last frame before the fingers open ([`OpeningTrack::release_after`]),
//!   the last frame of the recording when the fingers never open again,
//!   or, in a recording without the opening, the last frame at which the object still moves
//!   with the gripper. What the gripper does after letting go (backing off, lifting away) is
//!   no part of the skill, and a grasp's t_e before the release (the contact marker lost the
//!   moving object) cuts none of the motion off. The tracked object is a late sign of the
//!   release: a tracker the fingers drag along follows them into the retreat.

use fmimic_shared::model::{GroundedDemo, Phase, Symmetry};

use super::LearnError;
use super::hand_opening::OpeningTrack;
use super::keypoint_waypoint_extraction::{ExtractionParams, SegmentView, grasp_interaction};
use super::object_symmetry::canonical_tracks;

/// The object has been let go once it is this far from where the grasp holds it (m).
const RELEASE_DISTANCE_M: f64 = 0.01;

struct Hold {
    object: String,
    grasp_frame: u32,
    release_frame: u32,
    gripper_from_object: nalgebra::Isometry3<f64>,
    grasp_segment: usize,
}

pub fn prepare_demo(
    demo_index: usize,
    demo: &GroundedDemo,
    hand: &str,
    opening: Option<&OpeningTrack>,
    symmetric: &[(String, Symmetry)],
    flips: &[(String, nalgebra::Isometry3<f64>)],
    params: &ExtractionParams,
) -> Result<GroundedDemo, LearnError> {
    let mut out = canonical_tracks(demo, symmetric, flips);
    let mut holds = Vec::new();
    for (k, segment) in out.segments.iter().enumerate() {
        if segment.phase != Phase::Grasp || segment.slave != hand {
            continue;
        }
        let view = SegmentView {
            demo_index,
            demo: &out,
            segment,
        };
        let grasp = grasp_interaction(&view, params)?;
        let (Some(object), Some(gripper)) = (out.track(&segment.master), out.track(hand)) else {
            continue;
        };
        let gripper_from_object = grasp.object_from_gripper.inverse();
        // The release: the last frame before the object is, two frames running, no longer where
        // the grasp holds it (one stray tracked pose is no release). It may come after the
        // segment's t_e: contact markers are measured on the first frame's geometry.
        let mut release = grasp.frame;
        let mut away = 0;
        for (f, p) in object.frames.iter().zip(&object.poses_in_camera) {
            if *f < grasp.frame {
                continue;
            }
            let Some(g) = gripper.at(*f) else { continue };
            let offset = (g.pose.inverse() * p.pose).translation.vector
                - gripper_from_object.translation.vector;
            if offset.norm() <= RELEASE_DISTANCE_M {
                release = *f;
                away = 0;
            } else {
                away += 1;
                if away >= 2 {
                    break;
                }
            }
        }
        // The fingers opening is the release itself; the divergence is its sign without them.
        // Fingers that never open hold the object to the end, whatever its tracked pose does
        // (a cup re-detected upside down while the gripper hides it is still in the hand).
        if let Some(held) = opening.and_then(|o| o.held_until(grasp.frame)) {
            release = held;
        }
        // Only an object carried further than γ is held (a pressed button is not).
        let moved = match (object.at(grasp.frame), object.at(release)) {
            (Some(a), Some(b)) => (b.pose.translation.vector - a.pose.translation.vector).norm(),
            _ => 0.0,
        };
        if moved < params.held_motion_min_m {
            continue;
        }
        holds.push(Hold {
            object: segment.master.clone(),
            grasp_frame: grasp.frame,
            release_frame: release,
            gripper_from_object,
            grasp_segment: k,
        });
    }
    for hold in &holds {
        let gripper = out.track(hand).cloned();
        if let (Some(gripper), Some(track)) = (
            gripper,
            out.tracks.iter_mut().find(|t| t.name == hold.object),
        ) {
            for (f, p) in track.frames.iter().zip(track.poses_in_camera.iter_mut()) {
                if (hold.grasp_frame..=hold.release_frame).contains(f)
                    && let Some(g) = gripper.at(*f)
                {
                    p.pose = g.pose * hold.gripper_from_object;
                }
            }
        }
        let grasp_begin = out.segments[hold.grasp_segment].begin_frame;
        for (k, s) in out.segments.iter_mut().enumerate() {
            // The grasp lasts to the release; a manipulation with the held object ends there.
            let tool_use = s.phase == Phase::Manipulation
                && s.slave == hold.object
                && (grasp_begin..=hold.release_frame).contains(&s.begin_frame)
                && s.end_frame > hold.release_frame;
            if k == hold.grasp_segment || tool_use {
                s.end_frame = hold.release_frame.max(s.begin_frame);
            }
        }
    }
    Ok(out)
}
