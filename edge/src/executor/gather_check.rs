//! Goal check of a sweep (paper "Fine-grained action correction", for a held tool that pushes
//! several small objects into a region, `SkillContent::gathered`): after the stroke, every
//! gathered object should lie in the region O_m, in the footprint of its bounding box (the box's
//! x–y extent; the objects' height above it is ignored, as for a mark on the table). An object
//! left short of the region is the failure: the stroke's lane (the horizontal line of the TCP
//! from the stroke's first manipulation pose towards its last) missed it. The failure's
//! expected pose is that object as observed, its observed pose the point of the lane beside it,
//! so the correction's observed error (expected − observed, paper: error → offset) is the
//! lateral shift that brings the object under the tool: the tool acts across its width, so the
//! lane point lies [`REACH_OF_HALF_WIDTH`] of the tool's half width (its bounding box across the
//! lane) from the object, not on it. An object already within that reach of the lane gets no
//! shift (the stroke is run again as it is).
//!
//! Of the objects short of the region (outside the footprint and, along the stroke, before the
//! region's centre) the one furthest back is corrected first: a stroke through it also pushes
//! those ahead of it on its lane. Objects past the region's centre (pushed over it) or not
//! perceived are not corrected.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::adapter::RobotStep;
use crate::robot::Observation;
use fmimic_shared::model::ObjectProperties;

pub use crate::adapter::gathering::{REACH_OF_HALF_WIDTH, half_width_across, in_footprint};

/// What the check found.
#[derive(Debug, Clone, PartialEq)]
pub struct GatherCheck {
    /// Gathered objects perceived inside the region's footprint.
    pub inside: Vec<String>,
    /// Gathered objects perceived short of it.
    pub short: Vec<String>,
    /// The object to correct towards: its observed pose and the lane point beside it.
    pub target: Option<GatherTarget>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct GatherTarget {
    pub object: String,
    pub world_from_object: Isometry3<f64>,
    pub world_from_lane_point: Isometry3<f64>,
}

/// The stroke's horizontal start and unit direction from the TCP poses of its `manipulation`
/// steps (first to last); `None` when it has fewer than two or does not move horizontally.
pub fn stroke_lane(steps: &[RobotStep]) -> Option<(Point3<f64>, Vector3<f64>)> {
    let poses: Vec<Point3<f64>> = steps
        .iter()
        .filter_map(|s| match s {
            RobotStep::MoveTo {
                world_from_gripper,
                label,
            } if label == "manipulation" => {
                Some(Point3::from(world_from_gripper.translation.vector))
            }
            _ => None,
        })
        .collect();
    let (first, last) = (poses.first()?, poses.last()?);
    let mut d = last - first;
    d.z = 0.0;
    let length = d.norm();
    (length > 1e-3).then(|| (*first, d / length))
}

/// The check of `gathered` against `region` (perceived at `world_from_region`) after a stroke
/// along `lane` (start, unit horizontal direction) of a tool `tool_half_width_m` wide across it.
pub fn gather_check(
    observation: &Observation,
    gathered: &[String],
    region: &ObjectProperties,
    world_from_region: &Isometry3<f64>,
    lane: (Point3<f64>, Vector3<f64>),
    tool_half_width_m: f64,
) -> GatherCheck {
    let reach = REACH_OF_HALF_WIDTH * tool_half_width_m.max(0.0);
    let (start, d) = lane;
    let centre = Point3::from(
        (world_from_region * region.object_from_bbox)
            .translation
            .vector,
    );
    let lateral = Vector3::z().cross(&d);
    let mut inside = Vec::new();
    let mut short = Vec::new();
    let mut furthest: Option<(f64, GatherTarget)> = None;
    for name in gathered {
        let Some(o) = observation.objects.iter().find(|o| &o.name == name) else {
            continue;
        };
        let p = Point3::from(o.world_from_object.translation.vector);
        if !p.coords.iter().all(|x| x.is_finite()) {
            continue;
        }
        if in_footprint(&p, region, world_from_region) {
            inside.push(name.clone());
            continue;
        }
        let along = (p - centre).dot(&d);
        if along >= 0.0 {
            continue;
        }
        short.push(name.clone());
        let beside = (p - start).dot(&lateral);
        let shift = beside.signum() * (beside.abs() - reach).max(0.0);
        let lane_point = p - lateral * shift;
        let target = GatherTarget {
            object: name.clone(),
            world_from_object: o.world_from_object,
            world_from_lane_point: Isometry3::from_parts(
                lane_point.coords.into(),
                o.world_from_object.rotation,
            ),
        };
        if furthest.as_ref().is_none_or(|(a, _)| along < *a) {
            furthest = Some((along, target));
        }
    }
    GatherCheck {
        inside,
        short,
        target: furthest.map(|(_, t)| t),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{GripperState, ObservedObject};

    fn region() -> ObjectProperties {
        // A 8 × 16 cm mark whose box centre is 7 cm along the region's x from its origin.
        ObjectProperties {
            name: "area".into(),
            category: "area".into(),
            bbox_size_m: [0.08, 0.16, 0.001],
            object_from_bbox: Isometry3::translation(0.07, 0.0, 0.0005),
            mesh: None,
            perceived_symmetry: None,
        }
    }

    fn observation(objects: &[(&str, [f64; 3])]) -> Observation {
        Observation {
            time_s: 0.0,
            objects: objects
                .iter()
                .map(|(n, p)| ObservedObject {
                    name: (*n).into(),
                    world_from_object: Isometry3::translation(p[0], p[1], p[2]),
                })
                .collect(),
            gripper: GripperState {
                world_from_gripper: Isometry3::identity(),
                width_m: 0.0,
                finger_force_n: [0.0; 2],
                wrist_force_n: [0.0; 3],
                wrist_torque_nm: [0.0; 3],
                in_contact: false,
            },
        }
    }

    fn step(x: f64, y: f64, label: &str) -> RobotStep {
        RobotStep::MoveTo {
            world_from_gripper: Isometry3::translation(x, y, 0.06),
            label: label.into(),
        }
    }

    #[test]
    fn the_lane_runs_from_the_first_to_the_last_manipulation_pose() {
        let steps = [
            step(0.0, 0.5, "transit"),
            step(-0.1, 0.02, "manipulation"),
            step(0.0, 0.02, "manipulation"),
            step(0.1, 0.02, "manipulation"),
            step(0.3, 0.3, "lift"),
        ];
        let (start, d) = stroke_lane(&steps).unwrap();
        assert!((start - Point3::new(-0.1, 0.02, 0.06)).norm() < 1e-12);
        assert!((d - Vector3::x()).norm() < 1e-12);
        // One manipulation pose, or none moving sideways: no lane.
        assert!(stroke_lane(&steps[..2]).is_none());
        assert!(
            stroke_lane(&[
                step(0.0, 0.0, "manipulation"),
                step(0.0, 0.0, "manipulation")
            ])
            .is_none()
        );
    }

    #[test]
    fn the_object_furthest_back_is_corrected_towards_by_its_lateral_miss() {
        // Region at the world origin: its box spans x ∈ [0.03, 0.11], y ∈ [-0.08, 0.08].
        let lane = (Point3::new(-0.1, 0.02, 0.06), Vector3::x());
        let obs = observation(&[
            ("a", [0.05, 0.0, 0.008]),    // inside
            ("b", [-0.04, -0.03, 0.008]), // short, 5 cm beside the lane
            ("c", [-0.06, 0.01, 0.008]),  // short and furthest back, 1 cm beside
            ("d", [0.2, 0.0, 0.008]),     // pushed over the region: not corrected
        ]);
        let names: Vec<String> = ["a", "b", "c", "d", "e"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let check = gather_check(&obs, &names, &region(), &Isometry3::identity(), lane, 0.0);
        assert_eq!(check.inside, vec!["a".to_string()]);
        assert_eq!(check.short, vec!["b".to_string(), "c".to_string()]);
        let t = check.target.unwrap();
        assert_eq!(t.object, "c");
        // expected − observed: the lane moves 1 cm to -y, onto the object.
        let error =
            t.world_from_object.translation.vector - t.world_from_lane_point.translation.vector;
        assert!(
            (error - Vector3::new(0.0, -0.01, 0.0)).norm() < 1e-12,
            "{error}"
        );
        // A tool 2 × 3.5 cm wide reaches 2.45 cm beside its lane: b (5 cm off, the only one
        // short) needs a 2.55 cm shift, c (1 cm off) none.
        let only_b = observation(&[("b", [-0.04, -0.03, 0.008])]);
        let t = gather_check(
            &only_b,
            &names,
            &region(),
            &Isometry3::identity(),
            lane,
            0.035,
        )
        .target
        .unwrap();
        let error =
            t.world_from_object.translation.vector - t.world_from_lane_point.translation.vector;
        assert!(
            (error - Vector3::new(0.0, -0.0255, 0.0)).norm() < 1e-12,
            "{error}"
        );
        let t = gather_check(&obs, &names, &region(), &Isometry3::identity(), lane, 0.035)
            .target
            .unwrap();
        assert_eq!(t.object, "c");
        assert_eq!(t.world_from_object, t.world_from_lane_point);
        // All inside: nothing to correct.
        let done = observation(&[("a", [0.05, 0.0, 0.008]), ("b", [0.1, 0.07, 0.008])]);
        let check = gather_check(&done, &names, &region(), &Isometry3::identity(), lane, 0.0);
        assert_eq!(check.inside.len(), 2);
        assert!(check.short.is_empty() && check.target.is_none());
    }

    #[test]
    fn the_tools_half_width_is_its_box_across_the_lane() {
        let brush = ObjectProperties {
            name: "brush".into(),
            category: "brush".into(),
            bbox_size_m: [0.07, 0.024, 0.09],
            object_from_bbox: Isometry3::translation(0.0, 0.0, 0.045),
            mesh: None,
            perceived_symmetry: None,
        };
        let y = Vector3::y();
        let w = half_width_across(&brush, &Isometry3::identity(), &y);
        assert!((w - 0.012).abs() < 1e-12, "{w}");
        let turned = Isometry3::rotation(Vector3::z() * std::f64::consts::FRAC_PI_2);
        let w = half_width_across(&brush, &turned, &y);
        assert!((w - 0.035).abs() < 1e-12, "{w}");
    }

    #[test]
    fn the_footprint_turns_with_the_region() {
        let turned = Isometry3::rotation(Vector3::z() * std::f64::consts::FRAC_PI_2);
        // The box centre is now at (0, 0.07); its 8 cm depth runs along y.
        assert!(in_footprint(
            &Point3::new(0.0, 0.07, 0.01),
            &region(),
            &turned
        ));
        assert!(in_footprint(
            &Point3::new(0.075, 0.1, 0.01),
            &region(),
            &turned
        ));
        assert!(!in_footprint(
            &Point3::new(0.0, 0.0, 0.01),
            &region(),
            &turned
        ));
        assert!(!in_footprint(
            &Point3::new(0.07, 0.0, 0.01),
            &region(),
            &turned
        ));
    }
}
