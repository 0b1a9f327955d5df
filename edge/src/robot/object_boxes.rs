//! Object properties P_o from perception: the bounding box the robot reports for each object
//! it perceives (`object_boxes`), as the executor's `ObjectProperties`.
//!
//! In the sim the bridge computes each box from the object's geometry; on a real robot it would
//! be fitted to the object's segmented point cloud. Either way it is in the frame of the pose
//! the robot reports for the object, as a skill's object properties are in theirs.

use std::collections::BTreeMap;

use fmimic_shared::model::ObjectProperties;
use fmimic_shared::model::model_symmetry::mesh_symmetry;

use super::{ErrorCode, ObjectBox, Robot, RobotError};

/// A category word from an object name: the name without a variant number (`block_2` →
/// `block`), as the learner names a skill's object categories.
fn category(name: &str) -> String {
    name.trim_end_matches(|c: char| c.is_ascii_digit() || c == '_')
        .to_owned()
}

/// The properties of perceived boxes, by object name (the last box of a name repeated wins).
pub fn properties_of_boxes(boxes: &[ObjectBox]) -> BTreeMap<String, ObjectProperties> {
    boxes
        .iter()
        .map(|b| {
            (
                b.name.clone(),
                ObjectProperties {
                    name: b.name.clone(),
                    category: category(&b.name),
                    bbox_size_m: b.bbox_size_m,
                    object_from_bbox: b.object_from_bbox,
                    mesh: None,
                    perceived_symmetry: b.model.as_ref().and_then(|m| {
                        mesh_symmetry(m)
                            .inspect_err(|e| {
                                log::warn!(
                                    "object {}: perceived model unusable ({e}); its symmetry is \
                                     the skills' own",
                                    b.name
                                );
                            })
                            .ok()
                    }),
                },
            )
        })
        .collect()
}

/// The properties `robot` perceives for its objects. A bridge that predates the command refuses
/// it as a bad request: then none are known (logged once here), and the executor falls back to
/// the retrieved skills' own. Any other failure — a reply that does not validate, an
/// unreachable robot — is the caller's error.
pub fn perceived_properties(
    robot: &mut dyn Robot,
) -> Result<BTreeMap<String, ObjectProperties>, RobotError> {
    match robot.object_boxes() {
        Ok(boxes) => Ok(properties_of_boxes(&boxes)),
        Err(RobotError::Refused {
            code: ErrorCode::BadRequest,
            message,
            ..
        }) => {
            log::info!(
                "robot {} reports no object boxes ({message}): running on the skills' object \
                 properties",
                robot.name()
            );
            Ok(BTreeMap::new())
        }
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::robot::{Motion, Observation, Variant};
    use nalgebra::{Isometry3, Vector3};

    /// A robot that answers object_boxes (with the error, else a lid's box) and nothing else.
    struct Boxes(Option<RobotError>);

    fn unreachable() -> RobotError {
        RobotError::Unreachable {
            robot: "fake".into(),
            command: "any",
            reason: "not served".into(),
        }
    }

    impl Robot for Boxes {
        fn name(&self) -> &str {
            "fake"
        }
        fn reset(&mut self, _: &str, _: Variant, _: u64) -> Result<Observation, RobotError> {
            Err(unreachable())
        }
        fn observe(&mut self) -> Result<Observation, RobotError> {
            Err(unreachable())
        }
        fn move_to(&mut self, _: &Isometry3<f64>, _: f64, _: f64) -> Result<Motion, RobotError> {
            Err(unreachable())
        }
        fn move_until_contact(
            &mut self,
            _: &Vector3<f64>,
            _: f64,
            _: f64,
            _: f64,
        ) -> Result<Motion, RobotError> {
            Err(unreachable())
        }
        fn set_gripper(&mut self, _: f64, _: f64) -> Result<Motion, RobotError> {
            Err(unreachable())
        }
        fn query_success(&mut self) -> Result<bool, RobotError> {
            Err(unreachable())
        }
        fn object_boxes(&mut self) -> Result<Vec<ObjectBox>, RobotError> {
            match self.0.take() {
                Some(e) => Err(e),
                None => Ok(vec![ObjectBox {
                    name: "lid".into(),
                    bbox_size_m: [0.18, 0.18, 0.036],
                    object_from_bbox: Isometry3::translation(0.0, 0.0, 0.015),
                    model: None,
                }]),
            }
        }
    }

    #[test]
    fn a_bridge_that_predates_object_boxes_gives_no_properties_and_no_error() {
        let old = RobotError::Refused {
            robot: "fake".into(),
            command: "object_boxes",
            code: ErrorCode::BadRequest,
            message: "command: unknown command 'object_boxes'".into(),
        };
        assert!(
            perceived_properties(&mut Boxes(Some(old)))
                .unwrap()
                .is_empty()
        );
        assert!(perceived_properties(&mut Boxes(Some(unreachable()))).is_err());
        let p = perceived_properties(&mut Boxes(None)).unwrap();
        assert_eq!(p["lid"].bbox_size_m, [0.18, 0.18, 0.036]);
    }

    #[test]
    fn boxes_become_properties_with_a_category() {
        let boxes = [ObjectBox {
            name: "block_2".into(),
            bbox_size_m: [0.04, 0.04, 0.04],
            object_from_bbox: Isometry3::translation(0.0, 0.0, 0.02),
            model: None,
        }];
        let p = properties_of_boxes(&boxes);
        let b = &p["block_2"];
        assert_eq!(b.category, "block");
        assert_eq!(b.bbox_size_m, [0.04, 0.04, 0.04]);
        assert_eq!(b.object_from_bbox, Isometry3::translation(0.0, 0.0, 0.02));
        assert!(b.mesh.is_none());
    }
}
