//! Seating a demonstrated grasp for the robot's parallel-jaw fingers.
//!
//! The paper's grasp frame from hand keypoints ("Interaction estimation": the grasp point is
//! the midpoint of the thumb and index tips) is where a person pinched. A parallel-jaw gripper
//! at that frame differs from the hand in two ways, both measured here on the object model in
//! the grasp frame (TCP frame: y closing, z approach):
//!
//! 1. **Its fingertips reach [`FINGER_TIP_M`] past the TCP.** Where the part the person
//!    pinched ends short of that and a wider part follows (a peg's shaft under its grip block,
//!    a lid under its knob), the fingertips would close on the wider part, or land on it. The
//!    grasp is backed off along the approach until the tips stop [`TIP_CLEARANCE_M`] short of
//!    the wider part.
//! 2. **Its fingers centre the part they close on** across the closing axis. A grasp made off
//!    centre moves the object in the hand as the fingers close, by as much as it was off; a
//!    motion planned from the grasp frame then misses by that much (a peg in a hole with
//!    0.5 mm of clearance). The grasp frame is put where closing puts it: at the middle of the
//!    part between the fingers.
//!
//! Both are offsets in the grasp frame, `gripper_from_tcp`: the seated grasp is
//! `object_from_gripper * seat`, and the hand's track is seated by the same offset.

use nalgebra::{Isometry3, Point3, Translation3};

use super::grasp_opening::{PART_GAP_M, grasp_opening_m};
use super::keypoint_waypoint_extraction::GraspInteraction;
use super::object_properties::{
    FINGER_DEPTH_M, FINGER_LENGTH_M, FINGER_THICKNESS_M, FINGER_TIP_M, MAX_OPENING_M,
};

/// How far short of a wider part the fingertips stop (m).
pub const TIP_CLEARANCE_M: f64 = 0.002;
/// Half-height, along the approach, of the band at the grasp point whose samples are the part
/// the person pinched (m).
const BAND_M: f64 = 0.005;
/// A sample this far outside the pinched part across the fingers belongs to a wider part (m).
const WIDER_M: f64 = 0.001;
/// The most a grasp is backed off along its approach (m); a grasp needing more is left deep.
const MAX_BACK_OFF_M: f64 = 0.012;
/// The most a grasp is moved across the fingers (m): further off, the person held something
/// else than the part the samples show (a sparse model), and the grasp is left as it was.
const MAX_CENTRING_M: f64 = 0.01;

/// The seat of one grasp: the offsets applied and the resulting grasp frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Seat {
    /// How far the grasp was backed off along its approach (m).
    pub back_off_m: f64,
    /// How far it was moved along its closing axis (m, signed, in the grasp frame).
    pub centring_m: f64,
    /// `gripper_from_tcp`: the offset, in the demonstrated grasp frame.
    pub gripper_from_seated: Isometry3<f64>,
}

impl Seat {
    pub fn identity() -> Self {
        Self {
            back_off_m: 0.0,
            centring_m: 0.0,
            gripper_from_seated: Isometry3::identity(),
        }
    }
}

/// The seat of the grasp `object_from_gripper`, its fingers opened `open_width_m`, on the object
/// with surface samples `points_in_object`; the identity where nothing lies between the fingers
/// at the grasp point.
pub fn seat_grasp(
    points_in_object: &[Point3<f64>],
    object_from_gripper: &Isometry3<f64>,
    open_width_m: f64,
) -> Seat {
    let gripper_from_object = object_from_gripper.inverse();
    let half_open = open_width_m / 2.0;
    // Samples in the slab the fingers sweep as they close (across their depth, along x).
    let slab: Vec<Point3<f64>> = points_in_object
        .iter()
        .map(|p| gripper_from_object * p)
        .filter(|p| p.x.abs() <= FINGER_DEPTH_M / 2.0 + PART_GAP_M)
        .collect();
    // The extent across the fingers of what lies between them (within their opening) among
    // `samples`: where the closing fingers first touch, each from its side.
    let extent = |samples: &mut dyn Iterator<Item = &Point3<f64>>| {
        samples
            .filter(|p| p.y.abs() <= half_open)
            .fold(None, |e: Option<(f64, f64)>, p| {
                Some(e.map_or((p.y, p.y), |(lo, hi)| (lo.min(p.y), hi.max(p.y))))
            })
    };
    // The pinched part: what lies between the fingers in the band at the grasp point.
    let Some((lo, hi)) = extent(&mut slab.iter().filter(|p| p.z.abs() <= BAND_M)) else {
        return Seat::identity();
    };
    // 1. The nearest wider part beyond the band, between the fingers or under them, bounds how
    //    deep the tips may go.
    let reach = half_open + FINGER_THICKNESS_M;
    let wider = slab
        .iter()
        .filter(|p| {
            p.z > BAND_M && p.y.abs() <= reach && (p.y < lo - WIDER_M || p.y > hi + WIDER_M)
        })
        .map(|p| p.z)
        .fold(f64::INFINITY, f64::min);
    let needed = FINGER_TIP_M + TIP_CLEARANCE_M - wider;
    let back_off_m = if needed > 0.0 && needed <= MAX_BACK_OFF_M {
        needed
    } else {
        0.0
    };
    // 2. What lies between the finger pads once backed off, centred across them.
    let centring_m = extent(&mut slab.iter().filter(|p| {
        let z = p.z + back_off_m;
        (FINGER_TIP_M - FINGER_LENGTH_M..=FINGER_TIP_M).contains(&z)
    }))
    .map(|(lo, hi)| (lo + hi) / 2.0)
    .filter(|m| m.abs() <= MAX_CENTRING_M)
    .unwrap_or(0.0);
    Seat {
        back_off_m,
        centring_m,
        gripper_from_seated: Translation3::new(0.0, centring_m, -back_off_m).into(),
    }
}

/// `grasp` seated on the object with surface samples `points_in_object`: its frame, its
/// approach (each pose offset alike, so it still ends at the identity) and the hand's offset.
pub fn seated(
    grasp: GraspInteraction,
    points_in_object: &[Point3<f64>],
) -> (GraspInteraction, Seat) {
    let open_width_m =
        grasp_opening_m(points_in_object, &grasp.object_from_gripper).unwrap_or(MAX_OPENING_M);
    let seat = seat_grasp(points_in_object, &grasp.object_from_gripper, open_width_m);
    let o = seat.gripper_from_seated;
    let approach = grasp
        .approach
        .into_iter()
        .map(|mut w| {
            w.master_keypoint_from_slave_keypoint =
                o.inverse() * w.master_keypoint_from_slave_keypoint * o;
            w
        })
        .collect();
    let out = GraspInteraction {
        frame: grasp.frame,
        object_from_gripper: grasp.object_from_gripper * o,
        approach,
        hand_from_grasp: grasp.hand_from_grasp * o,
    };
    (out, seat)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::UnitQuaternion;

    /// Samples on an axis-aligned box's surface, spacing about 1 mm.
    fn box_surface(centre: [f64; 3], half: [f64; 3]) -> Vec<Point3<f64>> {
        let mut out = Vec::new();
        let steps = |h: f64| ((2.0 * h) / 0.001).ceil() as usize;
        let (nx, ny, nz) = (steps(half[0]), steps(half[1]), steps(half[2]));
        for i in 0..=nx {
            for j in 0..=ny {
                for k in 0..=nz {
                    if i != 0 && i != nx && j != 0 && j != ny && k != 0 && k != nz {
                        continue;
                    }
                    let f =
                        |c: f64, h: f64, t: usize, n: usize| c - h + 2.0 * h * t as f64 / n as f64;
                    out.push(Point3::new(
                        f(centre[0], half[0], i, nx),
                        f(centre[1], half[1], j, ny),
                        f(centre[2], half[2], k, nz),
                    ));
                }
            }
        }
        out
    }

    /// A peg: a 4 × 4 × 3 cm shaft with a 2 × 1.6 × 3 cm grip block on top (object z up).
    fn peg() -> Vec<Point3<f64>> {
        let mut points = box_surface([0.0, 0.0, 0.015], [0.02, 0.02, 0.015]);
        points.extend(box_surface([0.0, 0.0, 0.045], [0.01, 0.008, 0.015]));
        points
    }

    /// A top-down grasp at `(x, y, z)` in the object, closing along the object's y.
    fn top_down(x: f64, y: f64, z: f64) -> Isometry3<f64> {
        // TCP z (approach) down = object −z; TCP y (closing) = object y.
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0)
                * UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::PI),
        )
    }

    #[test]
    fn a_pinch_low_on_a_grip_block_is_backed_off_above_the_shaft_and_centred() {
        // Pinched 2 mm below the block's middle and 0.9 mm off its centre across the fingers:
        // the tips (15 mm down) would reach 28 mm, under the shaft's top at 30 mm.
        let grasp = top_down(0.0, 0.0009, 0.043);
        let seat = seat_grasp(&peg(), &grasp, 0.052);
        // Backed off to tips 2 mm above the shaft: TCP at 30 + 15 + 2 = 47 mm.
        assert!((seat.back_off_m - 0.004).abs() < 2e-4, "{seat:?}");
        let seated = grasp * seat.gripper_from_seated;
        assert!((seated.translation.z - 0.047).abs() < 2e-4, "{seated:?}");
        // And centred on the block across the fingers (object y).
        assert!(seated.translation.y.abs() < 2e-4, "{seated:?}");
        assert!(seated.translation.x.abs() < 1e-9);
        assert!(seated.rotation.angle_to(&grasp.rotation) < 1e-12);
    }

    #[test]
    fn a_pinch_high_on_the_block_is_only_centred() {
        let grasp = top_down(0.0, -0.002, 0.05);
        let seat = seat_grasp(&peg(), &grasp, 0.052);
        assert_eq!(seat.back_off_m, 0.0, "{seat:?}");
        let seated = grasp * seat.gripper_from_seated;
        assert!(seated.translation.y.abs() < 2e-4, "{seated:?}");
        assert!((seated.translation.z - 0.05).abs() < 1e-12);
    }

    #[test]
    fn a_grasp_on_a_uniform_bar_and_one_on_nothing_are_left_as_they_are() {
        // A bar 1.2 cm across the fingers, 10 cm deep along the approach: no wider part.
        let bar = box_surface([0.0, 0.0, 0.0], [0.03, 0.006, 0.05]);
        let seat = seat_grasp(&bar, &top_down(0.0, 0.0, 0.02), 0.036);
        assert_eq!(seat.back_off_m, 0.0);
        assert!(seat.centring_m.abs() < 2e-4, "{seat:?}");
        let away = seat_grasp(&bar, &top_down(0.5, 0.5, 0.5), 0.036);
        assert_eq!(away, Seat::identity());
    }

    #[test]
    fn a_hollow_cup_held_across_is_centred_on_the_cup_not_on_a_wall() {
        // A cup 5.4 cm across (walls of 4 mm, open at the top) held across from the side, its
        // TCP 6 mm off the axis, the fingers opened 8 cm: they close on the outer walls.
        let mut cup = Vec::new();
        for k in 0..12 {
            let a = std::f64::consts::TAU * k as f64 / 12.0;
            let wall = box_surface([0.0, 0.0, 0.05], [0.002, 0.007, 0.05]);
            let turn = UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), a);
            cup.extend(
                wall.into_iter()
                    .map(|p| turn * Point3::new(p.x + 0.025, p.y, p.z)),
            );
        }
        // Approach along the object's −x (TCP z), closing along its y, at mid height.
        let side = Isometry3::from_parts(
            Translation3::new(0.0, 0.006, 0.05),
            UnitQuaternion::from_euler_angles(0.0, -std::f64::consts::FRAC_PI_2, 0.0),
        );
        let seat = seat_grasp(&cup, &side, 0.08);
        let seated = side * seat.gripper_from_seated;
        assert!(seated.translation.y.abs() < 1e-3, "{seat:?}");
        assert_eq!(seat.back_off_m, 0.0, "{seat:?}");
    }
}
