//! The shapes feasibility checks for collisions (parry3d): the gripper's palm, flange and
//! fingers in its TCP frame, and the scene's objects as their oriented bounding boxes.

use fmimic_shared::geometry::to_parry;
use nalgebra::{Isometry3, Translation3, Vector3};
use parry3d::math::{Pose, Vec3};
use parry3d::query;
use parry3d::shape::Cuboid;

use crate::adapter::SceneObject;

/// The table's name, as a scene's shapes name its slab.
pub const TABLE: &str = "table";

/// A box in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneShape {
    pub name: String,
    pub world_from_box: Isometry3<f64>,
    pub half_extents_m: [f64; 3],
}

/// The parallel-jaw gripper as boxes in its TCP frame (z: palm → fingertips, y: closing axis).
/// Defaults are the sim's floating gripper (`fmimic_sim.robot`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperGeometry {
    /// Fingertips lie this far past the TCP along z (m).
    pub finger_tip_m: f64,
    pub finger_length_m: f64,
    pub finger_thickness_m: f64,
    /// Finger extent along the TCP x axis (m).
    pub finger_depth_m: f64,
    pub palm_half_m: [f64; 3],
    /// The flange above the palm, as a box (m).
    pub flange_half_m: [f64; 3],
}

impl Default for GripperGeometry {
    fn default() -> Self {
        Self {
            finger_tip_m: 0.015,
            finger_length_m: 0.05,
            finger_thickness_m: 0.012,
            finger_depth_m: 0.02,
            palm_half_m: [0.03, 0.055, 0.015],
            flange_half_m: [0.035, 0.035, 0.02],
        }
    }
}

impl GripperGeometry {
    /// The gripper's boxes (TCP frame pose, half extents) with the fingers `width_m` apart.
    pub fn parts(&self, width_m: f64) -> Vec<(Isometry3<f64>, [f64; 3])> {
        let finger_z = self.finger_tip_m - self.finger_length_m / 2.0;
        let finger_half = [
            self.finger_depth_m / 2.0,
            self.finger_thickness_m / 2.0,
            self.finger_length_m / 2.0,
        ];
        let palm_bottom = self.finger_tip_m - self.finger_length_m;
        let palm_z = palm_bottom - self.palm_half_m[2];
        let flange_z = palm_z - self.palm_half_m[2] - self.flange_half_m[2];
        let y = width_m.max(0.0) / 2.0 + self.finger_thickness_m / 2.0;
        vec![
            (Isometry3::translation(0.0, y, finger_z), finger_half),
            (Isometry3::translation(0.0, -y, finger_z), finger_half),
            (Isometry3::translation(0.0, 0.0, palm_z), self.palm_half_m),
            (
                Isometry3::translation(0.0, 0.0, flange_z),
                self.flange_half_m,
            ),
        ]
    }
}

/// The objects of the scene whose properties (bounding boxes) are known, as boxes; and the
/// table top (z = `table_z_m`) as a slab below it, in place of a perceived `table` object's box
/// (tilted by perception noise, that box stands a few millimetres above the top at its edges).
pub fn scene_shapes(scene: &[SceneObject], table_z_m: Option<f64>) -> Vec<SceneShape> {
    let mut shapes: Vec<SceneShape> = scene
        .iter()
        .filter(|o| !(table_z_m.is_some() && o.name == TABLE))
        .filter_map(|o| {
            o.properties.as_ref().map(|p| SceneShape {
                name: o.name.clone(),
                world_from_box: o.world_from_object * p.object_from_bbox,
                half_extents_m: [
                    p.bbox_size_m[0] / 2.0,
                    p.bbox_size_m[1] / 2.0,
                    p.bbox_size_m[2] / 2.0,
                ],
            })
        })
        .collect();
    if let Some(z) = table_z_m {
        shapes.push(SceneShape {
            name: TABLE.into(),
            world_from_box: Translation3::from(Vector3::new(0.0, 0.0, z - 0.05)).into(),
            half_extents_m: [5.0, 5.0, 0.05],
        });
    }
    shapes
}

fn cuboid(h: &[f64; 3]) -> Cuboid {
    Cuboid::new(Vec3::new(h[0] as f32, h[1] as f32, h[2] as f32))
}

/// The names of the shapes the gripper at `world_from_gripper` (fingers `width_m` apart)
/// intersects.
pub fn gripper_collisions<'s>(
    geometry: &GripperGeometry,
    world_from_gripper: &Isometry3<f64>,
    width_m: f64,
    shapes: impl IntoIterator<Item = &'s SceneShape>,
) -> Vec<&'s str> {
    let parts: Vec<(Pose, Cuboid)> = geometry
        .parts(width_m)
        .iter()
        .map(|(gripper_from_part, h)| {
            (
                to_parry(&(world_from_gripper * gripper_from_part)),
                cuboid(h),
            )
        })
        .collect();
    shapes
        .into_iter()
        .filter(|s| {
            let pose = to_parry(&s.world_from_box);
            let shape = cuboid(&s.half_extents_m);
            parts.iter().any(|(part_pose, part)| {
                // Box–box is always supported; an unsupported pair would count as free.
                query::intersection_test(part_pose, part, &pose, &shape)
                    .map(|r| r.intersecting)
                    .unwrap_or(false)
            })
        })
        .map(|s| s.name.as_str())
        .collect()
}

/// The names of the shapes a box (`world_from_box`, half extents) intersects.
pub fn box_collisions<'s>(
    world_from_box: &Isometry3<f64>,
    half_extents_m: &[f64; 3],
    shapes: impl IntoIterator<Item = &'s SceneShape>,
) -> Vec<&'s str> {
    let pose = to_parry(world_from_box);
    let shape = cuboid(half_extents_m);
    shapes
        .into_iter()
        .filter(|s| {
            query::intersection_test(
                &pose,
                &shape,
                &to_parry(&s.world_from_box),
                &cuboid(&s.half_extents_m),
            )
            .map(|r| r.intersecting)
            .unwrap_or(false)
        })
        .map(|s| s.name.as_str())
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use nalgebra::UnitQuaternion;

    fn block(name: &str, x: f64, y: f64, z: f64, half: f64) -> SceneShape {
        SceneShape {
            name: name.into(),
            world_from_box: Isometry3::translation(x, y, z),
            half_extents_m: [half; 3],
        }
    }

    /// Fingers pointing down (TCP z = −world z), as the sim gripper hangs.
    fn down(x: f64, y: f64, z: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        )
    }

    #[test]
    fn open_fingers_straddle_a_block_that_closed_fingers_hit() {
        let g = GripperGeometry::default();
        // A 4 cm block centred on the TCP: the open fingers (8 cm) clear it, closed ones do not.
        let shapes = [block("cube", 0.3, 0.0, 0.05, 0.02)];
        assert!(gripper_collisions(&g, &down(0.3, 0.0, 0.05), 0.08, &shapes).is_empty());
        assert_eq!(
            gripper_collisions(&g, &down(0.3, 0.0, 0.05), 0.0, &shapes),
            ["cube"]
        );
        // Far above it: free either way.
        assert!(gripper_collisions(&g, &down(0.3, 0.0, 0.30), 0.0, &shapes).is_empty());
    }

    #[test]
    fn fingertips_below_the_table_top_collide_with_the_table() {
        let g = GripperGeometry::default();
        let shapes = scene_shapes(&[], Some(0.0));
        // Fingertips 1.5 cm past the TCP: TCP at 1 cm puts them 5 mm into the table.
        assert_eq!(
            gripper_collisions(&g, &down(0.0, 0.0, 0.01), 0.08, &shapes),
            ["table"]
        );
        assert!(gripper_collisions(&g, &down(0.0, 0.0, 0.02), 0.08, &shapes).is_empty());
    }

    #[test]
    fn a_perceived_table_is_the_slab_alone() {
        // Perceived 0.3° off level, the table's box would stand 2 mm above its top at its edge.
        let table = SceneObject {
            name: TABLE.into(),
            world_from_object: Isometry3::rotation(Vector3::new(0.005, 0.0, 0.0)),
            properties: Some(fmimic_shared::model::ObjectProperties {
                name: TABLE.into(),
                category: TABLE.into(),
                bbox_size_m: [0.9, 1.2, 0.04],
                object_from_bbox: Isometry3::translation(0.0, 0.0, -0.02),
                mesh: None,
                perceived_symmetry: None,
            }),
            symmetry_turn_rad: 0.0,
        };
        let shapes = scene_shapes(std::slice::from_ref(&table), Some(0.0));
        assert_eq!(shapes.len(), 1);
        assert_eq!(shapes[0].half_extents_m, [5.0, 5.0, 0.05]);
        // Without a slab the perceived box is all there is of the table.
        assert_eq!(scene_shapes(&[table], None).len(), 1);
    }
}
