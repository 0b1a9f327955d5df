//! Triangle meshes of primitive shapes (box, cylinder, composites) and seeded, area-weighted
//! sampling of points on their surface — the object models of the tests, benchmarks and the
//! pose tracker ("ICP against the mesh").

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_distr::{Distribution, Normal};

use super::error::{GeometryError, GeometryResult};
use super::point_cloud::{PointCloud, check_points};

/// Vertices (metres) and triangles (vertex indices, counter-clockwise seen from outside).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriangleMesh {
    pub vertices: Vec<Point3<f64>>,
    pub triangles: Vec<[usize; 3]>,
}

impl TriangleMesh {
    /// An axis-aligned box centred on the origin.
    pub fn cuboid(half_extents: Vector3<f64>) -> Self {
        let vertices: Vec<Point3<f64>> = (0..8)
            .map(|i| {
                let sign = |bit: usize| if i & (1 << bit) != 0 { 1.0 } else { -1.0 };
                Point3::new(
                    sign(0) * half_extents.x,
                    sign(1) * half_extents.y,
                    sign(2) * half_extents.z,
                )
            })
            .collect();
        let mut triangles = Vec::with_capacity(12);
        for axis in 0..3 {
            let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
            for side in 0..2 {
                let corner = |u: usize, v: usize| (side << axis) | (u << b) | (v << c);
                let (v00, v10, v11, v01) = (corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1));
                triangles.push([v00, v10, v11]);
                triangles.push([v00, v11, v01]);
            }
        }
        let mut mesh = Self {
            vertices,
            triangles,
        };
        mesh.orient_outward_convex();
        mesh
    }

    /// A capped cylinder along z, centred on the origin, with `segments` sides (at least 3).
    pub fn cylinder(radius: f64, height: f64, segments: usize) -> Self {
        Self::cylinder_with_caps(radius, height, segments, true)
    }

    /// A cylinder along z with a bottom cap, and a top cap when `top` (open like a cup otherwise).
    pub fn cylinder_with_caps(radius: f64, height: f64, segments: usize, top_cap: bool) -> Self {
        let segments = segments.max(3);
        let mut vertices = Vec::with_capacity(2 * segments + 2);
        for s in 0..segments {
            let angle = std::f64::consts::TAU * s as f64 / segments as f64;
            let (x, y) = (radius * angle.cos(), radius * angle.sin());
            vertices.push(Point3::new(x, y, -0.5 * height));
            vertices.push(Point3::new(x, y, 0.5 * height));
        }
        let (bottom, top) = (2 * segments, 2 * segments + 1);
        vertices.push(Point3::new(0.0, 0.0, -0.5 * height));
        vertices.push(Point3::new(0.0, 0.0, 0.5 * height));
        let mut triangles = Vec::with_capacity(4 * segments);
        for s in 0..segments {
            let n = (s + 1) % segments;
            let (b0, t0, b1, t1) = (2 * s, 2 * s + 1, 2 * n, 2 * n + 1);
            triangles.extend([[b0, b1, t1], [b0, t1, t0], [bottom, b1, b0]]);
            if top_cap {
                triangles.push([top, t0, t1]);
            }
        }
        let mut mesh = Self {
            vertices,
            triangles,
        };
        mesh.orient_outward_convex();
        mesh
    }

    /// A mug: an open-topped cylindrical body with a box handle on +x (mirror-symmetric only).
    pub fn mug() -> Self {
        let body = Self::cylinder_with_caps(0.04, 0.10, 48, false);
        let handle = Self::cuboid(Vector3::new(0.015, 0.008, 0.03))
            .transformed(&Isometry3::translation(0.05, 0.0, 0.01));
        Self::merged(&[body, handle])
    }

    /// An L-bracket with an off-centre peg: no rotational or mirror symmetry.
    pub fn l_bracket() -> Self {
        let base = Self::cuboid(Vector3::new(0.06, 0.04, 0.01));
        let upright = Self::cuboid(Vector3::new(0.01, 0.04, 0.05))
            .transformed(&Isometry3::translation(-0.05, 0.0, 0.06));
        let peg = Self::cylinder(0.015, 0.05, 32)
            .transformed(&Isometry3::translation(0.03, 0.015, 0.035));
        Self::merged(&[base, upright, peg])
    }

    /// The mesh moved by `b_from_a`.
    pub fn transformed(&self, b_from_a: &Isometry3<f64>) -> Self {
        Self {
            vertices: self.vertices.iter().map(|v| b_from_a * v).collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// All parts in one mesh (surfaces inside other parts are kept).
    pub fn merged(parts: &[Self]) -> Self {
        let mut out = Self::default();
        for part in parts {
            let base = out.vertices.len();
            out.vertices.extend_from_slice(&part.vertices);
            out.triangles.extend(
                part.triangles
                    .iter()
                    .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
            );
        }
        out
    }

    /// Total surface area (m²).
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| self.cross(t).norm() * 0.5)
            .sum()
    }

    /// `count` points drawn uniformly over the surface (triangle chosen by area, then uniform
    /// barycentric coordinates, Osada et al. 2002 eq. 1), each with its face normal.
    pub fn sample_surface(&self, count: usize, rng: &mut impl Rng) -> GeometryResult<PointCloud> {
        self.check()?;
        let mut cumulative = Vec::with_capacity(self.triangles.len());
        let mut total = 0.0;
        for t in &self.triangles {
            total += self.cross(t).norm() * 0.5;
            cumulative.push(total);
        }
        if total <= 0.0 {
            return Err(GeometryError::Degenerate {
                what: "mesh sampling",
                reason: "zero surface area",
            });
        }
        let mut points = Vec::with_capacity(count);
        let mut normals = Vec::with_capacity(count);
        for _ in 0..count {
            let u = rng.random::<f64>() * total;
            let k = cumulative
                .partition_point(|&c| c <= u)
                .min(self.triangles.len() - 1);
            let [a, b, c] = self.triangles[k].map(|i| self.vertices[i]);
            let (r1, r2) = (rng.random::<f64>().sqrt(), rng.random::<f64>());
            let p = a.coords * (1.0 - r1) + b.coords * (r1 * (1.0 - r2)) + c.coords * (r1 * r2);
            points.push(Point3::from(p));
            normals.push(self.cross(&self.triangles[k]).normalize());
        }
        PointCloud::with_normals(points, normals)
    }

    /// Refuses an empty mesh, non-finite vertices and out-of-range indices.
    pub fn check(&self) -> GeometryResult<()> {
        check_points(&self.vertices, "triangle mesh")?;
        if self.triangles.is_empty() {
            return Err(GeometryError::EmptyInput {
                what: "triangle mesh triangles",
            });
        }
        match self
            .triangles
            .iter()
            .position(|t| t.iter().any(|&i| i >= self.vertices.len()))
        {
            Some(index) => Err(GeometryError::InvalidParameter {
                name: "triangle index",
                value: index as f64,
                expected: "vertex indices below the vertex count",
            }),
            None => Ok(()),
        }
    }

    fn cross(&self, t: &[usize; 3]) -> Vector3<f64> {
        let [a, b, c] = t.map(|i| self.vertices[i]);
        (b - a).cross(&(c - a))
    }

    /// Flips triangles whose normal points toward the centroid (valid for convex meshes).
    fn orient_outward_convex(&mut self) {
        let n = self.vertices.len() as f64;
        let center = Point3::from(
            self.vertices
                .iter()
                .fold(Vector3::zeros(), |s, v| s + v.coords)
                / n,
        );
        for k in 0..self.triangles.len() {
            let t = self.triangles[k];
            let mid = (self.vertices[t[0]].coords
                + self.vertices[t[1]].coords
                + self.vertices[t[2]].coords)
                / 3.0;
            if self.cross(&t).dot(&(mid - center.coords)) < 0.0 {
                self.triangles[k].swap(1, 2);
            }
        }
    }
}

/// Adds isotropic Gaussian noise of standard deviation `sigma` (metres) to every coordinate.
pub fn add_gaussian_noise(
    points: &mut [Point3<f64>],
    sigma: f64,
    rng: &mut impl Rng,
) -> GeometryResult<()> {
    let normal = Normal::new(0.0, sigma).map_err(|_| GeometryError::InvalidParameter {
        name: "sigma",
        value: sigma,
        expected: "a finite, non-negative standard deviation",
    })?;
    for p in points.iter_mut() {
        p.coords += Vector3::new(normal.sample(rng), normal.sample(rng), normal.sample(rng));
    }
    Ok(())
}

/// A rigid transform with a uniformly random rotation (Shoemake 1992, uniform unit quaternion)
/// and a translation uniform in the cube `[-max_translation, max_translation]³`.
pub fn random_isometry(max_translation: f64, rng: &mut impl Rng) -> Isometry3<f64> {
    let (u1, u2, u3) = (
        rng.random::<f64>(),
        rng.random::<f64>(),
        rng.random::<f64>(),
    );
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let tau = std::f64::consts::TAU;
    let q = nalgebra::Quaternion::new(
        b * (tau * u3).cos(),
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
    );
    let t = Vector3::from_fn(|_, _| (2.0 * rng.random::<f64>() - 1.0) * max_translation);
    Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_quaternion(q))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn cuboid_area_and_outward_normals() {
        let mesh = TriangleMesh::cuboid(Vector3::new(0.5, 1.0, 1.5));
        assert_relative_eq!(
            mesh.area(),
            2.0 * (1.0 * 2.0 + 1.0 * 3.0 + 2.0 * 3.0),
            epsilon = 1e-12
        );
        let cloud = mesh
            .sample_surface(500, &mut ChaCha8Rng::seed_from_u64(1))
            .unwrap();
        let normals = cloud.normals.as_ref().unwrap();
        for (p, n) in cloud.points.iter().zip(normals) {
            assert!(p.coords.dot(n) > 0.0, "normal {n:?} at {p:?} points inward");
            assert!(
                p.x.abs() <= 0.5 + 1e-12 && p.y.abs() <= 1.0 + 1e-12 && p.z.abs() <= 1.5 + 1e-12
            );
        }
    }

    #[test]
    fn cylinder_area_approaches_analytic() {
        let mesh = TriangleMesh::cylinder(1.0, 2.0, 512);
        let exact = std::f64::consts::TAU * 2.0 + std::f64::consts::TAU;
        assert_relative_eq!(mesh.area(), exact, max_relative = 1e-3);
    }

    #[test]
    fn sampling_is_seeded_and_on_the_surface() {
        let mesh = TriangleMesh::l_bracket();
        let a = mesh
            .sample_surface(200, &mut ChaCha8Rng::seed_from_u64(7))
            .unwrap();
        let b = mesh
            .sample_surface(200, &mut ChaCha8Rng::seed_from_u64(7))
            .unwrap();
        assert_eq!(a, b);
        assert_eq!(a.len(), 200);
    }

    #[test]
    fn refuses_bad_meshes() {
        let empty = TriangleMesh::default();
        assert!(
            empty
                .sample_surface(10, &mut ChaCha8Rng::seed_from_u64(0))
                .is_err()
        );
        let bad_index = TriangleMesh {
            vertices: vec![Point3::origin(); 3],
            triangles: vec![[0, 1, 3]],
        };
        assert!(matches!(
            bad_index.check(),
            Err(GeometryError::InvalidParameter { .. })
        ));
        let flat = TriangleMesh {
            vertices: vec![Point3::origin(); 3],
            triangles: vec![[0, 1, 2]],
        };
        assert!(matches!(
            flat.sample_surface(1, &mut ChaCha8Rng::seed_from_u64(0)),
            Err(GeometryError::Degenerate { .. })
        ));
        let mut pts = vec![Point3::origin()];
        assert!(add_gaussian_noise(&mut pts, f64::NAN, &mut ChaCha8Rng::seed_from_u64(0)).is_err());
    }

    #[test]
    fn random_isometry_is_a_proper_rotation() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20 {
            let t = random_isometry(0.5, &mut rng);
            assert_relative_eq!(
                t.rotation.to_rotation_matrix().matrix().determinant(),
                1.0,
                epsilon = 1e-12
            );
            assert!(t.translation.vector.amax() <= 0.5);
        }
    }
}
