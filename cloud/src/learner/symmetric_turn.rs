//! Uniform keypoint frames on rotationally symmetric objects across demos (paper: Φ_s, Φ_g
//! from the interactions of all demos with the uniform ℱ of the first). A keypoint frame on
//! an object symmetric about its z axis is defined in its canonical frame, whose turn about
//! the axis is a convention (the world's x, `canonical_pose`), not a property of the object:
//! the first demo's ℱ put on another demo's objects sits wherever that convention puts it, not
//! where that demo's slave met the master (one pour comes from the target's left, another
//! from its right; the same world x lands on other sides of both cups). Each further demo's ℱ_m
//! and ℱ_s are turned about their objects' axes, `ℱ' = R_z(ψ) · ℱ`, by the turns ψ_m, ψ_s that
//! bring its constrained motion ([`constrained_part`]) closest to the first demo's (mean path
//! distance). An object whose symmetry is a finite set of turns about its z axis (a cup of 12
//! wall panels, whose common symmetry over several models is the quarter turns) is round to
//! the demonstrator as well: its canonical frame is the nearest of those turns to the world's,
//! and the demos come at it from any side ([`turns_about_z`]). Its waypoints follow without re-tracking: χ = ℱ_m⁻¹ · x_W^m⁻¹ · x_W^s · ℱ_s, so
//! `χ' = ℱ_m'⁻¹ · ℱ_m · χ · ℱ_s⁻¹ · ℱ_s'`.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use fmimic_shared::model::{Symmetry, Waypoint};

use super::constrained_motion::constrained_part;
use super::keypoint_waypoint_extraction::ManipulationInteraction;
use crate::reasoner::offline::trajectory_families::{mean_rotation, path_distance};

/// The coarse grid of turns (radians between values), then the fine one about its best.
const COARSE_STEP_RAD: f64 = 10.0 * std::f64::consts::PI / 180.0;
const FINE_STEP_RAD: f64 = 1.0 * std::f64::consts::PI / 180.0;

/// A rotation this close to z is a turn about z (its axis' x, y; radians of its angle below
/// which it is no turn at all).
const AXIS_TOLERANCE: f64 = 1e-6;
/// A symmetry's quaternion this close to (0, 0, ±1, 0) is the half turn about z.
const HALF_TURN_TOLERANCE: f64 = 1e-3;

/// Whether `symmetry` is about the object's z axis only: every rotation about z, or a finite
/// set of turns about it.
pub fn turns_about_z(symmetry: &Symmetry) -> bool {
    match symmetry {
        Symmetry::AboutZ => true,
        Symmetry::Spherical => false,
        Symmetry::Finite { rotations_xyzw } => {
            !rotations_xyzw.is_empty()
                && rotations_xyzw
                    .iter()
                    .all(|q| q[0].abs() < AXIS_TOLERANCE && q[1].abs() < AXIS_TOLERANCE)
        }
    }
}

/// Of the frames a master with a finite symmetry about z alone keeps (its turns `S`, and the
/// identity), the one nearest its slave's at the end of the first demo's motion, given
/// `slave_from_master` then: `S` when it is not the identity. Mating parts share their frame
/// convention (a peg's model and its hole's), so this is the frame a master of another shape
/// on a scene, whose perceived model keeps no such turn (`applicable_symmetry`), is met in: the
/// hexagonal demo peg's half turn would put an arch peg into its hole turned half.
pub fn mating_turn(
    symmetry: &Symmetry,
    slave_from_master: &UnitQuaternion<f64>,
) -> Option<UnitQuaternion<f64>> {
    let turns = fmimic_shared::model::z_turns(symmetry)?;
    let off = |s: &UnitQuaternion<f64>| (slave_from_master * s).angle();
    turns
        .into_iter()
        .map(|a| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a))
        .filter(|s| off(s) + 1e-9 < off(&UnitQuaternion::identity()))
        .min_by(|a, b| off(a).total_cmp(&off(b)))
}

/// The half turn about z, when it is the whole of `symmetry` (a brush with its post in the
/// middle of its head, a rectangular tray): such an object is no round one, a person holds it
/// one way or the other, so its ℱ is put on the one copy or the other ([`align_copies`]), not
/// turned through every angle.
pub fn lone_half_turn(symmetry: &Symmetry) -> Option<Isometry3<f64>> {
    match symmetry {
        Symmetry::Finite { rotations_xyzw } if rotations_xyzw.len() == 1 => {
            let q = rotations_xyzw[0];
            let half = q[0].abs() < HALF_TURN_TOLERANCE
                && q[1].abs() < HALF_TURN_TOLERANCE
                && q[3].abs() < HALF_TURN_TOLERANCE;
            half.then(|| turn(std::f64::consts::PI))
        }
        _ => None,
    }
}

fn turn(psi: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Default::default(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), psi),
    )
}

/// `interaction` with ℱ_m turned by `psi_m` about the master's z and ℱ_s by `psi_s` about the
/// slave's.
pub fn turned(
    interaction: &ManipulationInteraction,
    psi_m: f64,
    psi_s: f64,
) -> ManipulationInteraction {
    reframed(interaction, &turn(psi_m), &turn(psi_s))
}

/// `interaction` with ℱ_m moved to `m · ℱ_m` and ℱ_s to `s · ℱ_s` (m, s in the objects' frames:
/// a turn about the axis, a symmetric copy), χ following.
pub fn reframed(
    interaction: &ManipulationInteraction,
    m: &Isometry3<f64>,
    s: &Isometry3<f64>,
) -> ManipulationInteraction {
    let master_keypoint = m * interaction.master_keypoint;
    let slave_keypoint = s * interaction.slave_keypoint;
    let left = master_keypoint.inverse() * interaction.master_keypoint;
    let right = interaction.slave_keypoint.inverse() * slave_keypoint;
    ManipulationInteraction {
        master_keypoint,
        slave_keypoint,
        waypoints: interaction
            .waypoints
            .iter()
            .map(|w| Waypoint {
                t_s: w.t_s,
                master_keypoint_from_slave_keypoint: left
                    * w.master_keypoint_from_slave_keypoint
                    * right,
            })
            .collect(),
    }
}

/// Every demo after the first with ℱ_m and ℱ_s on whichever copy of its master and slave
/// (`object_from_copy`, [`super::object_symmetry::model_yaw_copies`]; the object itself or
/// one of its copies) brings its constrained motion closest to the first's: the tracker may have fitted
/// either copy of such an object in each demo, and the motion tells which one the demonstrator
/// treated as the first demo's. `None` for an object without a copy.
/// The motion is compared by its path and its orientation (`COPY_ROTATION_WEIGHT_M_PER_RAD`): a
/// brush's copy moves its keypoint 7 cm across the head, as far as another demo's lane lies
/// from the first's, but turns the brush about — the copies of master and slave that hold the
/// tool as the first demo did are the candidates, and the path tells the master's from the
/// slave's.
pub fn align_copies(
    demos: Vec<ManipulationInteraction>,
    master_copies: &[Vec<Isometry3<f64>>],
    slave_copies: &[Vec<Isometry3<f64>>],
) -> Vec<ManipulationInteraction> {
    let Some(first) = demos.first().cloned() else {
        return demos;
    };
    let reference = constrained_part(&first.waypoints);
    let reference_rotation = mean_rotation(&rotations(&reference));
    let reference = positions(&reference);
    let options = |copies: Option<&Vec<Isometry3<f64>>>| {
        let mut o = vec![Isometry3::identity()];
        o.extend(copies.into_iter().flatten().copied());
        o
    };
    demos
        .into_iter()
        .enumerate()
        .map(|(i, d)| {
            if i == 0 {
                return d;
            }
            let mut best = (f64::INFINITY, d.clone());
            for m in options(master_copies.get(i)) {
                for s in options(slave_copies.get(i)) {
                    let r = reframed(&d, &m, &s);
                    let part = constrained_part(&r.waypoints);
                    let turned = mean_rotation(&rotations(&part)).angle_to(&reference_rotation);
                    let e = path_distance(&positions(&part), &reference)
                        + COPY_ROTATION_WEIGHT_M_PER_RAD * turned;
                    if e < best.0 {
                        best = (e, r);
                    }
                }
            }
            best.1
        })
        .collect()
}

/// What a turn of the slave against the master counts in [`align_copies`], metres of path per
/// radian (a half turn: 16 cm).
const COPY_ROTATION_WEIGHT_M_PER_RAD: f64 = 0.05;

fn rotations(w: &[Waypoint]) -> Vec<UnitQuaternion<f64>> {
    w.iter()
        .map(|w| w.master_keypoint_from_slave_keypoint.rotation)
        .collect()
}

fn positions(w: &[Waypoint]) -> Vec<Point3<f64>> {
    w.iter()
        .map(|w| Point3::from(w.master_keypoint_from_slave_keypoint.translation.vector))
        .collect()
}

/// The turns `(ψ_m, ψ_s)` (radians; 0 about an axis whose object is not symmetric) that bring
/// `demo`'s constrained motion closest to `first`'s, and that distance (m): a coarse grid over
/// the full turn, then a fine one about its best.
pub fn best_turns(
    first: &ManipulationInteraction,
    demo: &ManipulationInteraction,
    master_symmetric: bool,
    slave_symmetric: bool,
) -> (f64, f64, f64) {
    let reference = positions(&constrained_part(&first.waypoints));
    let error = |psi_m: f64, psi_s: f64| {
        let t = turned(demo, psi_m, psi_s);
        path_distance(&positions(&constrained_part(&t.waypoints)), &reference)
    };
    let grid = |centre: f64, half: f64, step: f64, on: bool| -> Vec<f64> {
        if !on {
            return vec![0.0];
        }
        let n = (half / step).round() as i32;
        (-n..=n).map(|i| centre + f64::from(i) * step).collect()
    };
    let search = |cm: f64, cs: f64, half: f64, step: f64| {
        let mut best = (cm, cs, f64::INFINITY);
        for &m in &grid(cm, half, step, master_symmetric) {
            for &s in &grid(cs, half, step, slave_symmetric) {
                let e = error(m, s);
                if e < best.2 {
                    best = (m, s, e);
                }
            }
        }
        best
    };
    let pi = std::f64::consts::PI;
    let coarse = search(0.0, 0.0, pi - COARSE_STEP_RAD / 2.0, COARSE_STEP_RAD);
    let fine = search(coarse.0, coarse.1, COARSE_STEP_RAD, FINE_STEP_RAD);
    let wrap = |a: f64| (a + pi).rem_euclid(2.0 * pi) - pi;
    (wrap(fine.0), wrap(fine.1), fine.2)
}

/// Every demo after the first turned onto it ([`best_turns`]); the first as it is. Without a
/// symmetric master or slave, the demos as they are.
pub fn align_to_first(
    demos: Vec<ManipulationInteraction>,
    master_symmetric: bool,
    slave_symmetric: bool,
) -> Vec<ManipulationInteraction> {
    if !(master_symmetric || slave_symmetric) || demos.len() < 2 {
        return demos;
    }
    let first = demos[0].clone();
    demos
        .into_iter()
        .enumerate()
        .map(|(i, d)| {
            if i == 0 {
                return d;
            }
            let (m, s, _) = best_turns(&first, &d, master_symmetric, slave_symmetric);
            turned(&d, m, s)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    /// A slave keypoint 2 cm off the slave's axis coming down onto a symmetric master off its
    /// axis and sliding across it.
    fn demo() -> ManipulationInteraction {
        let master_keypoint = Isometry3::from_parts(
            Translation3::new(0.05, 0.0, 0.06),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        );
        let slave_keypoint = Isometry3::translation(0.0, 0.02, 0.0);
        let waypoints = (0..30)
            .map(|i| {
                let s = f64::from(i) / 29.0;
                // The slave in the master's object frame: down 6 cm at x = 8 cm, then across.
                let p = if s < 0.5 {
                    Vector3::new(0.08, 0.0, 0.2 - 0.12 * s)
                } else {
                    Vector3::new(0.08, 0.08 * (s - 0.5), 0.14)
                };
                Waypoint {
                    t_s: 0.1 * f64::from(i),
                    master_keypoint_from_slave_keypoint: master_keypoint.inverse()
                        * Isometry3::translation(p.x, p.y, p.z)
                        * slave_keypoint,
                }
            })
            .collect();
        ManipulationInteraction {
            master_keypoint,
            slave_keypoint,
            waypoints,
        }
    }

    #[test]
    fn a_demo_on_the_turned_copy_of_its_master_is_put_back_on_the_first_ones() {
        let first = demo();
        // The master's copy: a half turn about the vertical through (0.07, 0, 0).
        let copy = Isometry3::rotation_wrt_point(
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI),
            Point3::new(0.07, 0.0, 0.0),
        );
        // The same motion, with the master tracked as its copy: the first demo's ℱ_m put on it
        // sits on the copy, so the waypoints are the motion seen from the other end.
        let seen = reframed(&first, &copy, &Isometry3::identity());
        let before = path_distance(&positions(&seen.waypoints), &positions(&first.waypoints));
        assert!(before > 0.02, "{before}");
        let aligned = align_copies(
            vec![first.clone(), seen.clone()],
            &[vec![], vec![copy]],
            &[vec![], vec![]],
        );
        let after = path_distance(
            &positions(&aligned[1].waypoints),
            &positions(&first.waypoints),
        );
        assert!(after < 1e-9, "{after}");
        assert!(
            (aligned[1].master_keypoint.translation.vector
                - first.master_keypoint.translation.vector)
                .norm()
                < 1e-9
        );
        // Without a copy, the demo is kept as it is.
        let kept = align_copies(
            vec![first, seen.clone()],
            &[vec![], vec![]],
            &[vec![], vec![]],
        );
        assert_eq!(kept[1], seen);
    }

    #[test]
    fn symmetries_about_z_are_told_from_others() {
        assert!(turns_about_z(&Symmetry::AboutZ));
        assert!(!turns_about_z(&Symmetry::Spherical));
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let quarter = Symmetry::Finite {
            rotations_xyzw: vec![[0.0, 0.0, h, h], [0.0, 0.0, 1.0, 0.0]],
        };
        assert!(turns_about_z(&quarter));
        // A cube's symmetry has turns about x too.
        let cube = Symmetry::Finite {
            rotations_xyzw: vec![[0.0, 0.0, h, h], [h, 0.0, 0.0, h]],
        };
        assert!(!turns_about_z(&cube));
        assert!(!turns_about_z(&Symmetry::Finite {
            rotations_xyzw: vec![]
        }));
        // The half turn alone is a copy, not a round object; with the quarter turns it is none.
        let half = Symmetry::Finite {
            rotations_xyzw: vec![[0.0, 0.0, 1.0, 0.0]],
        };
        let copy = lone_half_turn(&half).unwrap();
        assert!((copy * Point3::new(1.0, 0.0, 0.0) - Point3::new(-1.0, 0.0, 0.0)).norm() < 1e-12);
        assert!(lone_half_turn(&quarter).is_none());
        assert!(lone_half_turn(&Symmetry::AboutZ).is_none());
    }

    #[test]
    fn a_half_turned_peg_is_met_in_the_frame_nearest_its_hole() {
        let half = Symmetry::Finite {
            rotations_xyzw: vec![[0.0, 0.0, 1.0, 0.0]],
        };
        // Held turned 170° from the board's frame: the half turn brings it to 10° off.
        let turned = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 170f64.to_radians());
        let s = mating_turn(&half, &turned).unwrap();
        assert!(((turned * s).angle() - 10f64.to_radians()).abs() < 1e-9);
        // Already 20° off: no turn; no finite symmetry about z: none either.
        let near = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 20f64.to_radians());
        assert!(mating_turn(&half, &near).is_none());
        assert!(mating_turn(&Symmetry::AboutZ, &turned).is_none());
    }

    #[test]
    fn a_demo_seen_in_turned_canonical_frames_is_turned_back_onto_the_first() {
        let first = demo();
        // The same motion with both objects' canonical frames turned by another convention:
        // the first demo's keypoint frames sit elsewhere on them, so the waypoints differ.
        let seen = turned(&first, -1.2, 0.5);
        let before = path_distance(&positions(&seen.waypoints), &positions(&first.waypoints));
        assert!(before > 0.02, "{before}");
        let (m, s, e) = best_turns(&first, &seen, true, true);
        // Turned back within one step of the fine grid (1°; turns about z compose by adding).
        assert!(
            (m - 1.2).abs() < FINE_STEP_RAD && (s + 0.5).abs() < FINE_STEP_RAD,
            "{m} {s}"
        );
        assert!(e < 1.5e-3, "{e}");
        let aligned = align_to_first(vec![first.clone(), seen.clone()], true, true);
        let after = path_distance(
            &positions(&aligned[1].waypoints),
            &positions(&first.waypoints),
        );
        assert!(after < 1.5e-3, "{after}");
        // Only the master symmetric: the slave keeps its frame, and the master alone cannot
        // bring the demo back.
        let (_, s, e) = best_turns(&first, &seen, true, false);
        assert_eq!(s, 0.0);
        assert!(e > 2e-3, "{e}");
        // Neither symmetric: nothing turns.
        let kept = align_to_first(vec![first, seen.clone()], false, false);
        assert_eq!(kept[1], seen);
    }
}
