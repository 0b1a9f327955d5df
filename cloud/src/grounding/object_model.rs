//! Object models for registration: the recording's shape description (convex pieces and
//! primitives in the object frame) as a triangle mesh and a surface sample with normals.

use fmimic_shared::geometry::{GeometryError, PointCloud, TriangleMesh};
use fmimic_shared::model::model_symmetry::model_samples;
use nalgebra::{Isometry3, Point3, Vector3};

use crate::ingest::{ObjectDescription, PieceShape};

/// An object's shape in its own frame.
#[derive(Debug, Clone)]
pub struct ObjectModel {
    pub name: String,
    pub mesh: TriangleMesh,
    /// Surface points with face normals, in the object frame.
    pub points_in_object: PointCloud,
    /// Diagonal of the axis-aligned bounds, metres.
    pub diameter_m: f64,
}

/// A sphere by subdividing an octahedron `levels` times, projected onto the radius.
fn sphere(radius: f64, levels: usize) -> TriangleMesh {
    let mut vertices = vec![
        Point3::new(1.0, 0.0, 0.0),
        Point3::new(-1.0, 0.0, 0.0),
        Point3::new(0.0, 1.0, 0.0),
        Point3::new(0.0, -1.0, 0.0),
        Point3::new(0.0, 0.0, 1.0),
        Point3::new(0.0, 0.0, -1.0),
    ];
    let mut triangles: Vec<[usize; 3]> = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    for _ in 0..levels {
        let mut next = Vec::with_capacity(triangles.len() * 4);
        let mut midpoint = std::collections::HashMap::new();
        let mut mid = |a: usize, b: usize, vertices: &mut Vec<Point3<f64>>| {
            *midpoint.entry((a.min(b), a.max(b))).or_insert_with(|| {
                vertices.push(Point3::from(
                    (vertices[a].coords + vertices[b].coords).normalize(),
                ));
                vertices.len() - 1
            })
        };
        for [a, b, c] in triangles {
            let (ab, bc, ca) = (
                mid(a, b, &mut vertices),
                mid(b, c, &mut vertices),
                mid(c, a, &mut vertices),
            );
            next.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
        }
        triangles = next;
    }
    TriangleMesh {
        vertices: vertices
            .iter()
            .map(|v| Point3::from(v.coords * radius))
            .collect(),
        triangles,
    }
}

fn piece_mesh(shape: &PieceShape) -> TriangleMesh {
    match shape {
        PieceShape::Box { half_extents } => TriangleMesh::cuboid(*half_extents),
        PieceShape::Sphere { radius } => sphere(*radius, 3),
        PieceShape::Cylinder {
            radius,
            half_height,
        } => TriangleMesh::cylinder(*radius, 2.0 * half_height, 48),
        PieceShape::Capsule {
            radius,
            half_length,
        } => {
            // The tube without either cap disc: a disc inside the capsule would make its two
            // ends differ, and the model would not turn over as the capsule does.
            let segments = 48;
            let mut body =
                TriangleMesh::cylinder_with_caps(*radius, 2.0 * half_length, segments, false);
            body.triangles.retain(|t| !t.contains(&(2 * segments)));
            let cap = sphere(*radius, 3);
            TriangleMesh::merged(&[
                body,
                cap.transformed(&Isometry3::translation(0.0, 0.0, *half_length)),
                cap.transformed(&Isometry3::translation(0.0, 0.0, -half_length)),
            ])
        }
        PieceShape::Mesh { vertices, faces } => TriangleMesh {
            vertices: vertices.clone(),
            triangles: faces.clone(),
        },
    }
}

/// Samples this close to another piece's solid are inside the object, metres.
const INSIDE_TOLERANCE_M: f32 = 5e-4;

/// The samples of the object's outer surface: a sample within [`INSIDE_TOLERANCE_M`] of two
/// pieces' solids (its own and another) lies where pieces meet or inside one — the faces
/// where a cup's wall panels overlap at its corners and meet its bottom, the cuts of a board
/// made of convex prisms. No camera sees those faces; kept, they would make the model's
/// turns look unlike the object's (a square board's quarter turn moves its inner cuts). A
/// sample set the filter would empty, or pieces parry cannot shape, is kept whole.
fn outer_surface(samples: PointCloud, pieces: &[&crate::ingest::ObjectPiece]) -> PointCloud {
    if pieces.len() < 2 {
        return samples;
    }
    let Some(solids) = pieces
        .iter()
        .map(|p| {
            super::true_geometry::parry_shape(&p.shape).map(|(shape, piece_from_shape)| {
                (
                    shape,
                    fmimic_shared::geometry::to_parry(&(p.object_from_piece * piece_from_shape)),
                )
            })
        })
        .collect::<Option<Vec<_>>>()
    else {
        return samples;
    };
    let keep: Vec<bool> = samples
        .points
        .iter()
        .map(|p| {
            let q = super::true_geometry::vec3(p);
            solids
                .iter()
                .filter(|(shape, pose)| {
                    shape.distance_to_point(pose, q, true) <= INSIDE_TOLERANCE_M
                })
                .count()
                < 2
        })
        .collect();
    if !keep.iter().any(|k| *k) {
        return samples;
    }
    let mut out = PointCloud::new(
        samples
            .points
            .iter()
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(p, _)| *p)
            .collect(),
    );
    out.normals = samples.normals.as_ref().map(|n| {
        n.iter()
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(n, _)| *n)
            .collect()
    });
    out
}

impl ObjectModel {
    /// The model of an object: its colliding pieces (all pieces if none collides), sampled with
    /// a fixed seed so the same description always gives the same model (`model_samples`).
    pub fn from_description(object: &ObjectDescription) -> Result<Self, GeometryError> {
        let colliding: Vec<_> = object.pieces.iter().filter(|p| p.collides).collect();
        let pieces = if colliding.is_empty() {
            object.pieces.iter().collect()
        } else {
            colliding
        };
        let parts: Vec<TriangleMesh> = pieces
            .iter()
            .map(|p| piece_mesh(&p.shape).transformed(&p.object_from_piece))
            .collect();
        let mesh = TriangleMesh::merged(&parts);
        // Sampled as the edge samples a model it perceives (`model_samples`), less the faces
        // inside the object.
        let points_in_object = outer_surface(model_samples(&mesh)?, &pieces);
        let (lo, hi) = points_in_object.bounds().ok_or(GeometryError::EmptyInput {
            what: "object model",
        })?;
        Ok(Self {
            name: object.name.clone(),
            mesh,
            points_in_object,
            diameter_m: (hi - lo).norm(),
        })
    }

    /// Edge lengths of the model's axis-aligned bounding box in the object frame.
    pub fn bbox_size_m(&self) -> Vector3<f64> {
        self.points_in_object
            .bounds()
            .map(|(lo, hi)| hi - lo)
            .unwrap_or_else(Vector3::zeros)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ingest::ObjectPiece;

    fn object(shape: PieceShape) -> ObjectDescription {
        ObjectDescription {
            name: "thing".into(),
            mask_id: 1,
            joint: "free".into(),
            parent: String::new(),
            pieces: vec![ObjectPiece {
                shape,
                object_from_piece: Isometry3::translation(0.0, 0.0, 0.05),
                collides: true,
            }],
        }
    }

    #[test]
    fn faces_inside_the_object_are_not_sampled() {
        // Two 4 cm cubes overlapping by 1 cm along x: the faces of each inside the other (and
        // the overlap's) are inside the object.
        let cube = |x: f64| ObjectPiece {
            shape: PieceShape::Box {
                half_extents: Vector3::new(0.02, 0.02, 0.02),
            },
            object_from_piece: Isometry3::translation(x, 0.0, 0.0),
            collides: true,
        };
        let m = ObjectModel::from_description(&ObjectDescription {
            pieces: vec![cube(0.0), cube(0.03)],
            ..object(PieceShape::Sphere { radius: 0.01 })
        })
        .unwrap();
        let inside = |p: &Point3<f64>, x: f64| {
            (p.x - x).abs() < 0.019 && p.y.abs() < 0.019 && p.z.abs() < 0.019
        };
        let points = &m.points_in_object.points;
        assert!(
            points.iter().all(|p| !inside(p, 0.0) && !inside(p, 0.03)),
            "a sample inside a cube"
        );
        // The outer surface is all there: every face of the union has samples.
        for (axis, value) in [(0, -0.02), (0, 0.05), (1, 0.02), (1, -0.02), (2, 0.02)] {
            assert!(
                points.iter().any(|p| (p[axis] - value).abs() < 1e-6),
                "no sample on the face {axis} = {value}"
            );
        }
        assert_eq!(
            m.points_in_object.normals.as_ref().map(Vec::len),
            Some(points.len())
        );
    }

    #[test]
    fn box_model_has_the_box_bounds_and_area() {
        let m = ObjectModel::from_description(&object(PieceShape::Box {
            half_extents: Vector3::new(0.02, 0.03, 0.05),
        }))
        .unwrap();
        approx::assert_relative_eq!(
            m.mesh.area(),
            2.0 * (0.04 * 0.06 + 0.04 * 0.1 + 0.06 * 0.1),
            epsilon = 1e-12
        );
        let size = m.bbox_size_m();
        assert!(
            (size - Vector3::new(0.04, 0.06, 0.1)).norm() < 2e-3,
            "{size}"
        );
        let c = m.points_in_object.centroid().unwrap();
        assert!((c - Point3::new(0.0, 0.0, 0.05)).norm() < 2e-3);
    }

    #[test]
    fn sphere_points_lie_on_the_sphere() {
        let m =
            ObjectModel::from_description(&object(PieceShape::Sphere { radius: 0.04 })).unwrap();
        let centre = Point3::new(0.0, 0.0, 0.05);
        for p in &m.points_in_object.points {
            let r = (p - centre).norm();
            assert!((0.039..=0.04 + 1e-12).contains(&r), "{r}");
        }
        // An octahedron subdivided 3 times covers the sphere to within 1.5 % of its area.
        let exact = 4.0 * std::f64::consts::PI * 0.04 * 0.04;
        assert!((m.mesh.area() - exact).abs() / exact < 0.015);
    }

    #[test]
    fn bad_mesh_piece_is_an_error() {
        let bad = PieceShape::Mesh {
            vertices: vec![Point3::new(f64::NAN, 0.0, 0.0); 4],
            faces: vec![[0, 1, 2]],
        };
        assert!(ObjectModel::from_description(&object(bad)).is_err());
    }
}
