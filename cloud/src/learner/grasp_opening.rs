//! How far the fingers must open for a grasp: the width, across the fingers, of the part of
//! the object between them, plus clearance, but short of the object's next part on either side
//! (a drawer's front behind its handle). Measured on the object model in the grasp frame.

use nalgebra::{Isometry3, Point3};

use super::object_properties::{
    FINGER_DEPTH_M, FINGER_LENGTH_M, FINGER_THICKNESS_M, FINGER_TIP_M, MAX_OPENING_M,
};

/// Clearance on each side of the grasped part when the fingers come down over it (m).
const SIDE_CLEARANCE_M: f64 = 0.012;
/// Samples further apart than this across the fingers are separate parts (m).
pub(super) const PART_GAP_M: f64 = 0.004;
/// Least room between a finger's outer face and the next part (m).
const OUTER_CLEARANCE_M: f64 = 0.003;

/// Indices (first, last) in the sorted across-finger coordinates `ys` of the part between the
/// fingers: the samples joined, by gaps under [`PART_GAP_M`], to the one nearest the closing
/// centre. `None` when there are none.
fn part_indices(ys: &[f64]) -> Option<(usize, usize)> {
    let nearest = (0..ys.len()).min_by(|&a, &b| ys[a].abs().total_cmp(&ys[b].abs()))?;
    let (mut lo, mut hi) = (nearest, nearest);
    while lo > 0 && ys[lo] - ys[lo - 1] < PART_GAP_M {
        lo -= 1;
    }
    while hi + 1 < ys.len() && ys[hi + 1] - ys[hi] < PART_GAP_M {
        hi += 1;
    }
    Some((lo, hi))
}

/// The opening (m) for a grasp `object_from_gripper` (TCP frame: y closing, z approach) of the
/// object with surface samples `points_in_object`; `None` when no part lies between the fingers.
pub fn grasp_opening_m(
    points_in_object: &[Point3<f64>],
    object_from_gripper: &Isometry3<f64>,
) -> Option<f64> {
    let gripper_from_object = object_from_gripper.inverse();
    // Across-finger coordinates of the samples inside the slab the fingers sweep.
    let mut ys: Vec<f64> = points_in_object
        .iter()
        .map(|p| gripper_from_object * p)
        .filter(|p| {
            p.x.abs() <= FINGER_DEPTH_M / 2.0 + PART_GAP_M
                && p.z <= FINGER_TIP_M
                && p.z >= FINGER_TIP_M - FINGER_LENGTH_M
        })
        .map(|p| p.y)
        .collect();
    ys.sort_by(f64::total_cmp);
    let (lo, hi) = part_indices(&ys)?;
    let half = ys[lo].abs().max(ys[hi].abs());
    let mut width = (2.0 * (half + SIDE_CLEARANCE_M)).min(MAX_OPENING_M);
    // The next parts on either side bound the finger's outer face.
    let outside = ys[..lo]
        .iter()
        .chain(&ys[hi + 1..])
        .map(|y| y.abs())
        .fold(f64::INFINITY, f64::min);
    if outside.is_finite() {
        let room = 2.0 * (outside - FINGER_THICKNESS_M - OUTER_CLEARANCE_M);
        width = width.min(room.max(2.0 * half + 2.0 * OUTER_CLEARANCE_M));
    }
    Some(width)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    /// Samples of an axis-aligned box's volume (enough for the slab test).
    fn box_points(centre: [f64; 3], half: [f64; 3]) -> Vec<Point3<f64>> {
        let n = 12;
        let mut out = Vec::new();
        for i in 0..=n {
            for j in 0..=n {
                for k in 0..=n {
                    let f = |c: f64, h: f64, t: usize| c - h + 2.0 * h * t as f64 / n as f64;
                    out.push(Point3::new(
                        f(centre[0], half[0], i),
                        f(centre[1], half[1], j),
                        f(centre[2], half[2], k),
                    ));
                }
            }
        }
        out
    }

    #[test]
    fn a_handle_before_a_front_gets_a_narrow_opening() {
        // A bar 12 mm thick along x (along y 11 cm long), 4 cm in front of a wall; top-down grasp.
        let mut points = box_points([0.0, 0.0, 0.0], [0.006, 0.055, 0.006]);
        points.extend(box_points([-0.046, 0.0, 0.0], [0.006, 0.12, 0.05]));
        // TCP at the bar's centre, z down, closing axis along the object's x (towards the wall).
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0)
            * UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let grasp = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.0), down);
        let w = grasp_opening_m(&points, &grasp).unwrap();
        // Bar ±6 mm + 12 mm clearance each side = 36 mm; the wall at 40 mm allows 2·(40−15) = 50.
        assert!((w - 0.036).abs() < 1e-9, "{w}");
        // Nothing between the fingers: no opening.
        let away = Isometry3::translation(0.5, 0.5, 0.5) * grasp;
        assert!(grasp_opening_m(&points, &away).is_none());
    }
}
