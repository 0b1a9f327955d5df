//! Rotational symmetry of an object model, found from its surface, and pose errors taken
//! modulo it: a cup, a plate or a cylinder has no true rotation about its axis, a box none
//! between its half-turn flips, so a tracker that returns any of those poses is right.
//!
//! Candidate axes through the surface centroid (a symmetry fixes it): the object frame's axes
//! and the principal axes of the surface sample. A rotation is a symmetry when it maps the
//! surface onto itself: the 95th percentile of the surface distance of the moved samples is
//! within `max(1 mm, 2.5 % of the largest distance of a sample from the rotation axis)` —
//! loose enough for the sim's 16-sided prisms that stand in for cylinders (their faces deviate
//! up to 1.9 % of the radius from the circle), tight enough to see that a 9 cm plate with its
//! rim on top does not turn over (4 mm off).

use fmimic_shared::geometry::{GeometryError, KdTree3};
use nalgebra::{Isometry3, Matrix3, Point3, SymmetricEigen, Unit, UnitQuaternion, Vector3};

use super::object_model::ObjectModel;

/// Sample points a symmetry test moves.
const TEST_POINTS: usize = 500;
/// Turns (radians) that a continuous symmetry must survive: multiples of 2π/7, which no
/// discrete order the sim uses (2, 3, 4, 6, 8, 12, 16) contains.
const CONTINUOUS_TEST_TURNS: [f64; 3] = [
    2.0 * std::f64::consts::PI / 7.0,
    4.0 * std::f64::consts::PI / 7.0,
    6.0 * std::f64::consts::PI / 7.0,
];
/// Discrete orders tried about each candidate axis, the highest first (12: the sim's cups of
/// 12 wall panels, no cylinder to the continuous test, whose 30° turns are exact).
const DISCRETE_ORDERS: [u32; 7] = [12, 8, 6, 5, 4, 3, 2];
/// A near symmetry keeps all but at most this share of the surface samples within the
/// symmetry test's tolerance (and more than 5 %, or it is a symmetry).
const NEAR_SHARE: f64 = 0.25;
/// Most rotations a discrete group may hold (the cube's full group has 24).
const MAX_GROUP: usize = 60;

/// The symmetries of one object model, in its own frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectSymmetry {
    /// The point every symmetry fixes (the surface centroid), object frame.
    pub center_in_object: Point3<f64>,
    /// Symmetric under every rotation about the centre (a ball).
    pub spherical: bool,
    /// Axis of continuous rotational symmetry (a cylinder, a plate, a round cup), object frame.
    pub axis_in_object: Option<Unit<Vector3<f64>>>,
    /// Further rotations about the centre that map the surface onto itself, the identity
    /// first: a box's half turns; for an axial shape, the flip that turns the axis over.
    pub discrete: Vec<UnitQuaternion<f64>>,
    /// Near symmetries: turns (object frame, `object_from_object`) that map all but a small
    /// part of the surface onto itself — a mug's 30° turns but for its handle, a square
    /// board's quarter turns but for its hole. A view without that part cannot tell them
    /// apart, so a track may settle on one (see `ObjectTracker::resolve_near_turns`). They
    /// are not symmetries: no error is taken modulo them.
    pub near_turns: Vec<Isometry3<f64>>,
}

/// A pose error modulo the object's symmetry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SymmetricPoseError {
    /// Distance between the estimated origin and the reference's origin moved by the
    /// symmetry that explains the estimate best, metres.
    pub translation_m: f64,
    /// Smallest rotation angle between the estimate and a symmetric copy of the reference.
    pub rotation_rad: f64,
}

impl ObjectSymmetry {
    /// No symmetry: errors are the plain pose differences.
    pub fn none() -> Self {
        Self {
            center_in_object: Point3::origin(),
            spherical: false,
            axis_in_object: None,
            discrete: vec![UnitQuaternion::identity()],
            near_turns: Vec::new(),
        }
    }

    /// True when no rotation but the identity maps the shape onto itself.
    pub fn is_asymmetric(&self) -> bool {
        !self.spherical && self.axis_in_object.is_none() && self.discrete.len() <= 1
    }

    /// Finds the symmetries of `model` from its surface sample.
    pub fn of(model: &ObjectModel) -> Result<Self, GeometryError> {
        let cloud = &model.points_in_object;
        let normals = cloud.normals.as_ref().ok_or(GeometryError::EmptyInput {
            what: "model normals",
        })?;
        // The surface's own centroid, from its triangles: the samples' centroid is off it by
        // their randomness (0.9 mm on a 3 cm button cap, which the quarter turn about it then
        // moves 1.2 mm, past the 1 mm bound).
        let center = surface_centroid(&model.mesh)
            .or_else(|| cloud.centroid())
            .ok_or(GeometryError::EmptyInput {
                what: "object model",
            })?;
        let tree = KdTree3::new(&cloud.points)?;
        let step = cloud.points.len().div_ceil(TEST_POINTS).max(1);
        let tests: Vec<Point3<f64>> = cloud.points.iter().step_by(step).copied().collect();
        // The sorted surface distances of the test samples turned by `rotation` about `centre`,
        // and the tolerance of that turn.
        let moved = |rotation: &UnitQuaternion<f64>, center: &Point3<f64>| {
            let axis = rotation.axis()?;
            let radius_m = tests
                .iter()
                .map(|p| {
                    let d = p - center;
                    (d - axis.into_inner() * axis.dot(&d)).norm()
                })
                .fold(0.0, f64::max);
            let tolerance_m = (0.025 * radius_m).max(0.001);
            let mut distances: Vec<f64> = tests
                .iter()
                .map(|p| {
                    let q = center + rotation * (p - center);
                    let nn = tree.nearest(&q);
                    let plane = normals[nn.index].dot(&(q - cloud.points[nn.index])).abs();
                    plane.min(nn.distance_sq.sqrt())
                })
                .collect();
            distances.sort_by(f64::total_cmp);
            Some((distances, tolerance_m))
        };
        let quantile = |d: &[f64], q: f64| d[((d.len() - 1) as f64 * q).round() as usize];
        let is_symmetry = |rotation: &UnitQuaternion<f64>| {
            moved(rotation, &center).is_none_or(|(d, tolerance)| quantile(&d, 0.95) <= tolerance)
        };
        let axes = candidate_axes(&cloud.points, &center);
        let continuous: Vec<Unit<Vector3<f64>>> = axes
            .iter()
            .filter(|a| {
                CONTINUOUS_TEST_TURNS
                    .iter()
                    .all(|&t| is_symmetry(&UnitQuaternion::from_axis_angle(a, t)))
            })
            .copied()
            .collect();
        let mut symmetry = Self {
            center_in_object: center,
            spherical: continuous.len() >= 2,
            axis_in_object: continuous.first().copied(),
            discrete: vec![UnitQuaternion::identity()],
            near_turns: Vec::new(),
        };
        if symmetry.spherical {
            return Ok(symmetry);
        }
        if let Some(axis) = symmetry.axis_in_object {
            // The flip: a half turn about an axis perpendicular to the symmetry axis.
            let perpendicular = Unit::new_normalize(axis.cross(&least_aligned(&axis)));
            let flip = UnitQuaternion::from_axis_angle(&perpendicular, std::f64::consts::PI);
            if is_symmetry(&flip) {
                symmetry.discrete.push(flip);
            }
            return Ok(symmetry);
        }
        let mut generators = Vec::new();
        for axis in &axes {
            if let Some(order) = DISCRETE_ORDERS.iter().copied().find(|&n| {
                is_symmetry(&UnitQuaternion::from_axis_angle(
                    axis,
                    2.0 * std::f64::consts::PI / f64::from(n),
                ))
            }) {
                generators.push(UnitQuaternion::from_axis_angle(
                    axis,
                    2.0 * std::f64::consts::PI / f64::from(order),
                ));
            }
        }
        symmetry.discrete = closure(&generators);
        // The centre of the part of the surface a turn about `center` keeps, moved onto the
        // plane through `center` across the axis (a mug's handle pulls the surface centroid
        // off its body's axis, and a turn about that point moves the body): from every
        // sample, which averages out the samples' randomness.
        let kept_centre = |rotation: &UnitQuaternion<f64>, center: &Point3<f64>| {
            let axis = rotation.axis()?.into_inner();
            let tolerance_m = moved(rotation, center)?.1;
            let (mut sum, mut count) = (Vector3::zeros(), 0usize);
            for p in &cloud.points {
                let q = center + rotation * (p - center);
                let nn = tree.nearest(&q);
                let plane = normals[nn.index].dot(&(q - cloud.points[nn.index])).abs();
                if plane.min(nn.distance_sq.sqrt()) <= tolerance_m {
                    sum += p.coords;
                    count += 1;
                }
            }
            let kept = Point3::from(sum / count.max(1) as f64);
            (count > 0).then(|| kept - axis * axis.dot(&(kept - center)))
        };
        for axis in &axes {
            for &n in &DISCRETE_ORDERS {
                let step = 2.0 * std::f64::consts::PI / f64::from(n);
                let first = UnitQuaternion::from_axis_angle(axis, step);
                // The centre of the turn: the surface centroid or the bounding box's centre
                // (a square board's, whatever its hole), each refined on the part the turn
                // keeps; whichever moves the least of the surface.
                let a = axis.into_inner();
                let box_centre = cloud
                    .bounds()
                    .map(|(lo, hi)| nalgebra::center(&lo, &hi))
                    .map(|b| b - a * a.dot(&(b - center)));
                let off_share = |c: &Point3<f64>| {
                    moved(&first, c).map_or(1.0, |(d, tolerance)| {
                        d.iter().filter(|x| **x > tolerance).count() as f64 / d.len().max(1) as f64
                    })
                };
                let mut starts = vec![center];
                starts.extend(box_centre);
                let c = starts
                    .into_iter()
                    .flat_map(|c0| {
                        let c1 = kept_centre(&first, &c0).unwrap_or(c0);
                        let c2 = kept_centre(&first, &c1).unwrap_or(c1);
                        [c0, c2]
                    })
                    .map(|c| (off_share(&c), c))
                    .min_by(|x, y| x.0.total_cmp(&y.0))
                    .map_or(center, |(_, c)| c);
                let near = |r: &UnitQuaternion<f64>| {
                    moved(r, &c).is_some_and(|(d, tolerance)| {
                        quantile(&d, 1.0 - NEAR_SHARE) <= tolerance
                            && quantile(&d, 0.95) > tolerance
                    })
                };
                if !near(&first) {
                    continue;
                }
                for k in 1..n {
                    let r = UnitQuaternion::from_axis_angle(axis, f64::from(k) * step);
                    let turn = Isometry3::rotation_wrt_point(r, c);
                    let known = symmetry.discrete.iter().any(|d| d.angle_to(&r) < 1e-3)
                        || symmetry.near_turns.iter().any(|t| {
                            t.rotation.angle_to(&turn.rotation) < 1e-3
                                && (t.translation.vector - turn.translation.vector).norm() < 1e-4
                        });
                    if !known && near(&r) {
                        symmetry.near_turns.push(turn);
                    }
                }
                break;
            }
        }
        Ok(symmetry)
    }

    /// The error of `estimate` against `reference` (both `camera_from_object`), modulo the
    /// symmetry: the reference is replaced by `reference ∘ S` for the symmetry S (a rotation
    /// about the centre) closest to the estimate.
    pub fn pose_error(
        &self,
        estimate: &Isometry3<f64>,
        reference: &Isometry3<f64>,
    ) -> SymmetricPoseError {
        let r_x = (reference.inverse() * estimate).rotation;
        let r_s = self.closest_symmetry(estimate, reference);
        let origin = self.copy(reference, &r_s) * Point3::origin();
        SymmetricPoseError {
            translation_m: (estimate.translation.vector - origin.coords).norm(),
            rotation_rad: r_s.angle_to(&r_x),
        }
    }

    /// `pose ∘ S`: the copy of `pose` (`camera_from_object`) under the symmetry S, a rotation
    /// about the centre. It puts the model's surface where `pose` puts it.
    pub fn copy(&self, pose: &Isometry3<f64>, s: &UnitQuaternion<f64>) -> Isometry3<f64> {
        pose * Isometry3::rotation_wrt_point(*s, self.center_in_object)
    }

    /// The symmetry S whose copy `reference ∘ S` is closest in rotation to `estimate`.
    pub fn closest_symmetry(
        &self,
        estimate: &Isometry3<f64>,
        reference: &Isometry3<f64>,
    ) -> UnitQuaternion<f64> {
        // estimate = reference ∘ X; X's rotation R_X in the object frame.
        let r_x = (reference.inverse() * estimate).rotation;
        if self.spherical {
            return r_x;
        }
        self.discrete
            .iter()
            .map(|d| match &self.axis_in_object {
                // S = T_θ ∘ D with T_θ a turn about the axis a. Over θ the smallest angle of
                // S⁻¹ R_X is the swing W that takes M a back to a (M = R_X D⁻¹): R_S = W R_X.
                Some(axis) => {
                    let m_a = r_x * (d.inverse() * axis.into_inner());
                    let swing = UnitQuaternion::rotation_between(&m_a, axis).unwrap_or_else(|| {
                        UnitQuaternion::from_axis_angle(
                            &Unit::new_normalize(axis.cross(&least_aligned(axis))),
                            std::f64::consts::PI,
                        )
                    });
                    swing * r_x
                }
                None => *d,
            })
            .min_by(|a, b| a.angle_to(&r_x).total_cmp(&b.angle_to(&r_x)))
            .unwrap_or_else(UnitQuaternion::identity)
    }

    /// Among the copies of `pose` under the symmetry, the one closest in rotation to
    /// `reference` (re-detection: the copy nearest the last tracked pose, so the track does not
    /// jump between equivalent poses).
    pub fn nearest_copy(
        &self,
        pose: &Isometry3<f64>,
        reference: &Isometry3<f64>,
    ) -> Isometry3<f64> {
        self.copy(pose, &self.closest_symmetry(reference, pose))
    }

    /// Among the copies of `pose` (`camera_from_object`) under the symmetry, the one whose
    /// object z axis points most nearly along `up_in_camera` (the world's up direction in the
    /// camera frame): the upright copy of an object the depth image cannot tell from its
    /// turned-over self. Ties keep the smallest change (`pose` itself when it is upright).
    pub fn upright_copy(
        &self,
        pose: &Isometry3<f64>,
        up_in_camera: &Unit<Vector3<f64>>,
    ) -> Isometry3<f64> {
        // The up direction in the object frame of `pose`; S is chosen to bring S z closest to it.
        let up = pose.rotation.inverse() * up_in_camera.into_inner();
        let z = Vector3::z();
        if self.spherical {
            let s = UnitQuaternion::rotation_between(&z, &up).unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            });
            return self.copy(pose, &s);
        }
        const TIE: f64 = 1e-6;
        let mut best: Option<(f64, f64, UnitQuaternion<f64>)> = None;
        for d in &self.discrete {
            let s = match &self.axis_in_object {
                // S = T_θ ∘ D: (T_θ w)·up with w = D z is a(a·w)·up + cos θ (w⊥·up)
                // + sin θ ((a × w)·up), largest at θ = atan2(B, A).
                Some(axis) => {
                    let a = axis.into_inner();
                    let w = d * z;
                    let w_perp = w - a * a.dot(&w);
                    let (cos_part, sin_part) = (w_perp.dot(&up), a.cross(&w).dot(&up));
                    let theta = if cos_part.hypot(sin_part) < 1e-9 {
                        0.0
                    } else {
                        sin_part.atan2(cos_part)
                    };
                    UnitQuaternion::from_axis_angle(axis, theta) * d
                }
                None => *d,
            };
            let alignment = (s * z).dot(&up);
            let change = s.angle();
            let better = best.as_ref().is_none_or(|(b_align, b_change, _)| {
                alignment > b_align + TIE || (alignment > b_align - TIE && change < *b_change)
            });
            if better {
                best = Some((alignment, change, s));
            }
        }
        best.map_or(*pose, |(_, _, s)| self.copy(pose, &s))
    }
}

/// The object frame's axes and the principal axes of the points, without near-duplicates.
/// The area-weighted centroid of a mesh's surface; `None` for a mesh of no area.
fn surface_centroid(mesh: &fmimic_shared::geometry::TriangleMesh) -> Option<Point3<f64>> {
    let (mut sum, mut area) = (Vector3::zeros(), 0.0);
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|k| mesh.vertices.get(k).copied());
        let (Some(a), Some(b), Some(c)) = (a, b, c) else {
            continue;
        };
        let w = (b - a).cross(&(c - a)).norm() / 2.0;
        sum += w * (a.coords + b.coords + c.coords) / 3.0;
        area += w;
    }
    (area > 0.0).then(|| Point3::from(sum / area))
}

fn candidate_axes(points: &[Point3<f64>], center: &Point3<f64>) -> Vec<Unit<Vector3<f64>>> {
    let covariance = points.iter().fold(Matrix3::zeros(), |a, p| {
        let d = p - center;
        a + d * d.transpose()
    });
    let eigen = SymmetricEigen::new(covariance);
    let mut axes: Vec<Unit<Vector3<f64>>> = Vec::new();
    let candidates = [Vector3::x(), Vector3::y(), Vector3::z()]
        .into_iter()
        .chain((0..3).map(|i| eigen.eigenvectors.column(i).into_owned()));
    for v in candidates {
        let Some(a) = Unit::try_new(v, 1e-9) else {
            continue;
        };
        if axes.iter().all(|b| a.dot(b).abs() < 0.999) {
            axes.push(a);
        }
    }
    axes
}

/// The coordinate axis least aligned with `v` (never parallel to it).
fn least_aligned(v: &Vector3<f64>) -> Vector3<f64> {
    let a = v.abs();
    if a.x <= a.y && a.x <= a.z {
        Vector3::x()
    } else if a.y <= a.z {
        Vector3::y()
    } else {
        Vector3::z()
    }
}

/// The group the rotations generate (identity first), at most [`MAX_GROUP`] elements.
fn closure(generators: &[UnitQuaternion<f64>]) -> Vec<UnitQuaternion<f64>> {
    let same = |a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>| a.angle_to(b) < 1e-3;
    let mut group = vec![UnitQuaternion::identity()];
    let mut i = 0;
    while i < group.len() && group.len() < MAX_GROUP {
        for g in generators {
            let product = g * group[i];
            if !group.iter().any(|h| same(h, &product)) {
                group.push(product);
            }
        }
        i += 1;
    }
    group
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::ingest::{ObjectDescription, ObjectPiece, PieceShape};

    fn model(pieces: Vec<(PieceShape, Isometry3<f64>)>) -> ObjectModel {
        ObjectModel::from_description(&ObjectDescription {
            name: "thing".into(),
            mask_id: 1,
            joint: "free".into(),
            parent: String::new(),
            pieces: pieces
                .into_iter()
                .map(|(shape, object_from_piece)| ObjectPiece {
                    shape,
                    object_from_piece,
                    collides: true,
                })
                .collect(),
        })
        .unwrap()
    }

    fn cylinder() -> ObjectModel {
        model(vec![(
            PieceShape::Cylinder {
                radius: 0.04,
                half_height: 0.05,
            },
            Isometry3::translation(0.0, 0.0, 0.05),
        )])
    }

    /// A 16-sided prism, as the sim's colliding cylinders are.
    fn prism() -> ObjectModel {
        let n = 16;
        let mut vertices = Vec::new();
        for z in [-0.01, 0.01] {
            for k in 0..n {
                let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
                vertices.push(Point3::new(0.1 * a.cos(), 0.1 * a.sin(), z));
            }
        }
        vertices.push(Point3::new(0.0, 0.0, -0.01));
        vertices.push(Point3::new(0.0, 0.0, 0.01));
        let mut faces = Vec::new();
        for k in 0..n {
            let j = (k + 1) % n;
            faces.push([k, j, n + j]);
            faces.push([k, n + j, n + k]);
            faces.push([2 * n, j, k]);
            faces.push([2 * n + 1, n + k, n + j]);
        }
        model(vec![(
            PieceShape::Mesh { vertices, faces },
            Isometry3::identity(),
        )])
    }

    #[test]
    fn finds_the_symmetries_of_primitives() {
        let c = ObjectSymmetry::of(&cylinder()).unwrap();
        let axis = c.axis_in_object.unwrap();
        assert!(axis.z.abs() > 0.999, "{axis:?}");
        assert!(!c.spherical);
        assert_eq!(c.discrete.len(), 2, "a cylinder turns over");
        assert!((c.center_in_object - Point3::new(0.0, 0.0, 0.05)).norm() < 2e-3);

        let p = ObjectSymmetry::of(&prism()).unwrap();
        assert!(p.axis_in_object.unwrap().z.abs() > 0.999);
        assert_eq!(p.discrete.len(), 2, "a flat prism turns over");

        // The sim's plate: the prism with 16 rim blocks on top; it does not turn over.
        let mut pieces = vec![(
            PieceShape::Mesh {
                vertices: prism().mesh.vertices,
                faces: prism().mesh.triangles,
            },
            Isometry3::translation(0.0, 0.0, 0.01),
        )];
        for k in 0..16 {
            let a = 2.0 * std::f64::consts::PI * k as f64 / 16.0;
            pieces.push((
                PieceShape::Box {
                    half_extents: Vector3::new(0.003, 0.018, 0.004),
                },
                Isometry3::new(
                    Vector3::new(0.097 * a.cos(), 0.097 * a.sin(), 0.024),
                    Vector3::z() * a,
                ),
            ));
        }
        let plate = ObjectSymmetry::of(&model(pieces)).unwrap();
        assert!(plate.axis_in_object.unwrap().z.abs() > 0.999, "{plate:?}");
        assert_eq!(plate.discrete.len(), 1, "{plate:?}");

        let ball = ObjectSymmetry::of(&model(vec![(
            PieceShape::Sphere { radius: 0.03 },
            Isometry3::identity(),
        )]))
        .unwrap();
        assert!(ball.spherical);

        let b = ObjectSymmetry::of(&model(vec![(
            PieceShape::Box {
                half_extents: Vector3::new(0.02, 0.03, 0.05),
            },
            Isometry3::identity(),
        )]))
        .unwrap();
        assert!(b.axis_in_object.is_none());
        assert_eq!(b.discrete.len(), 4, "identity and three half turns");

        let square = ObjectSymmetry::of(&model(vec![(
            PieceShape::Box {
                half_extents: Vector3::new(0.03, 0.03, 0.05),
            },
            Isometry3::identity(),
        )]))
        .unwrap();
        assert_eq!(square.discrete.len(), 8, "a square prism: D4");

        // The unseen button: a 3 × 3 × 2 cm cap standing on its origin.
        let cap = ObjectSymmetry::of(&model(vec![(
            PieceShape::Box {
                half_extents: Vector3::new(0.015, 0.015, 0.01),
            },
            Isometry3::translation(0.0, 0.0, 0.01),
        )]))
        .unwrap();
        assert_eq!(cap.discrete.len(), 8, "a square cap: D4 {cap:?}");
    }

    #[test]
    fn a_board_cut_into_strips_turns_over_about_its_holes_mirror_axis_only() {
        // A 9 × 9 × 2.5 cm board with a 1.8 × 1.5 cm hole off its centre towards +y, cut into 20
        // strips along x (as the sim cuts its peg boards into prisms): the strips' inner faces
        // take three quarters of the pieces' surface. The half turn about y maps the board onto
        // itself; those about z and x move the hole.
        let (half, height, strips) = (0.045, 0.025, 20);
        let (hole_x, hole_y) = (0.009, (0.005, 0.02));
        let width = 2.0 * half / f64::from(strips);
        let mut pieces = Vec::new();
        let mut slab = |x0: f64, x1: f64, y0: f64, y1: f64| {
            pieces.push((
                PieceShape::Box {
                    half_extents: Vector3::new((x1 - x0) / 2.0, (y1 - y0) / 2.0, height / 2.0),
                },
                Isometry3::translation((x0 + x1) / 2.0, (y0 + y1) / 2.0, height / 2.0),
            ));
        };
        for k in 0..strips {
            let x0 = -half + width * f64::from(k);
            let x1 = x0 + width;
            if x1 <= -hole_x + 1e-9 || x0 >= hole_x - 1e-9 {
                slab(x0, x1, -half, half);
            } else {
                slab(x0, x1, -half, hole_y.0);
                slab(x0, x1, hole_y.1, half);
            }
        }
        let board = ObjectSymmetry::of(&model(pieces)).unwrap();
        let half_turn = |axis: Unit<Vector3<f64>>| {
            let r = UnitQuaternion::from_axis_angle(&axis, std::f64::consts::PI);
            board.discrete.iter().any(|d| d.angle_to(&r) < 1e-3)
        };
        assert!(half_turn(Vector3::y_axis()), "{board:?}");
        assert!(!half_turn(Vector3::z_axis()), "{board:?}");
        assert!(!half_turn(Vector3::x_axis()), "{board:?}");
        assert_eq!(board.discrete.len(), 2, "{board:?}");
    }

    #[test]
    fn a_capsule_lying_along_x_turns_about_its_axis_and_over() {
        // The unseen fruit: a capsule of radius 2 cm and half-length 4 cm, its axis along x.
        let capsule = model(vec![(
            PieceShape::Capsule {
                radius: 0.02,
                half_length: 0.04,
            },
            Isometry3::rotation(Vector3::y() * std::f64::consts::FRAC_PI_2),
        )]);
        let s = ObjectSymmetry::of(&capsule).unwrap();
        assert!(!s.spherical, "{s:?}");
        assert!(s.axis_in_object.unwrap().x.abs() > 0.999, "{s:?}");
        assert_eq!(s.discrete.len(), 2, "a capsule turns over: {s:?}");
        assert!(s.center_in_object.coords.norm() < 1e-3, "{s:?}");
        // A half turn about any axis across it is no error.
        let pose = Isometry3::new(Vector3::new(0.1, 0.0, 0.6), Vector3::new(0.3, -0.2, 1.0));
        let across = Unit::new_normalize(Vector3::new(0.0, -0.3, 0.95));
        let turned = pose * UnitQuaternion::from_axis_angle(&across, std::f64::consts::PI);
        let e = s.pose_error(&turned, &pose);
        assert!(e.rotation_rad < 1e-6 && e.translation_m < 1e-6, "{e:?}");
    }

    #[test]
    fn an_l_shape_has_no_symmetry() {
        let l = model(vec![
            (
                PieceShape::Box {
                    half_extents: Vector3::new(0.06, 0.03, 0.01),
                },
                Isometry3::translation(0.0, 0.0, 0.01),
            ),
            (
                PieceShape::Box {
                    half_extents: Vector3::new(0.01, 0.03, 0.04),
                },
                Isometry3::translation(-0.05, 0.0, 0.05),
            ),
        ]);
        assert!(ObjectSymmetry::of(&l).unwrap().is_asymmetric());
    }

    #[test]
    fn errors_ignore_turns_about_the_axis_and_keep_the_rest() {
        let symmetry = ObjectSymmetry::of(&cylinder()).unwrap();
        let c = symmetry.center_in_object;
        let reference = Isometry3::new(Vector3::new(0.1, 0.0, 0.6), Vector3::new(0.3, -0.5, 1.0));
        // About the axis through the centre: the origin (below the centre, on the axis)
        // does not move; then a 2° tilt and a 1 mm shift on top.
        let turn = Isometry3::rotation_wrt_point(
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.3),
            c,
        );
        let tilt = Isometry3::new(
            Vector3::new(0.001, 0.0, 0.0),
            Vector3::x() * 2f64.to_radians(),
        );
        let estimate = reference * turn * tilt;
        let e = symmetry.pose_error(&estimate, &reference);
        assert!((e.rotation_rad.to_degrees() - 2.0).abs() < 1e-6, "{e:?}");
        // Only the 1 mm shift is left (the turn about the axis moves no point of it).
        assert!((e.translation_m - 0.001).abs() < 1e-9, "{e:?}");
        // Turned over (the flip) as well: still 2°.
        let flip = Isometry3::rotation_wrt_point(
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
            c,
        );
        let e = symmetry.pose_error(&(reference * flip * turn * tilt), &reference);
        assert!((e.rotation_rad.to_degrees() - 2.0).abs() < 1e-6, "{e:?}");
        assert!(e.translation_m < 0.0011, "{e:?}");
        // No symmetry: the plain angle.
        let e = ObjectSymmetry::none().pose_error(&(reference * turn), &reference);
        assert!((e.rotation_rad - 1.3).abs() < 1e-9);
    }

    /// A box with its origin at the middle of its base (as the sim's objects are), so a
    /// turned-over copy moves the origin.
    fn based_box() -> ObjectModel {
        model(vec![(
            PieceShape::Box {
                half_extents: Vector3::new(0.02, 0.03, 0.05),
            },
            Isometry3::translation(0.0, 0.0, 0.05),
        )])
    }

    /// The camera of the tests: 0.8 m from the scene, looking down at 50°.
    fn camera_from_world() -> Isometry3<f64> {
        let world_from_camera = Isometry3::face_towards(
            &Point3::new(0.0, -0.5, 0.6),
            &Point3::new(0.0, 0.1, 0.0),
            &Vector3::z(),
        );
        // face_towards looks along +z with y up; the optical frame has y down.
        (world_from_camera * Isometry3::rotation(Vector3::z() * std::f64::consts::PI)).inverse()
    }

    /// `pose` and `copy` put the model's surface in the same place.
    fn same_surface(
        symmetry: &ObjectSymmetry,
        m: &ObjectModel,
        pose: &Isometry3<f64>,
        copy: &Isometry3<f64>,
    ) {
        let e = symmetry.pose_error(copy, pose);
        assert!(e.rotation_rad < 1e-6 && e.translation_m < 1e-9, "{e:?}");
        let worst = m
            .points_in_object
            .points
            .iter()
            .step_by(7)
            .map(|p| {
                let q = copy * p;
                m.points_in_object
                    .points
                    .iter()
                    .map(|r| (pose * r - q).norm())
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max);
        // Within the sample spacing of the model.
        assert!(worst < 0.006, "surface moved {worst} m");
    }

    #[test]
    fn the_upright_copy_has_z_up_and_the_same_surface() {
        let camera_from_world = camera_from_world();
        let up = Unit::new_normalize(camera_from_world.rotation * Vector3::z());
        let world_z =
            |pose: &Isometry3<f64>| (camera_from_world.inverse() * pose).rotation * Vector3::z();
        for (m, name) in [(based_box(), "box"), (cylinder(), "cylinder")] {
            let symmetry = ObjectSymmetry::of(&m).unwrap();
            // Turned over about x and about y, lying on its side (no copy is upright then).
            for (world_from_object, upright) in [
                (
                    Isometry3::new(
                        Vector3::new(0.05, 0.1, 0.1),
                        Vector3::x() * std::f64::consts::PI,
                    ),
                    true,
                ),
                (
                    // Upside down (a half-turn about y), then turned about the vertical.
                    Isometry3::from_parts(
                        nalgebra::Translation3::new(0.0, 0.0, 0.1),
                        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4)
                            * UnitQuaternion::from_axis_angle(
                                &Vector3::y_axis(),
                                std::f64::consts::PI,
                            ),
                    ),
                    true,
                ),
                (
                    Isometry3::new(
                        Vector3::new(0.0, 0.0, 0.03),
                        Vector3::x() * std::f64::consts::FRAC_PI_2,
                    ),
                    false,
                ),
            ] {
                let pose = camera_from_world * world_from_object;
                let copy = symmetry.upright_copy(&pose, &up);
                same_surface(&symmetry, &m, &pose, &copy);
                if upright {
                    assert!(world_z(&copy).z > 0.999, "{name}: {:?}", world_z(&copy));
                }
            }
            // Already upright: kept as it is.
            let pose = camera_from_world
                * Isometry3::new(Vector3::new(0.05, 0.1, 0.0), Vector3::z() * 0.3);
            let copy = symmetry.upright_copy(&pose, &up);
            assert!((pose.inverse() * copy).rotation.angle() < 1e-9, "{name}");
        }
        // A cylinder lying on its side with its axis along x of the object frame: the turn
        // about the axis that brings z up.
        let lying = model(vec![(
            PieceShape::Cylinder {
                radius: 0.03,
                half_height: 0.08,
            },
            Isometry3::rotation(Vector3::y() * std::f64::consts::FRAC_PI_2),
        )]);
        let symmetry = ObjectSymmetry::of(&lying).unwrap();
        assert!(
            symmetry.axis_in_object.unwrap().x.abs() > 0.999,
            "{symmetry:?}"
        );
        let pose =
            camera_from_world * Isometry3::new(Vector3::new(0.0, 0.0, 0.03), Vector3::x() * 2.0);
        let copy = symmetry.upright_copy(&pose, &up);
        same_surface(&symmetry, &lying, &pose, &copy);
        assert!(world_z(&copy).z > 0.999, "{:?}", world_z(&copy));
        // A ball: any rotation; the upright one keeps its centre.
        let ball = model(vec![(
            PieceShape::Sphere { radius: 0.03 },
            Isometry3::translation(0.0, 0.0, 0.03),
        )]);
        let symmetry = ObjectSymmetry::of(&ball).unwrap();
        let pose = camera_from_world
            * Isometry3::new(Vector3::new(0.1, 0.0, 0.0), Vector3::new(1.0, 2.0, 0.5));
        let copy = symmetry.upright_copy(&pose, &up);
        assert!(world_z(&copy).z > 0.999);
        let centre = |p: &Isometry3<f64>| p * symmetry.center_in_object;
        assert!((centre(&copy) - centre(&pose)).norm() < 1e-9);
    }

    #[test]
    fn the_nearest_copy_is_the_one_closest_to_the_last_pose() {
        let camera_from_world = camera_from_world();
        for m in [based_box(), cylinder()] {
            let symmetry = ObjectSymmetry::of(&m).unwrap();
            let last = camera_from_world
                * Isometry3::new(Vector3::new(0.05, 0.1, 0.0), Vector3::z() * 0.3);
            // The object moved a little from the last pose; the detection returned a copy of
            // the moved pose under each symmetry in turn (axial: also turned about the axis).
            let moved = last
                * Isometry3::new(
                    Vector3::new(0.004, -0.002, 0.001),
                    Vector3::new(0.03, -0.02, 0.05),
                );
            let turns: Vec<UnitQuaternion<f64>> = symmetry
                .discrete
                .iter()
                .flat_map(|d| {
                    let axis = symmetry.axis_in_object;
                    [0.0, 1.1, -2.5].map(move |t| match axis {
                        Some(a) => UnitQuaternion::from_axis_angle(&a, t) * d,
                        None => *d,
                    })
                })
                .collect();
            for s in &turns {
                let detected = symmetry.copy(&moved, s);
                let kept = symmetry.nearest_copy(&detected, &last);
                same_surface(&symmetry, &m, &detected, &kept);
                // The kept copy is the moved pose itself (up to the turn about the axis of an
                // axial object, which moves no point of it): 3.4° and 4.6 mm from the last.
                let e_moved = symmetry.pose_error(&kept, &moved);
                assert!(e_moved.rotation_rad < 1e-6, "{e_moved:?}");
                let angle = kept.rotation.angle_to(&last.rotation);
                assert!(
                    angle <= moved.rotation.angle_to(&last.rotation) + 1e-9,
                    "{angle}"
                );
                // The origin lies on the axis of an axial object: no turn about it moves it
                if let Some(axis) = symmetry.axis_in_object {
                    // (Up to the centre's offset from the axis: the turn is about the axis
                    // through the sampled centre, which lies a fraction of a millimetre off it.)
                    let a = axis.into_inner();
                    let c = symmetry.center_in_object.coords;
                    let off_axis = (c - a * a.dot(&c)).norm();
                    let d = (kept.translation.vector - moved.translation.vector).norm();
                    assert!(
                        d <= 2.0 * off_axis + 1e-9,
                        "{d} (centre {off_axis} off the axis)"
                    );
                }
                assert!((kept.translation.vector - last.translation.vector).norm() < 0.006);
            }
        }
    }
}
