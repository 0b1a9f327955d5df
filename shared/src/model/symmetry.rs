//! Rotational symmetry of an object model and its canonical frame. A pose tracker (ICP,
//! FoundationPose) cannot see an object's rotation about a symmetry axis: the tracked rotation
//! of a plate about its axis, or of a ball, is arbitrary and changes from frame to frame and
//! from scene to scene. Keypoint frames of such an object are kept in its canonical frame: the
//! object's origin with the unobservable rotation fixed by the world's axes.

use nalgebra::{Isometry3, Matrix3, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Symmetry {
    /// Symmetric under rotation about the object's z axis (cups, plates, cylinders).
    AboutZ,
    /// Symmetric under every rotation about its centre (balls).
    Spherical,
    /// Symmetric under a finite set of rotations about its origin besides the identity (a cube's
    /// quarter turns), as quaternions `[x, y, z, w]`.
    Finite { rotations_xyzw: Vec<[f64; 4]> },
}

/// The turns about the object's z axis a `Finite` symmetry is made of (radians in (0, 2π),
/// ascending), when every one of its rotations is about z (a cup of wall panels, a square
/// block's quarter turns); `None` for any other symmetry or a finite one with a rotation about
/// another axis.
pub fn z_turns(symmetry: &Symmetry) -> Option<Vec<f64>> {
    let Symmetry::Finite { rotations_xyzw } = symmetry else {
        return None;
    };
    let mut out = Vec::with_capacity(rotations_xyzw.len());
    for [x, y, z, w] in rotations_xyzw {
        let q =
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(*w, *x, *y, *z));
        let (axis, angle) = q.axis_angle()?;
        if axis.x.abs() > 1e-6 || axis.y.abs() > 1e-6 {
            return None;
        }
        let turn = (angle * axis.z.signum()).rem_euclid(std::f64::consts::TAU);
        out.push(turn);
    }
    out.sort_by(f64::total_cmp);
    (!out.is_empty()).then_some(out)
}

/// world_from_canonical of an object at `world_from_object` with `symmetry`: for `Finite`, the
/// equal pose nearest the world's rotation; for `AboutZ`, the
/// object's z axis kept and its x axis turned towards the world's x (the world's y when z is
/// along x); for `Spherical`, the world's rotation. The origin stays the object's.
pub fn canonical_pose(world_from_object: &Isometry3<f64>, symmetry: &Symmetry) -> Isometry3<f64> {
    let rotation = match symmetry {
        // Of the poses the symmetry makes equal, the one turned least from the world's axes.
        Symmetry::Finite { rotations_xyzw } => rotations_xyzw
            .iter()
            .map(|q| {
                world_from_object.rotation
                    * UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]))
            })
            .chain(std::iter::once(world_from_object.rotation))
            .min_by(|a, b| a.angle().total_cmp(&b.angle()))
            .unwrap_or(world_from_object.rotation),
        Symmetry::Spherical => UnitQuaternion::identity(),
        Symmetry::AboutZ => {
            let z = world_from_object.rotation * Vector3::z();
            let reference = if z.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let x = (reference - z * z.dot(&reference)).normalize();
            let y = z.cross(&x);
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                Matrix3::from_columns(&[x, y, z]),
            ))
        }
    };
    Isometry3::from_parts(
        Translation3::from(world_from_object.translation.vector),
        rotation,
    )
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_z_turns_of_a_finite_symmetry_about_z_alone() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let quarter = Symmetry::Finite {
            rotations_xyzw: vec![[0.0, 0.0, h, h], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, -h, h]],
        };
        let t = z_turns(&quarter).expect("turns about z");
        let pi = std::f64::consts::PI;
        for (got, want) in t.iter().zip([pi / 2.0, pi, 1.5 * pi]) {
            assert!((got - want).abs() < 1e-9, "{t:?}");
        }
        let flip = Symmetry::Finite {
            rotations_xyzw: vec![[1.0, 0.0, 0.0, 0.0]],
        };
        assert!(z_turns(&flip).is_none());
        assert!(z_turns(&Symmetry::AboutZ).is_none());
    }

    #[test]
    fn the_canonical_frame_ignores_the_rotation_about_the_symmetry_axis() {
        let tilt = UnitQuaternion::from_euler_angles(0.2, -0.1, 0.0);
        let at = |yaw: f64| {
            Isometry3::from_parts(
                Translation3::new(0.1, -0.2, 0.3),
                tilt * UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            )
        };
        let a = canonical_pose(&at(0.3), &Symmetry::AboutZ);
        let b = canonical_pose(&at(-2.1), &Symmetry::AboutZ);
        assert!(a.rotation.angle_to(&b.rotation) < 1e-9);
        assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
        // The symmetry axis is kept.
        let z = at(0.3).rotation * Vector3::z();
        assert!((a.rotation * Vector3::z() - z).norm() < 1e-9);
        let s = canonical_pose(&at(1.0), &Symmetry::Spherical);
        assert!(s.rotation.angle() < 1e-12);
        // A cube turned a quarter about x and 30° about z is the cube turned 30° about z.
        let quarter = |axis: Vector3<f64>| {
            let q = UnitQuaternion::from_scaled_axis(axis * std::f64::consts::FRAC_PI_2);
            let c = q.quaternion().coords;
            [c.x, c.y, c.z, c.w]
        };
        let cube = Symmetry::Finite {
            rotations_xyzw: vec![quarter(Vector3::x()), quarter(-Vector3::x())],
        };
        let upright = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5);
        let tipped =
            upright * UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0);
        let c = canonical_pose(
            &Isometry3::from_parts(Translation3::identity(), tipped),
            &cube,
        );
        assert!(c.rotation.angle_to(&upright) < 1e-9);
    }
}
