//! Which object models are rotationally symmetric, by testing turns of the model's surface
//! samples against the model: the learner's test for a demo's models (their tracked rotation
//! about the axis is arbitrary, so keypoint frames on them go in the canonical frame,
//! [`canonical_pose`](super::canonical_pose)), and the edge's for the model it perceives an
//! object with on its own scene (a skill may take an object's pose modulo only the turns both
//! keep, [`common_symmetry`]).

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{ObjectMesh, Symmetry};
use crate::geometry::{GeometryResult, KdTree3, PointCloud, TriangleMesh};

/// Model points are sampled at about this spacing (m) …
pub const MODEL_SAMPLE_SPACING_M: f64 = 0.002;
/// … within these counts.
pub const MODEL_MIN_SAMPLES: usize = 800;
pub const MODEL_MAX_SAMPLES: usize = 12_000;

/// Surface samples with face normals of an object model's mesh, at
/// [`MODEL_SAMPLE_SPACING_M`] and with a fixed seed, so one mesh always gives one sample: the
/// learner's models of a demo's objects and the edge's of the objects it perceives alike.
pub fn model_samples(mesh: &TriangleMesh) -> GeometryResult<PointCloud> {
    mesh.check()?;
    let count = ((mesh.area() / (MODEL_SAMPLE_SPACING_M * MODEL_SAMPLE_SPACING_M)) as usize)
        .clamp(MODEL_MIN_SAMPLES, MODEL_MAX_SAMPLES);
    let mut rng = ChaCha8Rng::seed_from_u64(0x0b1ec7);
    mesh.sample_surface(count, &mut rng)
}

/// The symmetry of an object model given as a mesh (the one a robot perceives an object with):
/// [`model_symmetry`] of its [`model_samples`], and `Finite` with no rotations for a model
/// without one (a perceived model that keeps no turn, as opposed to none perceived).
pub fn mesh_symmetry(mesh: &ObjectMesh) -> GeometryResult<Symmetry> {
    let vertices = mesh
        .vertices
        .iter()
        .map(|v| Point3::new(v[0], v[1], v[2]))
        .collect();
    // Indices are checked against the vertices by `ObjectMesh`'s validation and `check`.
    let triangles = mesh
        .triangles
        .iter()
        .map(|t| t.map(|k| k as usize))
        .collect();
    let samples = model_samples(&TriangleMesh {
        vertices,
        triangles,
    })?;
    Ok(model_symmetry(&samples).unwrap_or(Symmetry::Finite {
        rotations_xyzw: vec![],
    }))
}

/// The symmetry a skill may take an object's pose modulo on a scene: the one its demos' models
/// keep (`learned`), narrowed to the turns the model the robot perceives the object with keeps
/// too, when it perceives one. A hexagonal demo peg's half turn is no symmetry of the arch
/// peg on the scene, and taking it as one puts the arch into its hole turned half. `None`: no
/// turn is left.
pub fn applicable_symmetry(learned: &Symmetry, perceived: Option<&Symmetry>) -> Option<Symmetry> {
    match perceived {
        None => Some(learned.clone()),
        Some(p) => common_symmetry(learned, p),
    }
    .filter(|s| !matches!(s, Symmetry::Finite { rotations_xyzw } if rotations_xyzw.is_empty()))
}

/// Test rotations (rad): none a multiple of 90° (a cube is no cylinder) nor of 60°.
const TEST_ANGLES_RAD: [f64; 3] = [0.35, 0.87, 1.92];
/// A rotated model must lie this close to the model (the `SYMMETRY_QUANTILE` of its samples'
/// distances), beyond twice the sampling's own nearest-neighbour spacing (m).
const SYMMETRY_TOLERANCE_M: f64 = 0.0005;
const SYMMETRY_QUANTILE: f64 = 0.95;
/// With surface normals, a rotated model must lie within this fraction of its radius of the
/// model's surface, and at least within `SURFACE_TOLERANCE_MIN_M`.
const SURFACE_TOLERANCE_FRACTION: f64 = 0.025;
const SURFACE_TOLERANCE_MIN_M: f64 = 0.001;

/// The surface a rotated model is compared with: its samples (in a k-d tree) and, when the
/// model has them, their outward normals.
struct Surface<'a> {
    tree: KdTree3,
    points: &'a [Point3<f64>],
    normals: Option<&'a [Vector3<f64>]>,
}

impl Surface<'_> {
    /// The distance of `q` from the surface: to the tangent plane of the nearest sample, capped
    /// by the distance to that sample (as ADD-S does), so the spacing of the samples does not
    /// count; without normals, the distance to the nearest sample.
    fn distance_sq(&self, q: &Point3<f64>) -> f64 {
        let nn = self.tree.nearest(q);
        match (self.normals, self.points.get(nn.index)) {
            (Some(normals), Some(p)) => {
                let plane = normals[nn.index].dot(&(q - p));
                (plane * plane).min(nn.distance_sq)
            }
            _ => nn.distance_sq,
        }
    }
}

/// Whether `points` turned by `rotation` about `centre` lie on the model: the
/// `SYMMETRY_QUANTILE` of their distances to the model's surface is within `bound`. A part
/// that does not map onto the model (a drawer's handle) shows in the high quantiles though the
/// bulk of the model maps onto itself. The test stops as soon as more than the quantile's share
/// of points is farther than `bound` (most turns of an asymmetric model fail within a few
/// dozen points), which decides exactly as sorting all distances would.
fn maps_onto_model(
    surface: &Surface<'_>,
    points: &[Point3<f64>],
    centre: &Point3<f64>,
    rotation: &UnitQuaternion<f64>,
    bound: f64,
) -> bool {
    if points.is_empty() {
        return false;
    }
    let about = Translation3::from(centre.coords)
        * Isometry3::from_parts(Translation3::identity(), *rotation)
        * Translation3::from(-centre.coords);
    // The quantile is the sorted distance at index k = ⌊(n − 1)·q⌋: it is within `bound` iff at
    // most n − 1 − k distances exceed it.
    let n = points.len();
    let k = ((n - 1) as f64 * SYMMETRY_QUANTILE) as usize;
    let allowed_far = n - 1 - k;
    let bound_sq = bound * bound;
    let mut far = 0;
    for p in points {
        if surface.distance_sq(&(about * p)) > bound_sq {
            far += 1;
            if far > allowed_far {
                return false;
            }
        }
    }
    true
}

/// Whether the model's samples `points`, turned by `rotation` about `centre`, lie within
/// `bound` of the samples themselves (the `SYMMETRY_QUANTILE` of their distances): the test
/// [`model_symmetry`] makes, for a turn of the caller's choosing (a half-turn about the
/// centre of the model's box: a plate tracked upside down).
pub fn turn_keeps_model(
    points: &[Point3<f64>],
    centre: &Point3<f64>,
    rotation: &UnitQuaternion<f64>,
    bound: f64,
) -> bool {
    KdTree3::new(points).is_ok_and(|tree| {
        let surface = Surface {
            tree,
            points,
            normals: None,
        };
        maps_onto_model(&surface, points, centre, rotation, bound)
    })
}

fn quantile(d: &mut [f64]) -> f64 {
    if d.is_empty() {
        return f64::INFINITY;
    }
    d.sort_by(f64::total_cmp);
    d[((d.len() - 1) as f64 * SYMMETRY_QUANTILE) as usize]
}

/// The rotational symmetry of a model's surface samples about the object's origin (its z axis
/// for [`Symmetry::AboutZ`]) — the point `canonical_pose` keeps.
pub fn model_symmetry(model: &PointCloud) -> Option<Symmetry> {
    let points = &model.points;
    let normals = model.normals.as_deref().filter(|n| n.len() == points.len());
    let surface = Surface {
        tree: KdTree3::new(points).ok()?,
        points,
        normals,
    };
    let centre = Point3::origin();
    // Point distances: beyond twice the sampling's own spacing (the same quantile of the
    // distance to the nearest other point).
    let spacing_bound = || {
        let mut own: Vec<f64> = points
            .iter()
            .map(|p| {
                surface
                    .tree
                    .knn(p, 2)
                    .get(1)
                    .map_or(0.0, |n| n.distance_sq.sqrt())
            })
            .collect();
        2.0 * quantile(&mut own) + SYMMETRY_TOLERANCE_M
    };
    let spacing_bound = normals.is_none().then(spacing_bound);
    // Surface distances: `max(1 mm, 2.5 %)` of the largest distance of a sample from the
    // rotation's axis, as the tracker's symmetry test (`grounding::object_symmetry`) takes it:
    // loose enough for the sim's 16-sided prisms that stand in for cylinders, tight enough for
    // a hexagonal peg (its faces up to 2 mm off the turned corners at a 16 mm radius).
    let bound = |rotation: &UnitQuaternion<f64>| match (spacing_bound, rotation.axis()) {
        (Some(b), _) => b,
        (None, Some(axis)) => {
            let radius = points
                .iter()
                .map(|p| (p.coords - axis.into_inner() * axis.dot(&p.coords)).norm())
                .fold(0.0, f64::max);
            (SURFACE_TOLERANCE_FRACTION * radius).max(SURFACE_TOLERANCE_MIN_M)
        }
        (None, None) => SURFACE_TOLERANCE_MIN_M,
    };
    let symmetric_about = |axis: Vector3<f64>| {
        TEST_ANGLES_RAD.iter().all(|a| {
            let r = UnitQuaternion::from_scaled_axis(axis * *a);
            maps_onto_model(&surface, points, &centre, &r, bound(&r))
        })
    };
    if !symmetric_about(Vector3::z()) {
        // A finite symmetry: which of the 23 turns mapping the axes onto the axes keep the model.
        let rotations_xyzw: Vec<[f64; 4]> = axis_turns()
            .filter(|r| maps_onto_model(&surface, points, &centre, r, bound(r)))
            .map(|r| {
                let c = r.quaternion().coords;
                [c.x, c.y, c.z, c.w]
            })
            .collect();
        return (!rotations_xyzw.is_empty()).then_some(Symmetry::Finite { rotations_xyzw });
    }
    if symmetric_about(Vector3::x()) && symmetric_about(Vector3::y()) {
        Some(Symmetry::Spherical)
    } else {
        Some(Symmetry::AboutZ)
    }
}

/// The symmetry two models of one object share: the turns both keep. A skill learned from
/// demos with differently shaped objects of one name (the peg task's pegs) may only take an
/// object's pose modulo the turns every demo's model keeps: a hexagonal peg's half turn is no
/// symmetry of an arch, and taking it as one puts the arch into its hole turned half.
pub fn common_symmetry(a: &Symmetry, b: &Symmetry) -> Option<Symmetry> {
    let quaternion = |q: &[f64; 4]| {
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]))
    };
    let about_z = |q: &[f64; 4]| {
        let r = quaternion(q);
        (r * Vector3::z() - Vector3::z()).norm() < 1e-6
    };
    let finite = |rotations_xyzw: Vec<[f64; 4]>| {
        (!rotations_xyzw.is_empty()).then_some(Symmetry::Finite { rotations_xyzw })
    };
    match (a, b) {
        (Symmetry::Spherical, other) | (other, Symmetry::Spherical) => Some(other.clone()),
        (Symmetry::AboutZ, Symmetry::AboutZ) => Some(Symmetry::AboutZ),
        (Symmetry::AboutZ, Symmetry::Finite { rotations_xyzw })
        | (Symmetry::Finite { rotations_xyzw }, Symmetry::AboutZ) => {
            finite(rotations_xyzw.iter().copied().filter(about_z).collect())
        }
        (Symmetry::Finite { rotations_xyzw: ra }, Symmetry::Finite { rotations_xyzw: rb }) => {
            finite(
                ra.iter()
                    .copied()
                    .filter(|q| {
                        rb.iter()
                            .any(|p| quaternion(q).angle_to(&quaternion(p)) < 1e-6)
                    })
                    .collect(),
            )
        }
    }
}

/// The 23 rotations other than the identity that map the coordinate axes onto themselves.
fn axis_turns() -> impl Iterator<Item = UnitQuaternion<f64>> {
    let axes: [Vector3<f64>; 6] = [
        Vector3::x(),
        Vector3::y(),
        Vector3::z(),
        -Vector3::x(),
        -Vector3::y(),
        -Vector3::z(),
    ];
    let mut out = Vec::new();
    for x in axes {
        for y in axes {
            if x.dot(&y).abs() > 0.5 {
                continue;
            }
            let m = nalgebra::Matrix3::from_columns(&[x, y, x.cross(&y)]);
            let r = UnitQuaternion::from_rotation_matrix(
                &nalgebra::Rotation3::from_matrix_unchecked(m),
            );
            if r.angle() > 1e-3 {
                out.push(r);
            }
        }
    }
    out.into_iter()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn object_mesh(mesh: &TriangleMesh) -> ObjectMesh {
        ObjectMesh {
            schema_version: crate::validate::SCHEMA_VERSION,
            vertices: mesh.vertices.iter().map(|p| [p.x, p.y, p.z]).collect(),
            triangles: mesh.triangles.iter().map(|t| t.map(|k| k as u32)).collect(),
        }
    }

    fn half_turn_about_z() -> Symmetry {
        Symmetry::Finite {
            rotations_xyzw: vec![[0.0, 0.0, 1.0, 0.0]],
        }
    }

    #[test]
    fn a_perceived_brick_keeps_its_half_turns_and_a_brick_with_a_knob_off_centre_none() {
        let brick = TriangleMesh::cuboid(Vector3::new(0.04, 0.02, 0.01));
        let Symmetry::Finite { rotations_xyzw } = mesh_symmetry(&object_mesh(&brick)).unwrap()
        else {
            panic!("a brick is no cylinder");
        };
        // The half turns about x, y and z.
        assert_eq!(rotations_xyzw.len(), 3, "{rotations_xyzw:?}");
        let knob = TriangleMesh::cuboid(Vector3::new(0.008, 0.008, 0.008))
            .transformed(&Isometry3::translation(0.025, 0.008, 0.018));
        let knobbed = TriangleMesh::merged(&[brick, knob]);
        assert_eq!(
            mesh_symmetry(&object_mesh(&knobbed)).unwrap(),
            Symmetry::Finite {
                rotations_xyzw: vec![]
            }
        );
    }

    #[test]
    fn a_skill_keeps_only_the_turns_the_perceived_model_keeps_too() {
        let half = half_turn_about_z();
        let none = Symmetry::Finite {
            rotations_xyzw: vec![],
        };
        // No model perceived: the skill's own.
        assert_eq!(applicable_symmetry(&half, None), Some(half.clone()));
        // A model that keeps no turn (an arch peg for a hexagonal demo peg): none.
        assert_eq!(applicable_symmetry(&half, Some(&none)), None);
        assert_eq!(applicable_symmetry(&Symmetry::Spherical, Some(&none)), None);
        // A round model keeps the half turn about its axis.
        assert_eq!(
            applicable_symmetry(&half, Some(&Symmetry::AboutZ)),
            Some(half.clone())
        );
        assert_eq!(
            applicable_symmetry(&Symmetry::AboutZ, Some(&Symmetry::AboutZ)),
            Some(Symmetry::AboutZ)
        );
    }

    #[test]
    fn a_degenerate_perceived_model_is_an_error_not_a_symmetry() {
        let empty = ObjectMesh {
            schema_version: crate::validate::SCHEMA_VERSION,
            vertices: vec![],
            triangles: vec![],
        };
        assert!(mesh_symmetry(&empty).is_err());
    }
}
