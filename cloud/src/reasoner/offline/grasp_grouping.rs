//! Offline grasp grouping: each grasp keypoint frame gets a geometric part label from where it
//! sits in the object's bounding box (normalised coordinates u ∈ [−½, ½]³, z up):
//! `end` of an elongated object (its long side at least twice the next, |u_long| > 0.3),
//! `top` (u_z > 0.3), `bottom` (u_z < −0.3), else `side`. Grasps with one label form a group
//! unless their approach directions (the gripper's z axes) differ by more than 60°, which
//! splits them (single-link clustering). Φ_s names the parts.

use fmimic_shared::model::{KeypointFrame, ObjectProperties, SemanticConstraint};
use fmimic_shared::reasoner::{GraspGroup, GraspGrouping, GraspGroupingRequest, ReasonerError};
use nalgebra::Vector3;

const MAX_APPROACH_SPREAD_RAD: f64 = std::f64::consts::FRAC_PI_3;

/// The part of `object` a grasp at `grasp` (object frame) holds.
pub fn part_label(object: &ObjectProperties, grasp: &KeypointFrame) -> &'static str {
    let p = object.object_from_bbox.inverse()
        * nalgebra::Point3::from(grasp.object_from_keypoint.translation.vector);
    let size = Vector3::from(object.bbox_size_m);
    let u = Vector3::from_fn(|k, _| if size[k] > 1e-6 { p[k] / size[k] } else { 0.0 });
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| size[b].total_cmp(&size[a]));
    let (long, second) = (order[0], order[1]);
    if long != 2 && size[long] >= 2.0 * size[second] && u[long].abs() > 0.3 {
        return "end";
    }
    if u.z > 0.3 {
        "top"
    } else if u.z < -0.3 {
        "bottom"
    } else {
        "side"
    }
}

fn approach(grasp: &KeypointFrame) -> Vector3<f64> {
    grasp.object_from_keypoint.rotation * Vector3::z()
}

pub(super) fn group_grasps(request: &GraspGroupingRequest) -> Result<GraspGrouping, ReasonerError> {
    if request.grasps.is_empty() {
        return Err(ReasonerError::MissingInput {
            call: "grasp grouping",
            what: "at least one grasp keypoint frame",
        });
    }
    let mut groups: Vec<(String, Vec<&KeypointFrame>)> = Vec::new();
    for grasp in &request.grasps {
        let label = part_label(&request.object, grasp);
        let home = groups.iter_mut().find(|(part, members)| {
            part.starts_with(label)
                && members
                    .iter()
                    .any(|m| approach(m).angle(&approach(grasp)) <= MAX_APPROACH_SPREAD_RAD)
        });
        match home {
            Some((_, members)) => members.push(grasp),
            None => {
                let same = groups.iter().filter(|(p, _)| p.starts_with(label)).count();
                let part = if same == 0 {
                    label.to_owned()
                } else {
                    format!("{label}-{}", same + 1)
                };
                groups.push((part, vec![grasp]));
            }
        }
    }
    let object = request.object.name.replace('_', " ");
    let parts: Vec<String> = groups.iter().map(|(p, _)| p.clone()).collect();
    Ok(GraspGrouping {
        semantic: SemanticConstraint {
            text: format!("grasp the {object} by its {}", parts.join(" or its ")),
            groups: parts,
        },
        groups: groups
            .into_iter()
            .map(|(part, members)| GraspGroup {
                part,
                members: members.iter().map(|m| m.index).collect(),
            })
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, UnitQuaternion};

    fn grasp(index: u32, x: f64, y: f64, z: f64, pitch: f64) -> KeypointFrame {
        KeypointFrame {
            index,
            object: "brush".into(),
            object_from_keypoint: Isometry3::from_parts(
                nalgebra::Translation3::new(x, y, z),
                UnitQuaternion::from_euler_angles(0.0, pitch, 0.0),
            ),
        }
    }

    #[test]
    fn grasps_on_a_handle_and_on_the_head_are_two_groups() {
        let object = ObjectProperties {
            name: "brush".into(),
            category: "brush".into(),
            bbox_size_m: [0.2, 0.04, 0.03],
            object_from_bbox: Isometry3::identity(),
            mesh: None,
            perceived_symmetry: None,
        };
        let request = GraspGroupingRequest {
            subtask_text: "grasp the brush".into(),
            object,
            grasps: vec![
                grasp(1, 0.08, 0.0, 0.0, std::f64::consts::PI),
                grasp(2, 0.09, 0.005, 0.0, std::f64::consts::PI),
                grasp(3, 0.0, 0.0, 0.0, std::f64::consts::PI),
                grasp(4, 0.01, 0.0, 0.0, std::f64::consts::PI),
            ],
            image_png: None,
        };
        let answer = group_grasps(&request).unwrap();
        assert!(answer.check(&request).is_ok());
        assert_eq!(answer.groups.len(), 2);
        assert_eq!(answer.groups[0].part, "end");
        assert_eq!(answer.groups[0].members, [1, 2]);
        assert_eq!(answer.groups[1].part, "side");
        assert_eq!(
            answer.semantic.text,
            "grasp the brush by its end or its side"
        );
    }
}
