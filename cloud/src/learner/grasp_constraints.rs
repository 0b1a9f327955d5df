//! Grasping constraints Φ_g (paper "Learning with hierarchical constraint representations",
//! (I)): the bounded region of each group of grasp keypoint frames (a task space region) is the
//! range of the group's frames. Two shapes:
//!
//! - **about the object's axis**: grasps whose headings spread more than 30° about the vertical
//!   axis of the object's bounding box and that are one grasp turned about that axis — a cup's wall
//!   grasped from any side. Region frame on the axis, the yaw range as the rotation bound about
//!   z, the common grasp as Tw_e (`region_from_grasp`);
//! - **a box**: the region frame at the mean grasp, per-axis ranges of translation and roll /
//!   pitch / yaw of the grasps around it.
//!
//! One grasp gives a region of zero extent: the demonstrated grasp itself.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use fmimic_shared::geometry::average_poses;
use fmimic_shared::model::{GraspRegion, KeypointFrame, ObjectProperties};
use fmimic_shared::reasoner::GraspGroup;

use super::LearnError;

/// Spread of the grasps' angles about the axis beyond which they may be an axial region (rad).
const MIN_AXIAL_SPREAD_RAD: f64 = 0.52;
/// Turned back about the axis, the grasps must agree this well to be one grasp (m, rad).
const AXIAL_POSITION_TOLERANCE_M: f64 = 0.015;
const AXIAL_ROTATION_TOLERANCE_RAD: f64 = 0.44;

fn rz(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle)
}

/// Wraps an angle to (−π, π].
fn wrap(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

fn ranges(values: impl Iterator<Item = [f64; 3]>) -> [[f64; 2]; 3] {
    let mut r = [[f64::INFINITY, f64::NEG_INFINITY]; 3];
    for v in values {
        for k in 0..3 {
            r[k][0] = r[k][0].min(v[k]);
            r[k][1] = r[k][1].max(v[k]);
        }
    }
    r
}

fn average(poses: &[Isometry3<f64>]) -> Result<Isometry3<f64>, LearnError> {
    average_poses(poses, None).map_err(|source| LearnError::Geometry {
        what: format!(
            "grasp region of {} grasps (quaternion norms {:?})",
            poses.len(),
            poses
                .iter()
                .map(|p| p.rotation.quaternion().norm())
                .collect::<Vec<_>>()
        ),
        source,
    })
}

fn axial_region(
    group: &GraspGroup,
    index: u32,
    grasps: &[Isometry3<f64>],
    object: &ObjectProperties,
) -> Result<Option<GraspRegion>, LearnError> {
    if grasps.len() < 2 {
        return Ok(None);
    }
    let c = object.object_from_bbox.translation.vector;
    let axis_point = Vector3::new(c.x, c.y, 0.0);
    // ψ_i: the grasp's heading about the axis, from its x axis (its y axis when x is near
    // vertical) projected on the horizontal plane — grasps on the axis turn only that way.
    let psi: Vec<f64> = grasps
        .iter()
        .map(|g| {
            let x = g.rotation * Vector3::x();
            let h = if x.xy().norm() > 0.3 {
                x
            } else {
                g.rotation * Vector3::y()
            };
            h.y.atan2(h.x)
        })
        .collect();
    // Circular mean and the range around it.
    let (s, co) = psi
        .iter()
        .fold((0.0, 0.0), |(s, c), a| (s + a.sin(), c + a.cos()));
    let mid = s.atan2(co);
    let offsets: Vec<f64> = psi.iter().map(|a| wrap(a - mid)).collect();
    let (lo, hi) = offsets
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &a| {
            (l.min(a), h.max(a))
        });
    if hi - lo < MIN_AXIAL_SPREAD_RAD {
        return Ok(None);
    }
    // Each grasp turned back to the axis frame: w_i = (T(c) R_z(ψ_i))⁻¹ g_i.
    let w: Vec<Isometry3<f64>> = grasps
        .iter()
        .zip(&psi)
        .map(|(g, a)| (Isometry3::from_parts(Translation3::from(axis_point), rz(*a))).inverse() * g)
        .collect();
    let mean = average(&w)?;
    let tight = w.iter().all(|x| {
        (x.translation.vector - mean.translation.vector).norm() <= AXIAL_POSITION_TOLERANCE_M
            && x.rotation.angle_to(&mean.rotation) <= AXIAL_ROTATION_TOLERANCE_RAD
    });
    if !tight {
        return Ok(None);
    }
    let translation = ranges(
        w.iter()
            .map(|x| (x.translation.vector - mean.translation.vector).into()),
    );
    Ok(Some(GraspRegion {
        group: index,
        part: group.part.clone(),
        object_from_region: Isometry3::from_parts(Translation3::from(axis_point), rz(mid)),
        region_from_grasp: mean,
        translation_bounds_m: translation,
        rotation_bounds_rad: [[0.0, 0.0], [0.0, 0.0], [lo, hi]],
    }))
}

/// A parallel-jaw grasp turned half about its approach axis (z) is the same grasp: the fingers
/// swap. Each grasp is taken in whichever of its two forms is nearer the first grasp's
/// rotation, so that averaging two demos that held a handle the same way but with the gripper
/// turned 180° gives that grasp, not one turned 90° (closing along the handle).
pub fn fold_finger_swaps(grasps: &[Isometry3<f64>]) -> Vec<Isometry3<f64>> {
    let Some(reference) = grasps.first().map(|g| g.rotation) else {
        return Vec::new();
    };
    let swap = Isometry3::from_parts(Translation3::identity(), rz(std::f64::consts::PI));
    grasps
        .iter()
        .map(|g| {
            let swapped = g * swap;
            if swapped.rotation.angle_to(&reference) < g.rotation.angle_to(&reference) {
                swapped
            } else {
                *g
            }
        })
        .collect()
}

/// The region of one group of grasps (`grasps`: every grasp frame, `group.members` their T_n).
pub fn grasp_region(
    group: &GraspGroup,
    index: u32,
    grasps: &[KeypointFrame],
    object: &ObjectProperties,
) -> Result<GraspRegion, LearnError> {
    let members: Vec<Isometry3<f64>> = grasps
        .iter()
        .filter(|g| group.members.contains(&g.index))
        .map(|g| g.object_from_keypoint)
        .collect();
    let members = fold_finger_swaps(&members);
    if let Some(region) = axial_region(group, index, &members, object)? {
        return Ok(region);
    }
    let mean = average(&members)?;
    let relative: Vec<Isometry3<f64>> = members.iter().map(|g| mean.inverse() * g).collect();
    let translation = ranges(relative.iter().map(|r| r.translation.vector.into()));
    let rotation = ranges(relative.iter().map(|r| {
        let (roll, pitch, yaw) = r.rotation.euler_angles();
        [roll, pitch, yaw]
    }));
    Ok(GraspRegion {
        group: index,
        part: group.part.clone(),
        object_from_region: mean,
        region_from_grasp: Isometry3::identity(),
        translation_bounds_m: translation,
        rotation_bounds_rad: rotation,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cup() -> ObjectProperties {
        ObjectProperties {
            name: "cup".into(),
            category: "cup".into(),
            bbox_size_m: [0.06, 0.06, 0.09],
            object_from_bbox: Isometry3::translation(0.0, 0.0, 0.045),
            mesh: None,
            perceived_symmetry: None,
        }
    }

    /// A top-down grasp of a cup's wall from the side at angle `a`.
    fn wall_grasp(index: u32, a: f64) -> KeypointFrame {
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        KeypointFrame {
            index,
            object: "cup".into(),
            object_from_keypoint: Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.06), rz(a))
                * Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.0), down),
        }
    }

    #[test]
    fn grasps_around_a_cup_make_one_region_about_its_axis() {
        let grasps: Vec<KeypointFrame> = [0.1, 1.3, 2.4, -1.0]
            .iter()
            .enumerate()
            .map(|(i, a)| wall_grasp(i as u32 + 1, *a))
            .collect();
        let group = GraspGroup {
            part: "side".into(),
            members: vec![1, 2, 3, 4],
        };
        let region = grasp_region(&group, 0, &grasps, &cup()).unwrap();
        // The grasp at 2.4 rad is the one at 2.4 − π with the fingers swapped: −1.0 .. 1.3.
        let [lo, hi] = region.rotation_bounds_rad[2];
        assert!((hi - lo - 2.3).abs() < 1e-9, "{lo} {hi}");
        // Every demonstrated grasp is inside the region (up to the finger swap) …
        let swap = Isometry3::from_parts(Translation3::identity(), rz(std::f64::consts::PI));
        for g in &grasps {
            let found = (0..=200).any(|k| {
                let p = region.grasp_at([0.5, 0.5, 0.5, 0.5, 0.5, k as f64 / 200.0]);
                [g.object_from_keypoint, g.object_from_keypoint * swap]
                    .iter()
                    .any(|g| {
                        (p.translation.vector - g.translation.vector).norm() < 0.002
                            && p.rotation.angle_to(&g.rotation) < 0.03
                    })
            });
            assert!(found, "grasp T{} not in the region", g.index);
        }
        // … and a sample from it is a wall grasp: 6 cm up, on the axis.
        let p = region.grasp_at([0.5, 0.5, 0.5, 0.5, 0.5, 0.3]);
        assert!((p.translation.z - 0.06).abs() < 1e-9);
    }

    #[test]
    fn grasps_turned_half_about_the_approach_are_one_grasp() {
        // A handle grasped from above, closing along the object's x, by two demos whose
        // grippers are turned 180° about the approach: the region is that grasp, not the
        // average turned 90° (closing along the handle).
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        let g = |index: u32, yaw: f64, y: f64| KeypointFrame {
            index,
            object: "cup".into(),
            object_from_keypoint: Isometry3::from_parts(
                Translation3::new(0.05, y, 0.2),
                down * rz(std::f64::consts::FRAC_PI_2 + yaw),
            ),
        };
        let grasps = [g(1, 0.0, 0.20), g(2, std::f64::consts::PI, 0.19)];
        let group = GraspGroup {
            part: "top".into(),
            members: vec![1, 2],
        };
        let region = grasp_region(&group, 0, &grasps, &cup()).unwrap();
        let c = region.grasp_at([0.5; 6]);
        let closing = c.rotation * Vector3::y();
        let first = grasps[0].object_from_keypoint.rotation * Vector3::y();
        assert!(closing.dot(&first).abs() > 0.999, "closing axis {closing}");
        assert!((c.translation.y - 0.195).abs() < 1e-6);
        let [lo, hi] = region.rotation_bounds_rad[2];
        assert!(hi - lo < 1e-6, "yaw range {lo}..{hi}");
    }

    #[test]
    fn one_grasp_is_a_region_of_zero_extent() {
        let grasps = [wall_grasp(1, 0.7)];
        let group = GraspGroup {
            part: "side".into(),
            members: vec![1],
        };
        let region = grasp_region(&group, 0, &grasps, &cup()).unwrap();
        let p = region.grasp_at([0.9; 6]);
        assert!(
            (p.translation.vector - grasps[0].object_from_keypoint.translation.vector).norm()
                < 1e-9
        );
        assert!(
            p.rotation
                .angle_to(&grasps[0].object_from_keypoint.rotation)
                < 1e-9
        );
    }
}
