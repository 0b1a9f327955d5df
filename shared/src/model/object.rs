//! Object properties P_o and object meshes (stored by content hash).

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use super::{ContentHash, Symmetry, packed, pose};
use crate::validate::{self as v, Validate, ValidationError};

/// Properties P_o of an object, as the reasoner and the skill program see them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectProperties {
    pub name: String,
    /// Category word used in text ("cup", "drawer"); free text.
    pub category: String,
    /// Edge lengths of the oriented 3-D bounding box, metres.
    pub bbox_size_m: [f64; 3],
    /// The bounding box's centre and axes in the object frame.
    #[serde(with = "pose")]
    pub object_from_bbox: Isometry3<f64>,
    /// The object's mesh in the bank, when known.
    pub mesh: Option<ContentHash>,
    /// The rotational symmetry of the model a robot perceives the object with, on the robot's
    /// scene, when its perception reports one (`Finite` with no rotations: that model keeps
    /// no turn). A skill takes the object's pose modulo only the turns both this and its own
    /// demos' models keep (`model_symmetry::applicable_symmetry`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub perceived_symmetry: Option<Symmetry>,
}

/// A triangle mesh in the object frame (metres), referenced by [`ContentHash`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectMesh {
    pub schema_version: u32,
    #[serde(with = "packed::points")]
    pub vertices: Vec<[f64; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

impl ObjectMesh {
    pub fn content_hash(&self) -> ContentHash {
        ContentHash::of(self)
    }
}

impl Validate for ObjectProperties {
    fn validate(&self) -> Result<(), ValidationError> {
        v::name("name", &self.name)?;
        v::text("category", &self.category, v::MAX_NAME_BYTES)?;
        for (i, s) in self.bbox_size_m.iter().enumerate() {
            v::in_range(&format!("bbox_size_m[{i}]"), *s, 0.0, 10.0)?;
        }
        v::pose("object_from_bbox", &self.object_from_bbox)?;
        if let Some(h) = &self.mesh {
            h.validate()?;
        }
        Ok(())
    }
}

/// Most vertices of one mesh.
pub const MAX_MESH_VERTICES: usize = 1_000_000;

impl Validate for ObjectMesh {
    fn validate(&self) -> Result<(), ValidationError> {
        v::version("ObjectMesh", self.schema_version)?;
        v::items("vertices", self.vertices.len(), MAX_MESH_VERTICES)?;
        v::items("triangles", self.triangles.len(), 2 * MAX_MESH_VERTICES)?;
        for (i, p) in self.vertices.iter().enumerate() {
            v::finite_all(&format!("vertices[{i}]"), p)?;
        }
        let n = self.vertices.len() as u32;
        if let Some(i) = self
            .triangles
            .iter()
            .position(|t| t.iter().any(|&k| k >= n))
        {
            return Err(ValidationError::Invalid {
                field: format!("triangles[{i}]"),
                reason: format!("vertex index out of range (mesh has {n} vertices)"),
            });
        }
        Ok(())
    }
}
