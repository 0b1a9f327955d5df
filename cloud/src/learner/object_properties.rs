//! Object properties P_o (paper: 3-D bounding boxes) and meshes of the objects a skill is
//! learned on, from the object models grounding used.

use fmimic_shared::model::{ObjectMesh, ObjectProperties};
use fmimic_shared::validate::SCHEMA_VERSION;
use nalgebra::{Isometry3, Vector3};

use crate::grounding::ObjectModel;

/// Bounding box of the floating parallel-jaw gripper's fingers (width open, depth, height), m:
/// the slave object of grasps and held motions.
pub const GRIPPER_BBOX_M: [f64; 3] = [0.02, 0.1, 0.05];
pub const GRIPPER: &str = "gripper";
/// The parallel-jaw fingers in the TCP frame (y closing, z approach): tips `FINGER_TIP_M` past
/// the TCP, `FINGER_LENGTH_M` long, `FINGER_DEPTH_M` wide along x, `FINGER_THICKNESS_M` thick;
/// the widest opening (m).
pub const FINGER_TIP_M: f64 = 0.015;
pub const FINGER_LENGTH_M: f64 = 0.05;
pub const FINGER_DEPTH_M: f64 = 0.02;
pub const FINGER_THICKNESS_M: f64 = 0.012;
pub const MAX_OPENING_M: f64 = 0.08;

/// A category from a name: the name without a variant number (`block_2` → `block`).
pub fn category(name: &str) -> String {
    name.trim_end_matches(|c: char| c.is_ascii_digit() || c == '_')
        .to_owned()
}

/// P_o of a modelled object and its mesh (referenced by content hash).
pub fn properties(model: &ObjectModel) -> (ObjectProperties, ObjectMesh) {
    let mesh = ObjectMesh {
        schema_version: SCHEMA_VERSION,
        vertices: model
            .mesh
            .vertices
            .iter()
            .map(|p| [p.x, p.y, p.z])
            .collect(),
        triangles: model
            .mesh
            .triangles
            .iter()
            .map(|t| [t[0] as u32, t[1] as u32, t[2] as u32])
            .collect(),
    };
    let (lo, hi) = model
        .points_in_object
        .bounds()
        .map(|(lo, hi)| (lo.coords, hi.coords))
        .unwrap_or((Vector3::zeros(), Vector3::zeros()));
    let properties = ObjectProperties {
        name: model.name.clone(),
        category: category(&model.name),
        bbox_size_m: (hi - lo).into(),
        object_from_bbox: Isometry3::translation(
            (lo.x + hi.x) / 2.0,
            (lo.y + hi.y) / 2.0,
            (lo.z + hi.z) / 2.0,
        ),
        mesh: Some(mesh.content_hash()),
        perceived_symmetry: None,
    };
    (properties, mesh)
}

/// P_o of the gripper (no mesh).
pub fn gripper_properties(name: &str) -> ObjectProperties {
    ObjectProperties {
        name: name.to_owned(),
        category: GRIPPER.to_owned(),
        bbox_size_m: GRIPPER_BBOX_M,
        object_from_bbox: Isometry3::identity(),
        mesh: None,
        perceived_symmetry: None,
    }
}
