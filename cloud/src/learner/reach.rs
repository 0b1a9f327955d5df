//! Demos without contact: the hand moves to a pose near an object and stays there ("reach the
//! target"). Video parsing finds no segment in them (no hand-object distance under ε, paper
//! "Video parsing"), so without this step such a task learns no skill and its plan is empty.
//!
//! The learner then makes one grasp-phase segment of the final approach: O_m = the object the
//! hand comes to rest nearest, O_s = the hand, t_b = the frame the hand comes to rest, t_e = the
//! last frame. Learned like any grasp (keypoint frames on O_m at rest, the approach before it,
//! a bounded region), it is executed as a grasp that does not enclose its object: the gripper
//! goes to the pose on O_m and nothing is expected to be held (`executor`, closed-finger poses).
//! A hand path shorter than γ, or a rest pose farther than `max_reach_distance_m` from every
//! object, gives no segment.

use fmimic_shared::model::{GroundedDemo, Phase, Segment, TimedPose};

/// Limits of a reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReachParams {
    /// The hand is at rest while it stays within this of its last position (m).
    pub rest_radius_m: f64,
    /// The hand's path must be at least γ long (paper: γ = 5 cm) (m).
    pub min_path_m: f64,
    /// The rest pose is on an object whose origin is at most this far (m).
    pub max_reach_distance_m: f64,
}

impl Default for ReachParams {
    fn default() -> Self {
        Self {
            rest_radius_m: 0.005,
            min_path_m: 0.05,
            max_reach_distance_m: 0.15,
        }
    }
}

/// `demo` with a reach segment when it has no segment and its hand reaches an object; `None`
/// when it has segments already or no reach is in it.
pub fn with_reach_segment(
    demo: &GroundedDemo,
    hand: &str,
    params: &ReachParams,
) -> Option<GroundedDemo> {
    if !demo.segments.is_empty() {
        return None;
    }
    let segment = reach_segment(demo, hand, params)?;
    let mut out = demo.clone();
    out.segments.push(segment);
    Some(out)
}

fn reach_segment(demo: &GroundedDemo, hand: &str, params: &ReachParams) -> Option<Segment> {
    let track = demo.track(hand)?;
    let poses = &track.poses_in_camera;
    let last = poses.last()?.pose.translation.vector;
    if !last.iter().all(|v| v.is_finite()) {
        return None;
    }
    let path: f64 = poses
        .windows(2)
        .map(|w| (w[1].pose.translation.vector - w[0].pose.translation.vector).norm())
        .sum();
    if path.is_nan() || path < params.min_path_m {
        return None;
    }
    // t_b: the first frame of the final run of frames within the rest radius of the last one.
    let rest_from = poses
        .iter()
        .rposition(|p| (p.pose.translation.vector - last).norm() > params.rest_radius_m)
        .map_or(0, |k| k + 1);
    let begin_frame = track.frames[rest_from];
    let end_frame = *track.frames.last()?;
    let at_rest = poses[rest_from].pose.translation.vector;
    // O_m: the object nearest the hand at rest, tracked there.
    let (master, distance) = demo
        .tracks
        .iter()
        .filter(|t| t.name != hand)
        .filter_map(|t| {
            let (_, p) = t.at_or_before(begin_frame)?;
            Some((t, (p.pose.translation.vector - at_rest).norm()))
        })
        .filter(|(_, d)| d.is_finite())
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    if distance > params.max_reach_distance_m {
        return None;
    }
    let slice = |poses: &[TimedPose], frames: &[u32]| -> Vec<TimedPose> {
        frames
            .iter()
            .zip(poses)
            .filter(|(f, _)| (begin_frame..=end_frame).contains(*f))
            .map(|(_, p)| p.clone())
            .collect()
    };
    let master_in_camera = slice(&master.poses_in_camera, &master.frames);
    if master_in_camera.is_empty() {
        return None;
    }
    Some(Segment {
        index: 0,
        text: format!("reach the {}", master.name.replace('_', " ")),
        phase: Phase::Grasp,
        master: master.name.clone(),
        slave: hand.to_owned(),
        begin_frame,
        end_frame,
        gripper_in_camera: slice(poses, &track.frames),
        master_in_camera,
        slave_in_camera: vec![],
        gathered: vec![],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use fmimic_shared::model::{ContentHash, EntityTrack};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    fn pose(t_s: f64, x: f64, y: f64, z: f64) -> TimedPose {
        TimedPose {
            t_s,
            pose: Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity()),
        }
    }

    fn track(name: &str, poses: Vec<TimedPose>) -> EntityTrack {
        EntityTrack {
            name: name.into(),
            frames: (0..poses.len() as u32).collect(),
            poses_in_camera: poses,
        }
    }

    /// A hand that moves 20 cm in 10 frames and rests 2 cm above `target` for 5 more.
    fn demo(target_at: [f64; 3]) -> GroundedDemo {
        let [tx, ty, tz] = target_at;
        let mut hand: Vec<TimedPose> = (0..10)
            .map(|k| {
                let a = f64::from(k) / 9.0;
                pose(
                    f64::from(k) * 0.1,
                    0.2 * (1.0 - a),
                    0.0,
                    0.02 + 0.1 * (1.0 - a),
                )
            })
            .collect();
        for k in 10..15 {
            hand.push(pose(
                f64::from(k) * 0.1,
                0.0,
                0.0,
                0.02 + 0.0005 * f64::from(k % 2),
            ));
        }
        let target = (0..15)
            .map(|k| pose(f64::from(k) * 0.1, tx, ty, tz))
            .collect();
        let far = (0..15)
            .map(|k| pose(f64::from(k) * 0.1, 0.5, 0.5, 0.0))
            .collect();
        GroundedDemo {
            schema_version: 1,
            source: ContentHash::of_bytes(b"reach"),
            task_text: Some("reach the target".into()),
            objects: vec![],
            fps: 10.0,
            frames: 15,
            world_from_camera: None,
            segments: vec![],
            tracks: vec![
                track("gripper", hand),
                track("target", target),
                track("other", far),
            ],
        }
    }

    #[test]
    fn a_hand_that_comes_to_rest_over_an_object_reaches_it() {
        let out = with_reach_segment(&demo([0.0, 0.0, 0.0]), "gripper", &ReachParams::default())
            .expect("a reach");
        let s = &out.segments[0];
        assert_eq!((s.master.as_str(), s.slave.as_str()), ("target", "gripper"));
        assert_eq!(s.phase, Phase::Grasp);
        assert_eq!(s.text, "reach the target");
        // The hand arrives on frame 9 and stays within 5 mm from there on.
        assert_eq!((s.begin_frame, s.end_frame), (9, 14));
        assert_eq!(s.gripper_in_camera.len(), 6);
        assert_eq!(s.master_in_camera.len(), 6);
    }

    #[test]
    fn no_reach_when_nothing_is_near_the_rest_pose_or_the_demo_has_segments() {
        let p = ReachParams::default();
        assert!(with_reach_segment(&demo([0.4, 0.0, 0.0]), "gripper", &p).is_none());
        let mut with_segment = demo([0.0, 0.0, 0.0]);
        let reached = with_reach_segment(&with_segment, "gripper", &p).unwrap();
        with_segment.segments = reached.segments;
        assert!(with_reach_segment(&with_segment, "gripper", &p).is_none());
        assert!(with_reach_segment(&demo([0.0, 0.0, 0.0]), "hand", &p).is_none());
    }

    #[test]
    fn a_hand_that_barely_moves_reaches_nothing() {
        let mut d = demo([0.0, 0.0, 0.0]);
        let hand = &mut d.tracks[0];
        for p in &mut hand.poses_in_camera {
            p.pose = Isometry3::translation(0.0, 0.0, 0.02);
        }
        assert!(with_reach_segment(&d, "gripper", &ReachParams::default()).is_none());
    }
}
