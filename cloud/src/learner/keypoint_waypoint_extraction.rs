//! Keypoint-waypoint extraction (paper "Keypoint-waypoint extraction", eq. for c_s, z_s, x_s,
//! y_s): interactions become keypoint frames ℱ rigidly attached to the objects and waypoints χ
//! (the slave keypoint in the master keypoint frame), compressed by SQUISH-E.
//!
//! - **Grasp phase**: the master keypoint is the gripper pose on the master object x_C^G. The
//!   paper takes it at the contact t_b; at ε = 2 cm that is the pre-grasp pose of a gripper,
//!   so we take it when the grasp is made — the first frame the object moves with the gripper
//!   (more than 5 mm from its pose at t_b, at its origin or at the gripper), or, for an object that does not move, the frame of
//!   the gripper's closest approach. The approach before it (the last `approach_path_m` of the
//!   gripper's path) is kept as waypoints in that frame.
//! - **Manipulation phase** (tool O_s on target O_m): c_s is the point of O_s^{t_b} nearest
//!   O_m^{t_b}; z_s the pre-contact direction of c_s over Δt; x_s towards the farthest point of
//!   O_s perpendicular to z_s; y_s = z_s × x_s; c_m the point of O_m nearest c_s, with the slave's
//!   axes. Waypoints cover the last `approach_path_m` of the slave keypoint's path before t_b and
//!   the contact up to t_e.
//! - **Held motion** (a grasped object moved by the hand alone — lifting a cup, pulling a
//!   drawer, swinging a door): the gripper in the grasp keypoint frame frozen at the grasp, from
//!   the grasp to t_e. The paper's grasp segment ends at the contact; its articulated tasks need
//!   this motion as a constraint of its own.
//!
//! A task's later demos reuse the first demo's manipulation keypoint frames (uniform ℱ, as in
//! the paper).
//!
//! A master the demo leaves where it is (a mark on the table, a plate, a pan) has one pose for
//! the whole manipulation: when most of its tracked poses over it agree ([`still_pose`]), that
//! pose is taken for every frame, so that the few a tracker refitted elsewhere (a flat mark half
//! covered by the tool, refitted turned by a quarter) do not throw the waypoints about.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion};

use fmimic_shared::geometry::{KdTree3, SquishEConfig, StampedPose, squish_e};
use fmimic_shared::model::{EntityTrack, GroundedDemo, Phase, Segment, TimedPose, Waypoint};

use super::LearnError;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExtractionParams {
    /// Length of the path before the grasp / contact kept as the approach (m).
    pub approach_path_m: f64,
    /// Δt of the pre-contact direction z_s: look back until c_s moved this far (m) …
    pub pre_contact_distance_m: f64,
    /// … but at most this long (s).
    pub pre_contact_max_s: f64,
    /// The object moves with the gripper once it is this far from its pose at t_b (m).
    pub grasp_motion_m: f64,
    /// A held motion shorter than γ is none (paper: γ = 5 cm).
    pub held_motion_min_m: f64,
    /// SQUISH-E(μ) bound on the waypoints (m of pose SED) and its rotation length (m/rad).
    pub squish_mu_m: f64,
    pub squish_rotation_length_m: f64,
}

impl Default for ExtractionParams {
    fn default() -> Self {
        Self {
            approach_path_m: 0.08,
            pre_contact_distance_m: 0.01,
            pre_contact_max_s: 1.0,
            grasp_motion_m: 0.005,
            held_motion_min_m: 0.05,
            squish_mu_m: 0.001,
            squish_rotation_length_m: 0.05,
        }
    }
}

/// A grasp: the gripper on the master object.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspInteraction {
    pub frame: u32,
    /// ℱ of the grasp: object_from_gripper when the grasp is made.
    pub object_from_gripper: Isometry3<f64>,
    /// The approach: the gripper in the grasp frame, ending at the identity.
    pub approach: Vec<Waypoint>,
    /// The tracked hand's frame to the grasp frame's (`grasp_seating`; the identity until
    /// seated): the hand's later poses are seated by it too.
    pub hand_from_grasp: Isometry3<f64>,
}

/// A manipulation: keypoint frames and waypoints χ.
#[derive(Debug, Clone, PartialEq)]
pub struct ManipulationInteraction {
    /// ℱ_m, ℱ_s: object_from_keypoint of the master and slave keypoint frames.
    pub master_keypoint: Isometry3<f64>,
    pub slave_keypoint: Isometry3<f64>,
    pub waypoints: Vec<Waypoint>,
}

/// Where one demo's segment reads its data.
#[derive(Debug)]
pub struct SegmentView<'a> {
    pub demo_index: usize,
    pub demo: &'a GroundedDemo,
    pub segment: &'a Segment,
}

impl SegmentView<'_> {
    fn track(&self, name: &str) -> Result<&EntityTrack, LearnError> {
        self.demo
            .track(name)
            .ok_or_else(|| LearnError::MissingTrack {
                demo: self.demo_index,
                segment: self.segment.index,
                entity: name.to_owned(),
                frame: self.segment.begin_frame,
            })
    }

    pub fn pose(&self, name: &str, frame: u32) -> Result<&TimedPose, LearnError> {
        let track = self.track(name)?;
        track
            .at(frame)
            .or_else(|| track.at_or_before(frame).map(|(_, p)| p))
            .ok_or_else(|| LearnError::MissingTrack {
                demo: self.demo_index,
                segment: self.segment.index,
                entity: name.to_owned(),
                frame,
            })
    }

    fn degenerate(&self, reason: impl Into<String>) -> LearnError {
        LearnError::Degenerate {
            demo: self.demo_index,
            segment: self.segment.index,
            reason: reason.into(),
        }
    }
}

/// SQUISH-E(μ) over a pose sequence, as waypoints.
pub fn compress(
    poses: &[TimedPose],
    params: &ExtractionParams,
) -> Result<Vec<Waypoint>, LearnError> {
    // Strictly increasing times: drop repeats.
    let mut stamped: Vec<StampedPose> = Vec::with_capacity(poses.len());
    for p in poses {
        if stamped.last().is_none_or(|l| p.t_s > l.time_s) {
            stamped.push(StampedPose {
                time_s: p.t_s,
                pose: p.pose,
            });
        }
    }
    if stamped.len() < 3 {
        return Ok(stamped
            .iter()
            .map(|s| Waypoint {
                t_s: s.time_s,
                master_keypoint_from_slave_keypoint: s.pose,
            })
            .collect());
    }
    let config = SquishEConfig::error_bound(params.squish_mu_m, params.squish_rotation_length_m);
    let kept = squish_e(&stamped, &config).map_err(|source| LearnError::Geometry {
        what: "SQUISH-E".into(),
        source,
    })?;
    let t0 = stamped[0].time_s;
    Ok(kept
        .iter()
        .map(|&i| Waypoint {
            t_s: stamped[i].time_s - t0,
            master_keypoint_from_slave_keypoint: stamped[i].pose,
        })
        .collect())
}

/// The frames of `track` from `begin` to `end` (inclusive), in order.
fn frames_between(
    track: &EntityTrack,
    begin: u32,
    end: u32,
) -> impl Iterator<Item = (u32, &TimedPose)> {
    track
        .frames
        .iter()
        .zip(&track.poses_in_camera)
        .filter(move |(f, _)| (begin..=end).contains(*f))
        .map(|(f, p)| (*f, p))
}

/// The longest tracker slip [`without_slips`] drops (frames).
const MAX_SLIP_FRAMES: usize = 3;
/// A slip leaves the path by more than this (m) …
const SLIP_M: f64 = 0.03;
/// … and more than this many times the distance between the poses around it; or it turns
/// more than `SLIP_RAD` from both while they are within half of it of each other.
const SLIP_RATIO: f64 = 2.0;
const SLIP_RAD: f64 = 0.5;

/// The slave keypoint's poses in the master keypoint frame without tracker slips: a run of at
/// most [`MAX_SLIP_FRAMES`] poses that jumps off the path and back — farther than [`SLIP_M`]
/// and [`SLIP_RATIO`] times the distance between the poses before and after it from the chord
/// between them, or turned more than [`SLIP_RAD`] from both while they agree — is a refit of
/// the tracker (a tool half hidden by the hand, fitted elsewhere for a frame), not a motion:
/// a tool pushed over a surface moves smoothly. Such runs are dropped before the waypoints are
/// compressed (paper "Keypoint-waypoint extraction": χ from the tracked ξ_O).
pub fn without_slips(poses: Vec<TimedPose>) -> Vec<TimedPose> {
    let n = poses.len();
    let mut slip = vec![false; n];
    let mut i = 1;
    while i + 1 < n {
        let found = (1..=MAX_SLIP_FRAMES).find(|&k| {
            let (a, b) = (i - 1, i + k);
            if b >= n {
                return false;
            }
            let (pa, pb) = (
                Point3::from(poses[a].pose.translation.vector),
                Point3::from(poses[b].pose.translation.vector),
            );
            let chord = (pb - pa).norm();
            let (ra, rb) = (poses[a].pose.rotation, poses[b].pose.rotation);
            (i..b).all(|j| {
                let p = Point3::from(poses[j].pose.translation.vector);
                let off = distance_to_chord(&p, &pa, &pb);
                let r = poses[j].pose.rotation;
                let jumped = off > SLIP_M && off > SLIP_RATIO * chord;
                let turned = ra.angle_to(&rb) < SLIP_RAD / 2.0
                    && r.angle_to(&ra) > SLIP_RAD
                    && r.angle_to(&rb) > SLIP_RAD;
                jumped || turned
            })
        });
        match found {
            Some(k) => {
                slip[i..i + k].iter_mut().for_each(|s| *s = true);
                i += k + 1;
            }
            None => i += 1,
        }
    }
    poses
        .into_iter()
        .zip(slip)
        .filter_map(|(p, s)| (!s).then_some(p))
        .collect()
}

/// The distance from `p` to the segment `a`–`b`.
fn distance_to_chord(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    let ab = b - a;
    let t = if ab.norm_squared() > 0.0 {
        ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}

/// The share of a master's poses over a manipulation that must lie within `STILL_M` and
/// `STILL_RAD` of one of them for it to be still.
const STILL_SHARE: f64 = 0.8;
const STILL_M: f64 = 0.005;
const STILL_RAD: f64 = 3.0 * std::f64::consts::PI / 180.0;

/// The pose of a master still from `since` (the recording's start, or where the demonstrator
/// last put it down) to `end`, whose track leaves that pose during the manipulation
/// (`begin..=end`) only by jumps: the tracker fitting a flat mark the tool covers elsewhere
/// (its track jumps 8 cm and 40° in a frame and stays there), not the object moving — a pushed
/// object starts to move gradually. `None` when it is not still over the window or leaves its
/// pose during the manipulation without a jump ([`SLIP_M`], [`SLIP_RAD`] in one frame).
pub fn still_pose_through_jumps(
    track: &EntityTrack,
    since: u32,
    begin: u32,
    end: u32,
) -> Option<Isometry3<f64>> {
    let pose = still_pose(track, since, end)?;
    let near = |a: &Isometry3<f64>| {
        (a.translation.vector - pose.translation.vector).norm() <= STILL_M
            && a.rotation.angle_to(&pose.rotation) <= STILL_RAD
    };
    let frames: Vec<&TimedPose> = frames_between(track, begin.saturating_sub(1).max(since), end)
        .map(|(_, p)| p)
        .collect();
    let gradual = frames.windows(2).any(|w| {
        let (a, b) = (&w[0].pose, &w[1].pose);
        near(a)
            && !near(b)
            && (b.translation.vector - a.translation.vector).norm() <= SLIP_M
            && b.rotation.angle_to(&a.rotation) <= SLIP_RAD
    });
    (!gradual).then_some(pose)
}

/// The pose of an object the frames `begin..=end` of `track` show still: the tracked pose with
/// the most others within `STILL_M` and `STILL_RAD` of it (the first such, on a tie), when
/// those are at least `STILL_SHARE` of the poses; `None` when it moves (or is not tracked).
pub fn still_pose(track: &EntityTrack, begin: u32, end: u32) -> Option<Isometry3<f64>> {
    let poses: Vec<Isometry3<f64>> = frames_between(track, begin, end)
        .map(|(_, p)| p.pose)
        .collect();
    let near = |a: &Isometry3<f64>, b: &Isometry3<f64>| {
        (a.translation.vector - b.translation.vector).norm() <= STILL_M
            && a.rotation.angle_to(&b.rotation) <= STILL_RAD
    };
    let (best, count) = poses
        .iter()
        .map(|a| (a, poses.iter().filter(|b| near(a, b)).count()))
        .fold(
            (None, 0),
            |(best, n), (a, c)| {
                if c > n { (Some(a), c) } else { (best, n) }
            },
        );
    best.filter(|_| count as f64 >= STILL_SHARE * poses.len() as f64)
        .copied()
}

/// The first frame at or before `end` from which the path of `point(frame)` up to `end` is
/// at least `length` long (or the earliest frame at or after `floor`).
fn path_start(frames: &[(u32, Point3<f64>)], end: u32, length: f64) -> u32 {
    let mut travelled = 0.0;
    let mut start = end;
    let upto: Vec<&(u32, Point3<f64>)> = frames.iter().filter(|(f, _)| *f <= end).collect();
    for w in upto.windows(2).rev() {
        travelled += (w[1].1 - w[0].1).norm();
        start = w[0].0;
        if travelled >= length {
            break;
        }
    }
    start
}

/// The grasp of a grasp-phase segment (master = object, slave = the hand).
pub fn grasp_interaction(
    view: &SegmentView<'_>,
    params: &ExtractionParams,
) -> Result<GraspInteraction, LearnError> {
    let s = view.segment;
    let hand = view.track(&s.slave)?;
    let object = view.track(&s.master)?;
    let at_begin = view.pose(&s.master, s.begin_frame)?.pose;
    // How far the object moved since t_b, at its origin and where the gripper holds it: a door
    // turning about its hinge barely moves its origin (on the hinge axis), its handle a lot.
    let moved = frames_between(object, s.begin_frame, s.end_frame)
        .find(|(f, p)| {
            let at_origin = (p.pose.translation.vector - at_begin.translation.vector).norm();
            let at_gripper = view.pose(&s.slave, *f).map_or(0.0, |g| {
                let h = Point3::from(g.pose.translation.vector);
                (p.pose * at_begin.inverse() * h - h).norm()
            });
            at_origin.max(at_gripper) > params.grasp_motion_m
        })
        .map(|(f, _)| f);
    let frame = match moved {
        // The frame before the object moved: the grasp made, nothing dragged yet.
        Some(f) => f.saturating_sub(1).max(s.begin_frame),
        None => frames_between(hand, s.begin_frame, s.end_frame)
            .filter_map(|(f, g)| {
                view.pose(&s.master, f).ok().map(|o| {
                    (
                        f,
                        (g.pose.translation.vector - o.pose.translation.vector).norm(),
                    )
                })
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(f, _)| f)
            .ok_or_else(|| view.degenerate("no gripper pose in the grasp segment"))?,
    };
    let camera_from_object = view.pose(&s.master, frame)?.pose;
    let camera_from_gripper = view.pose(&s.slave, frame)?.pose;
    let object_from_gripper = camera_from_object.inverse() * camera_from_gripper;
    // The approach: the gripper's last `approach_path_m` before the grasp, in the grasp frame
    // on the object as it stood before it was touched (at t_b): the grasp frame is taken when
    // the object starts to move, so the object may already have moved a little with the hand.
    let path: Vec<(u32, Point3<f64>)> = frames_between(hand, 0, frame)
        .map(|(f, p)| (f, Point3::from(p.pose.translation.vector)))
        .collect();
    let start = path_start(&path, frame, params.approach_path_m);
    let grasp_from_camera = (at_begin * object_from_gripper).inverse();
    let approach: Vec<TimedPose> = frames_between(hand, start, frame)
        .map(|(_, p)| TimedPose {
            t_s: p.t_s,
            pose: grasp_from_camera * p.pose,
        })
        .collect();
    Ok(GraspInteraction {
        frame,
        object_from_gripper,
        approach: compress(&approach, params)?,
        hand_from_grasp: Isometry3::identity(),
    })
}

/// The motion of the gripper after the grasp in the grasp frame frozen at the grasp, if it is
/// longer than γ.
pub fn held_motion(
    view: &SegmentView<'_>,
    grasp: &GraspInteraction,
    params: &ExtractionParams,
) -> Result<Option<ManipulationInteraction>, LearnError> {
    let s = view.segment;
    let hand = view.track(&s.slave)?;
    let camera_from_grasp = view.pose(&s.master, grasp.frame)?.pose * grasp.object_from_gripper;
    let grasp_from_camera = camera_from_grasp.inverse();
    let poses: Vec<TimedPose> = frames_between(hand, grasp.frame, s.end_frame)
        .map(|(_, p)| TimedPose {
            t_s: p.t_s,
            pose: grasp_from_camera * p.pose * grasp.hand_from_grasp,
        })
        .collect();
    let length: f64 = poses
        .windows(2)
        .map(|w| (w[1].pose.translation.vector - w[0].pose.translation.vector).norm())
        .sum();
    if length < params.held_motion_min_m {
        return Ok(None);
    }
    Ok(Some(ManipulationInteraction {
        master_keypoint: grasp.object_from_gripper,
        slave_keypoint: Isometry3::identity(),
        waypoints: compress(&poses, params)?,
    }))
}

/// ℱ_m and ℱ_s of a manipulation by the paper's equation, from the object models.
pub fn manipulation_keypoints(
    view: &SegmentView<'_>,
    master_points: &[Point3<f64>],
    slave_points: &[Point3<f64>],
    params: &ExtractionParams,
) -> Result<(Isometry3<f64>, Isometry3<f64>), LearnError> {
    let s = view.segment;
    let tb = s.begin_frame;
    let camera_from_master = match still_pose(view.track(&s.master)?, tb, s.end_frame) {
        Some(p) => p,
        None => view.pose(&s.master, tb)?.pose,
    };
    let camera_from_slave = view.pose(&s.slave, tb)?.pose;
    let master_at_tb: Vec<Point3<f64>> = master_points
        .iter()
        .map(|p| camera_from_master * p)
        .collect();
    let slave_at_tb: Vec<Point3<f64>> =
        slave_points.iter().map(|p| camera_from_slave * p).collect();
    let geometry = |what: &str| {
        let what = what.to_owned();
        move |source| LearnError::Geometry { what, source }
    };
    let master_tree = KdTree3::new(&master_at_tb).map_err(geometry("master model"))?;
    // c_s = argmin_{p ∈ O_s^{t_b}} ‖p − O_m^{t_b}‖
    let (cs_index, _) = slave_at_tb
        .iter()
        .enumerate()
        .map(|(i, p)| (i, master_tree.nearest(p).distance_sq))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or_else(|| view.degenerate("empty slave model"))?;
    let c_s = slave_at_tb[cs_index];
    let cs_in_slave = slave_points[cs_index];
    // z_s: the direction of c_s^{(t_b)} − c_s^{(t_b − Δt)}, c_s^{(t)} carried by the slave's pose.
    let slave_track = view.track(&s.slave)?;
    let t_b = view.pose(&s.slave, tb)?.t_s;
    let mut z = None;
    for (_, p) in frames_between(slave_track, 0, tb)
        .collect::<Vec<_>>()
        .into_iter()
        .rev()
    {
        if t_b - p.t_s > params.pre_contact_max_s {
            break;
        }
        let d = c_s - p.pose * cs_in_slave;
        if d.norm() >= params.pre_contact_distance_m {
            z = Some(d.normalize());
            break;
        }
    }
    let c_m_index = master_tree.nearest(&c_s).index;
    let c_m = master_at_tb[c_m_index];
    // Without pre-contact motion (the tool starts in contact), approach along the contact normal.
    let z = match z {
        Some(z) => z,
        None if (c_m - c_s).norm() > 1e-6 => (c_m - c_s).normalize(),
        None => return Err(view.degenerate("no pre-contact motion and no contact normal")),
    };
    // x_s: towards the farthest point of O_s perpendicular to z_s (within 3° of it).
    let perpendicular = |p: &Point3<f64>| {
        let v = p - c_s;
        v - z * z.dot(&v)
    };
    let x_point = slave_at_tb
        .iter()
        .filter(|p| {
            let v = *p - c_s;
            v.norm() > 1e-6 && z.dot(&v).abs() <= 0.05 * v.norm()
        })
        .max_by(|a, b| (*a - c_s).norm().total_cmp(&(*b - c_s).norm()))
        .or_else(|| {
            slave_at_tb
                .iter()
                .max_by(|a, b| perpendicular(a).norm().total_cmp(&perpendicular(b).norm()))
        })
        .ok_or_else(|| view.degenerate("empty slave model"))?;
    let x = perpendicular(x_point);
    if x.norm() < 1e-6 {
        return Err(view.degenerate("the slave has no extent perpendicular to its approach"));
    }
    let x = x.normalize();
    let y = z.cross(&x);
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        Matrix3::from_columns(&[x, y, z]),
    ));
    let camera_from_skp = Isometry3::from_parts(Translation3::from(c_s.coords), rotation);
    let camera_from_mkp = Isometry3::from_parts(Translation3::from(c_m.coords), rotation);
    Ok((
        camera_from_master.inverse() * camera_from_mkp,
        camera_from_slave.inverse() * camera_from_skp,
    ))
}

/// χ of a manipulation for given keypoint frames: the last `approach_path_m` of the slave
/// keypoint's path before t_b, then the contact to t_e, the slave keypoint in the master one.
pub fn manipulation_waypoints(
    view: &SegmentView<'_>,
    master_keypoint: &Isometry3<f64>,
    slave_keypoint: &Isometry3<f64>,
    params: &ExtractionParams,
) -> Result<ManipulationInteraction, LearnError> {
    let s = view.segment;
    let slave = view.track(&s.slave)?;
    let master = view.track(&s.master)?;
    let path: Vec<(u32, Point3<f64>)> = frames_between(slave, 0, s.begin_frame)
        .map(|(f, p)| {
            (
                f,
                Point3::from((p.pose * slave_keypoint).translation.vector),
            )
        })
        .collect();
    let start = path_start(&path, s.begin_frame, params.approach_path_m);
    // Where the demonstrator last put the master down (else the recording's start).
    let since = view
        .demo
        .segments
        .iter()
        .filter(|o| o.phase == Phase::Grasp && o.master == s.master && o.end_frame < s.begin_frame)
        .map(|o| o.end_frame + 1)
        .max()
        .unwrap_or(0);
    let still = still_pose(master, s.begin_frame, s.end_frame)
        .or_else(|| still_pose_through_jumps(master, since, s.begin_frame, s.end_frame));
    let mut poses = Vec::new();
    for (f, p) in frames_between(slave, start, s.end_frame) {
        let camera_from_master = match &still {
            Some(pose) => *pose,
            None => {
                master
                    .at(f)
                    .or_else(|| master.at_or_before(f).map(|(_, p)| p))
                    .ok_or_else(|| LearnError::MissingTrack {
                        demo: view.demo_index,
                        segment: s.index,
                        entity: s.master.clone(),
                        frame: f,
                    })?
                    .pose
            }
        };
        poses.push(TimedPose {
            t_s: p.t_s,
            pose: (camera_from_master * master_keypoint).inverse() * p.pose * slave_keypoint,
        });
    }
    let poses = without_slips(poses);
    if poses.len() < 2 {
        return Err(view.degenerate("fewer than two frames with both objects tracked"));
    }
    Ok(ManipulationInteraction {
        master_keypoint: *master_keypoint,
        slave_keypoint: *slave_keypoint,
        waypoints: compress(&poses, params)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(poses: &[Isometry3<f64>]) -> EntityTrack {
        EntityTrack {
            name: "mark".into(),
            frames: (0..poses.len() as u32).collect(),
            poses_in_camera: poses
                .iter()
                .enumerate()
                .map(|(i, p)| TimedPose {
                    t_s: i as f64 * 0.1,
                    pose: *p,
                })
                .collect(),
        }
    }

    #[test]
    fn a_master_whose_track_jumps_off_late_keeps_its_pose_and_a_pushed_one_has_none() {
        let at = Isometry3::translation(-0.022, 0.023, 0.781);
        // Still for 82 frames, then the track jumps 8 cm and 40° and stays there 8 frames: 8 of
        // the manipulation's 11.
        let slid = Isometry3::from_parts(
            Translation3::new(0.05, -0.05, 0.87),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.7),
        );
        let poses: Vec<Isometry3<f64>> = (0..90).map(|i| if i < 82 { at } else { slid }).collect();
        let t = track(&poses);
        assert!(
            still_pose(&t, 79, 89).is_none(),
            "the segment alone shows no still pose"
        );
        let p = still_pose_through_jumps(&t, 0, 79, 89).expect("still through the jump");
        assert!((p.translation.vector - at.translation.vector).norm() < 1e-9);
        // Pushed: it leaves its pose 4 mm a frame (the same 12 frames off at the end).
        let pushed: Vec<Isometry3<f64>> = (0..90)
            .map(|i| {
                let moved = 0.004 * f64::from((i - 77).max(0));
                Isometry3::translation(-0.022 + moved, 0.023, 0.781)
            })
            .collect();
        assert!(still_pose_through_jumps(&track(&pushed), 0, 70, 89).is_none());
    }

    #[test]
    fn a_tracker_slip_off_the_path_is_dropped_and_a_fast_smooth_motion_is_kept() {
        let timed = |ps: &[Isometry3<f64>]| -> Vec<TimedPose> {
            ps.iter()
                .enumerate()
                .map(|(i, p)| TimedPose {
                    t_s: i as f64 * 0.1,
                    pose: *p,
                })
                .collect()
        };
        // A push along z at 1 cm a frame; frame 6 jumps 15 cm across and frames 12–13 turn
        // 80° about z and back.
        let mut poses: Vec<Isometry3<f64>> = (0..20)
            .map(|i| Isometry3::translation(0.0, 0.02, -0.1 + 0.01 * f64::from(i)))
            .collect();
        poses[6].translation.vector.y += 0.15;
        for p in &mut poses[12..14] {
            p.rotation = UnitQuaternion::from_euler_angles(0.0, 0.0, 1.4);
        }
        let kept = without_slips(timed(&poses));
        let times: Vec<i64> = kept.iter().map(|p| (p.t_s * 10.0).round() as i64).collect();
        let expected: Vec<i64> = (0..20).filter(|i| ![6, 12, 13].contains(i)).collect();
        assert_eq!(times, expected);
        // A fast smooth motion (6 cm a frame along a curve) and a steady turn stay whole.
        let fast: Vec<Isometry3<f64>> = (0..20)
            .map(|i| {
                let a = f64::from(i) * 0.3;
                Isometry3::from_parts(
                    Translation3::new(0.2 * a.cos(), 0.2 * a.sin(), 0.0),
                    UnitQuaternion::from_euler_angles(0.0, 0.0, a),
                )
            })
            .collect();
        assert_eq!(without_slips(timed(&fast)).len(), 20);
    }

    #[test]
    fn a_still_master_keeps_its_pose_through_a_few_refitted_frames_and_a_moving_one_has_none() {
        let at = Isometry3::translation(0.1, 0.0, 0.7);
        let turned = Isometry3::from_parts(
            Translation3::new(0.15, 0.04, 0.7),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 1.4),
        );
        // Twelve frames, two of them refitted a quarter turn off, the rest within 1.1 mm.
        let mut poses: Vec<Isometry3<f64>> = (0..12)
            .map(|i| Isometry3::translation(0.1 + 1e-4 * f64::from(i), 0.0, 0.7))
            .collect();
        poses[4] = turned;
        poses[5] = turned;
        let still = still_pose(&track(&poses), 0, 11).unwrap();
        assert!((still.translation.vector - at.translation.vector).norm() < 1.2e-3);
        assert!(still.rotation.angle() < 1e-9);
        // Only the frames asked for count: over frames 3–6 the turned pair is half.
        assert!(still_pose(&track(&poses), 3, 6).is_none());
        // Moved 1 cm a frame: not still.
        let moving: Vec<Isometry3<f64>> = (0..10)
            .map(|i| Isometry3::translation(0.1 + 0.01 * f64::from(i), 0.0, 0.7))
            .collect();
        assert!(still_pose(&track(&moving), 0, 9).is_none());
    }
}
