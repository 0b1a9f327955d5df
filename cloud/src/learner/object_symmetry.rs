//! Which object models are rotationally symmetric (their tracked rotation about the axis is
//! arbitrary, so keypoint frames on them go in the canonical frame, `canonical_pose`), and the
//! tracks of a demo with such objects' poses made canonical.
//!
//! A model that a half-turn about a horizontal axis nearly keeps (a plate with a low rim, a
//! coin: [`model_flip`]) may be tracked upside down — the depth image cannot tell the two fits
//! apart — and its canonical frame with it: a keypoint frame on a plate's underside and an
//! approach from below. Such a track is pinned upright: when the object's z points down in the
//! world (away from up, towards the table) on the first frame, where it rests, the whole track
//! is half-turned. The decision is taken once, so a plate the demo itself turns over keeps its
//! motion. The edge's perceived poses of resting objects are upright, so both sides agree.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use fmimic_shared::geometry::PointCloud;
use fmimic_shared::model::model_symmetry::turn_keeps_model;
use fmimic_shared::model::{GroundedDemo, Symmetry, canonical_pose};
pub use fmimic_shared::model::{common_symmetry, model_symmetry};

/// A half-turn that moves a model's samples at most this far from the model (the
/// `SYMMETRY_QUANTILE` of the distances) gives a fit a tracker cannot tell apart (m).
const FLIP_AMBIGUITY_M: f64 = 0.01;

/// The half-turn about the x axis through the centre of the model's bounding box,
/// `object_from_flipped`, when it nearly keeps the model (within `FLIP_AMBIGUITY_M`).
pub fn model_flip(model: &PointCloud) -> Option<Isometry3<f64>> {
    let points = &model.points;
    let (lo, hi) = model.bounds()?;
    let centre = Point3::from((lo.coords + hi.coords) / 2.0);
    let half_turn = UnitQuaternion::from_scaled_axis(Vector3::x() * std::f64::consts::PI);
    turn_keeps_model(points, &centre, &half_turn, FLIP_AMBIGUITY_M).then(|| {
        Translation3::from(centre.coords)
            * Isometry3::from_parts(Translation3::identity(), half_turn)
            * Translation3::from(-centre.coords)
    })
}

/// The half-turn about the z axis through the centre of the model's bounding box,
/// `object_from_copy`, when it keeps the model within `FLIP_AMBIGUITY_M` and the object's own
/// z axis is not that axis (then [`model_symmetry`] has it): a flat mark on the table whose
/// origin is off its centre (a dustpan area), a tray. The tracker cannot tell the two fits
/// apart, so one demo's track may be the other's turned copy.
pub fn model_yaw_copy(model: &PointCloud) -> Option<Isometry3<f64>> {
    let points = &model.points;
    let (lo, hi) = model.bounds()?;
    let centre = Point3::new((lo.x + hi.x) / 2.0, (lo.y + hi.y) / 2.0, 0.0);
    if centre.coords.norm() < FLIP_AMBIGUITY_M / 2.0 {
        return None;
    }
    let half_turn = UnitQuaternion::from_scaled_axis(Vector3::z() * std::f64::consts::PI);
    turn_keeps_model(points, &centre, &half_turn, FLIP_AMBIGUITY_M).then(|| {
        Translation3::from(centre.coords)
            * Isometry3::from_parts(Translation3::identity(), half_turn)
            * Translation3::from(-centre.coords)
    })
}

/// Every turn about the vertical through the centre of the model's bounding box that keeps
/// the model within `FLIP_AMBIGUITY_M` (`object_from_copy`): the half turn, and the quarter
/// turns when the box's footprint is square. For an object the learner found no symmetry of
/// (the caller's business): a square board whose quarter turns fit everywhere but at its hole,
/// which the tracker fitted turned on two of five peg demos; a flat mark off its origin.
pub fn model_yaw_copies(model: &PointCloud) -> Vec<Isometry3<f64>> {
    let points = &model.points;
    let Some((lo, hi)) = model.bounds() else {
        return Vec::new();
    };
    let centre = Point3::new((lo.x + hi.x) / 2.0, (lo.y + hi.y) / 2.0, 0.0);
    let square = ((hi.x - lo.x) - (hi.y - lo.y)).abs() <= FLIP_AMBIGUITY_M / 2.0;
    let quarter = std::f64::consts::FRAC_PI_2;
    [1.0, 2.0, 3.0]
        .into_iter()
        .filter(|k| square || *k == 2.0)
        .filter_map(|k| {
            let turn = UnitQuaternion::from_scaled_axis(Vector3::z() * (k * quarter));
            turn_keeps_model(points, &centre, &turn, FLIP_AMBIGUITY_M).then(|| {
                Translation3::from(centre.coords)
                    * Isometry3::from_parts(Translation3::identity(), turn)
                    * Translation3::from(-centre.coords)
            })
        })
        .collect()
}

/// Whether the object's z axis points away from `up` (both in the world frame).
pub fn upside_down(world_from_object: &Isometry3<f64>, up: &Vector3<f64>) -> bool {
    (world_from_object.rotation * Vector3::z()).dot(up) < 0.0
}

/// `demo` with the tracked poses of the `symmetric` objects replaced by their canonical frames
/// (in the world frame when the demo has one, else in the camera frame), and those of the
/// objects with a flip (`object_from_flipped`, [`model_flip`]) tracked upside down turned
/// upright ([`upside_down`]). Without a world frame, up is the camera's up (−y: image rows grow
/// downwards).
pub fn canonical_tracks(
    demo: &GroundedDemo,
    symmetric: &[(String, Symmetry)],
    flips: &[(String, Isometry3<f64>)],
) -> GroundedDemo {
    let mut out = demo.clone();
    let world_from_camera = demo.world_from_camera.unwrap_or_else(Isometry3::identity);
    let up = if demo.world_from_camera.is_some() {
        Vector3::z()
    } else {
        -Vector3::y()
    };
    for track in &mut out.tracks {
        let symmetry = symmetric
            .iter()
            .find(|(n, _)| *n == track.name)
            .map(|(_, s)| s);
        let flip = flips.iter().find(|(n, _)| *n == track.name).map(|(_, f)| f);
        let resting = track
            .poses_in_camera
            .first()
            .map(|p| world_from_camera * p.pose);
        let object_from_tracked = match (flip, resting) {
            (Some(flip), Some(r)) if upside_down(&r, &up) => *flip,
            _ => Isometry3::identity(),
        };
        if symmetry.is_none() && object_from_tracked == Isometry3::identity() {
            continue;
        }
        for p in &mut track.poses_in_camera {
            let world_from_object = world_from_camera * p.pose * object_from_tracked;
            let canonical =
                symmetry.map_or(world_from_object, |s| canonical_pose(&world_from_object, s));
            p.pose = world_from_camera.inverse() * canonical;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn model(points: Vec<Point3<f64>>) -> PointCloud {
        PointCloud::new(points)
    }

    fn golden(n: usize) -> impl Iterator<Item = (f64, f64)> {
        // Points spread evenly over [0, 1)²: a golden-ratio lattice.
        (0..n).map(move |i| {
            (
                (i as f64 * 0.618_033_988_75) % 1.0,
                (i as f64 + 0.5) / n as f64,
            )
        })
    }

    #[test]
    fn a_square_board_with_a_hole_off_its_centre_has_three_turned_copies_a_long_mark_one() {
        // A 9 × 9 cm board top with a 2 cm hole near one corner.
        let board: Vec<Point3<f64>> = golden(4000)
            .map(|(u, v)| Point3::new(-0.045 + 0.09 * u, -0.045 + 0.09 * v, 0.025))
            .filter(|p| (p.x - 0.015).hypot(p.y - 0.015) > 0.01)
            .collect();
        let copies = model_yaw_copies(&model(board));
        assert_eq!(copies.len(), 3, "{copies:?}");
        // The first is the quarter turn about the board's centre (the samples' box, within 0.1 mm).
        let p = copies[0] * Point3::new(0.04, 0.0, 0.025);
        assert!((p - Point3::new(0.0, 0.04, 0.025)).norm() < 1e-4, "{p}");
        // A long mark: the half turn alone.
        let mark: Vec<Point3<f64>> = golden(3000)
            .map(|(u, v)| Point3::new(0.03 + 0.08 * u, -0.08 + 0.16 * v, 0.001))
            .collect();
        assert_eq!(model_yaw_copies(&model(mark)).len(), 1);
    }

    #[test]
    fn a_mark_off_its_origin_has_a_turned_copy_and_a_handled_pan_none() {
        // A flat 8 × 16 cm mark whose centre is 7 cm along x from its origin.
        let mark: Vec<Point3<f64>> = golden(3000)
            .map(|(u, v)| Point3::new(0.03 + 0.08 * u, -0.08 + 0.16 * v, 0.001))
            .collect();
        let copy = model_yaw_copy(&model(mark)).unwrap();
        // The copy maps the mark's near edge onto its far edge.
        let p = copy * Point3::new(0.03, 0.0, 0.001);
        assert!((p - Point3::new(0.11, 0.0, 0.001)).norm() < 1e-3, "{p}");
        // The same mark with a 6 cm tab on one end: no copy.
        let tabbed: Vec<Point3<f64>> = golden(3000)
            .map(|(u, v)| Point3::new(0.03 + 0.14 * u, -0.08 + 0.16 * v, 0.001))
            .filter(|p| p.x <= 0.11 || p.y.abs() < 0.01)
            .collect();
        assert!(model_yaw_copy(&model(tabbed)).is_none());
        // Centred on the origin: the model's symmetry has it, no copy.
        let centred: Vec<Point3<f64>> = golden(3000)
            .map(|(u, v)| Point3::new(-0.04 + 0.08 * u, -0.08 + 0.16 * v, 0.001))
            .collect();
        assert!(model_yaw_copy(&model(centred)).is_none());
    }

    #[test]
    fn balls_cylinders_and_boxes_are_told_apart() {
        let ball: Vec<Point3<f64>> = golden(4000)
            .map(|(u, v)| {
                let (th, z) = (u * std::f64::consts::TAU, 2.0 * v - 1.0);
                let r = (1.0 - z * z).sqrt();
                Point3::new(0.03 * r * th.cos(), 0.03 * r * th.sin(), 0.03 * z)
            })
            .collect();
        assert_eq!(model_symmetry(&model(ball)), Some(Symmetry::Spherical));
        let cylinder: Vec<Point3<f64>> = golden(4000)
            .map(|(u, v)| {
                let th = u * std::f64::consts::TAU;
                Point3::new(0.04 * th.cos(), 0.04 * th.sin(), 0.1 * v)
            })
            .collect();
        assert_eq!(model_symmetry(&model(cylinder)), Some(Symmetry::AboutZ));
        let cube: Vec<Point3<f64>> = golden(6000)
            .enumerate()
            .map(|(i, (u, v))| {
                let (a, b) = (0.04 * u - 0.02, 0.04 * v - 0.02);
                let s = if i % 2 == 0 { 0.02 } else { -0.02 };
                match i % 6 {
                    0 | 1 => Point3::new(s, a, b),
                    2 | 3 => Point3::new(a, s, b),
                    _ => Point3::new(a, b, s),
                }
            })
            .collect();
        match model_symmetry(&model(cube)) {
            Some(Symmetry::Finite { rotations_xyzw }) => assert_eq!(rotations_xyzw.len(), 23),
            other => panic!("a cube has 23 quarter-turn symmetries, found {other:?}"),
        }
        // A brick (three different sides) keeps only its half turns.
        let brick: Vec<Point3<f64>> = golden(6000)
            .enumerate()
            .map(|(i, (u, v))| {
                let h = [0.02, 0.03, 0.045];
                let s = if i % 2 == 0 { 1.0 } else { -1.0 };
                let (a, b) = (2.0 * u - 1.0, 2.0 * v - 1.0);
                match i % 6 {
                    0 | 1 => Point3::new(s * h[0], a * h[1], b * h[2]),
                    2 | 3 => Point3::new(a * h[0], s * h[1], b * h[2]),
                    _ => Point3::new(a * h[0], b * h[1], s * h[2]),
                }
            })
            .collect();
        match model_symmetry(&model(brick)) {
            Some(Symmetry::Finite { rotations_xyzw }) => assert_eq!(rotations_xyzw.len(), 3),
            other => panic!("a brick has 3 half-turn symmetries, found {other:?}"),
        }
    }

    /// A disc of radius `r` and height `h` standing on its origin, with its top cap (`top`) or
    /// without (a cup's wall and bottom).
    fn disc(r: f64, h: f64, top: bool) -> Vec<Point3<f64>> {
        golden(6000)
            .enumerate()
            .filter_map(|(i, (u, v))| {
                let th = u * std::f64::consts::TAU;
                match i % 3 {
                    0 => Some(Point3::new(r * th.cos(), r * th.sin(), h * v)),
                    1 => Some(Point3::new(
                        r * v.sqrt() * th.cos(),
                        r * v.sqrt() * th.sin(),
                        0.0,
                    )),
                    _ => top
                        .then(|| Point3::new(r * v.sqrt() * th.cos(), r * v.sqrt() * th.sin(), h)),
                }
            })
            .collect()
    }

    #[test]
    fn a_plate_tracked_upside_down_is_turned_upright() {
        // A plate 8 mm thick with an 8 mm rim: a half-turn keeps it within the ambiguity.
        let mut points = disc(0.09, 0.008, true);
        points.extend(
            disc(0.006, 0.008, false)
                .iter()
                .filter(|p| p.z > 0.0)
                .map(|p| Point3::new(p.x + 0.084, p.y, p.z + 0.008)),
        );
        let plate = model(disc(0.09, 0.016, true));
        let flip = model_flip(&plate).expect("a closed disc flips onto itself");
        // The flip turns about the disc's mid-height: the origin goes to the top face.
        assert!((flip.translation.vector - Vector3::new(0.0, 0.0, 0.016)).norm() < 1e-3);
        assert!(
            model_flip(&model(points)).is_some(),
            "a plate with a rim nearly flips"
        );
        assert!(
            model_flip(&model(disc(0.04, 0.1, false))).is_none(),
            "a cup does not flip"
        );
        // The plate's true pose, and the tracker's upside-down fit of it (origin on the top).
        let world_from_plate = Isometry3::translation(0.4, -0.1, 0.0);
        let tracked = world_from_plate * flip.inverse();
        let up = Vector3::z();
        assert!(upside_down(&tracked, &up) && !upside_down(&world_from_plate, &up));
        let pinned = canonical_pose(&(tracked * flip), &Symmetry::AboutZ);
        let canonical = canonical_pose(&world_from_plate, &Symmetry::AboutZ);
        assert!(pinned.rotation.angle_to(&canonical.rotation) < 1e-9);
        assert!((pinned.translation.vector - canonical.translation.vector).norm() < 1e-9);
    }

    /// A model the way the learner gets it (the recording's description, sampled with face
    /// normals): a prism of the regular `sides`-gon of circumradius `r` and height `h` standing
    /// on its origin, with the peg task's 2 × 1.6 × 3 cm grip block on top when `grip`.
    fn prism_model(sides: usize, r: f64, h: f64, grip: bool) -> PointCloud {
        use crate::ingest::{ObjectDescription, ObjectPiece, PieceShape};
        let mut vertices = Vec::new();
        for z in [0.0, h] {
            for k in 0..sides {
                let a = std::f64::consts::TAU * k as f64 / sides as f64;
                vertices.push(Point3::new(r * a.cos(), r * a.sin(), z));
            }
        }
        let mut faces = Vec::new();
        for k in 1..sides - 1 {
            faces.push([0, k + 1, k]);
            faces.push([sides, sides + k, sides + k + 1]);
        }
        for k in 0..sides {
            let next = (k + 1) % sides;
            faces.push([k, next, sides + next]);
            faces.push([k, sides + next, sides + k]);
        }
        let mut pieces = vec![ObjectPiece {
            shape: PieceShape::Mesh { vertices, faces },
            object_from_piece: Isometry3::identity(),
            collides: true,
        }];
        if grip {
            pieces.push(ObjectPiece {
                shape: PieceShape::Box {
                    half_extents: Vector3::new(0.010, 0.008, 0.015),
                },
                object_from_piece: Isometry3::translation(0.0, 0.0, h + 0.015),
                collides: true,
            });
        }
        crate::grounding::ObjectModel::from_description(&ObjectDescription {
            name: "peg".into(),
            mask_id: 1,
            joint: "free".into(),
            parent: String::new(),
            pieces,
        })
        .unwrap()
        .points_in_object
    }

    #[test]
    fn a_hexagonal_peg_is_no_cylinder_and_a_sixteen_sided_prism_is() {
        // The peg task's hexagon (16 mm circumradius) and 24-gon pegs with their grip block:
        // only the half turn about z keeps them (the block's), so the peg's turn in the grasp
        // is kept and the peg goes into its hole turned as in the demo.
        let half_turn_z = |s: &Option<Symmetry>| match s {
            Some(Symmetry::Finite { rotations_xyzw }) => rotations_xyzw
                .iter()
                .any(|q| (q[2].abs() - 1.0).abs() < 1e-9),
            _ => false,
        };
        let hexagon = model_symmetry(&prism_model(6, 0.016, 0.03, true));
        assert!(half_turn_z(&hexagon), "hexagonal peg: {hexagon:?}");
        let round = model_symmetry(&prism_model(24, 0.015, 0.03, true));
        assert!(
            half_turn_z(&round),
            "round peg with its grip block: {round:?}"
        );
        // A bare hexagonal prism is no cylinder either; the sim's 16-sided stand-in for one is.
        assert!(!matches!(
            model_symmetry(&prism_model(6, 0.016, 0.03, false)),
            Some(Symmetry::AboutZ)
        ));
        assert_eq!(
            model_symmetry(&prism_model(16, 0.04, 0.1, false)),
            Some(Symmetry::AboutZ)
        );
    }

    #[test]
    fn demos_share_the_turns_every_model_keeps() {
        let half_z = [0.0, 0.0, 1.0, 0.0];
        let half_x = [1.0, 0.0, 0.0, 0.0];
        let finite = |r: &[[f64; 4]]| Symmetry::Finite {
            rotations_xyzw: r.to_vec(),
        };
        // A hexagonal peg and an arch (no turn keeps it) share nothing.
        let hexagon = model_symmetry(&prism_model(6, 0.016, 0.03, true)).unwrap();
        assert_eq!(common_symmetry(&hexagon, &finite(&[])), None);
        // A box and a cylinder share the box's turns about z; two boxes their common turns.
        assert_eq!(
            common_symmetry(&Symmetry::AboutZ, &finite(&[half_z, half_x])),
            Some(finite(&[half_z]))
        );
        assert_eq!(
            common_symmetry(
                &finite(&[half_x, half_z]),
                &finite(&[[0.0, 0.0, -1.0, 0.0]])
            ),
            Some(finite(&[half_z]))
        );
        assert_eq!(
            common_symmetry(&Symmetry::Spherical, &Symmetry::AboutZ),
            Some(Symmetry::AboutZ)
        );
        assert_eq!(common_symmetry(&finite(&[half_x]), &Symmetry::AboutZ), None);
    }
}
