//! Equivalent poses of symmetric objects. A box-, cylinder- or peg-shaped object looks the
//! same turned half about an axis of its bounding box (through the box's centre), so a pose
//! estimate may land on either: the learner may have stored a skill in the turned frame while
//! the robot perceives the other (a button learned upside down approaches it from under the
//! table). The executor keeps the perceived pose first and, only when no candidate on it is
//! feasible, also tries the object's half-turned poses (paper "Skill Adapter": the candidate
//! with the highest feasibility fraction is executed); the one chosen holds for the rest of
//! the run so that later subtasks and the monitor see the object in the same frame.
//!
//! An object symmetric about an axis has no observable rotation about it: a skill keeps its
//! keypoint frames in the object's canonical frame, whose turn about the axis is a convention
//! (`canonical_pose`). A lid's move off its saucepan, learned in that frame, goes the same way
//! in the world whatever the scene, onto the pan's handle where it stands there. Every turn
//! about the axis is as valid a frame for the skill, so those turns are variants too
//! (`symmetry_turn_variants`), tried with the half-turns.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

use fmimic_shared::model::{ObjectProperties, SkillContent, Symmetry, z_turns};

use crate::adapter::{SceneObject, scene_symmetry};
use crate::robot::Observation;

/// object_from_variant for each half-turn about the bounding box's x, y and z axes through its
/// centre: `object_from_bbox · R_axis(π) · bbox_from_object`.
pub fn half_turns(properties: &ObjectProperties) -> [Isometry3<f64>; 3] {
    let b = properties.object_from_bbox;
    [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()].map(|axis| {
        let turn = Isometry3::from_parts(
            nalgebra::Translation3::identity(),
            UnitQuaternion::from_axis_angle(&axis, std::f64::consts::PI),
        );
        b * turn * b.inverse()
    })
}

/// The perceived poses re-expressed in the chosen variant frames:
/// `world_from_variant = world_from_object · object_from_variant`.
pub fn apply_to_observation(
    observation: &mut Observation,
    object_from_variant: &BTreeMap<String, Isometry3<f64>>,
) {
    for o in &mut observation.objects {
        if let Some(v) = object_from_variant.get(&o.name) {
            o.world_from_object *= v;
        }
    }
}

/// A scene with some objects turned into a variant frame.
#[derive(Debug, Clone)]
pub struct SceneVariant {
    /// object_from_variant of the objects turned here.
    pub object_from_variant: BTreeMap<String, Isometry3<f64>>,
    /// Turns about the symmetry axis of the objects turned so (`SceneObject::symmetry_turn_rad`).
    pub symmetry_turns: BTreeMap<String, f64>,
    pub scene: Vec<SceneObject>,
}

/// For each of `objects` (those the skills found symmetric about their z axis or every axis,
/// with the turns a finite symmetry about z allows, [`symmetric_about_axis`]), the scene with
/// that object's canonical frame turned about its axis: by k·2π/`turns`, k = 1 … turns − 1, or
/// by each turn of its finite symmetry (a cup of wall panels: its quarter turns); at most `max`
/// variants.
pub fn symmetry_turn_variants(
    scene: &[SceneObject],
    objects: &[(String, Option<Vec<f64>>)],
    turns: usize,
    max: usize,
) -> Vec<SceneVariant> {
    let mut out = Vec::new();
    for (name, finite) in objects {
        if !scene.iter().any(|o| &o.name == name) {
            continue;
        }
        let angles: Vec<f64> = match finite {
            Some(a) => a.clone(),
            None => (1..turns)
                .map(|k| std::f64::consts::TAU * k as f64 / turns as f64)
                .collect(),
        };
        for turn in angles {
            if out.len() >= max {
                return out;
            }
            let scene = scene
                .iter()
                .map(|o| {
                    let mut o = o.clone();
                    if &o.name == name {
                        o.symmetry_turn_rad = turn;
                    }
                    o
                })
                .collect();
            out.push(SceneVariant {
                object_from_variant: BTreeMap::new(),
                symmetry_turns: BTreeMap::from([(name.clone(), turn)]),
                scene,
            });
        }
    }
    out
}

/// Of `objects`, those one of `skills` found rotationally symmetric about their z axis or about
/// every axis (`None`: every turn about the axis), or under a finite set of turns about z alone
/// (those turns, radians in (0, 2π)): the objects whose turns about the axis are variants
/// (`symmetry_turn_variants`). A symmetry counts as far as the model the robot perceives the
/// object with on `scene` keeps it too (`adapter::scene_symmetry`).
pub fn symmetric_about_axis<'o, 's>(
    objects: impl IntoIterator<Item = &'o String>,
    skills: impl IntoIterator<Item = &'s SkillContent> + Clone,
    scene: &[SceneObject],
) -> Vec<(String, Option<Vec<f64>>)> {
    objects
        .into_iter()
        .filter_map(|o| {
            let object = scene.iter().find(|s| &s.name == o)?;
            skills
                .clone()
                .into_iter()
                .find_map(|s| match scene_symmetry(s, object)? {
                    Symmetry::AboutZ | Symmetry::Spherical => Some(None),
                    finite => z_turns(&finite).map(Some),
                })
                .map(|turns| (o.clone(), turns))
        })
        .collect()
}

/// Every combination of {as perceived, three half-turns} over `objects` (those of the scene
/// with properties, not already fixed), the unturned scene excluded; at most `max` variants.
pub fn scene_variants(scene: &[SceneObject], objects: &[String], max: usize) -> Vec<SceneVariant> {
    let turnable: Vec<(&str, [Isometry3<f64>; 3])> = objects
        .iter()
        .filter_map(|name| {
            scene
                .iter()
                .find(|o| &o.name == name)
                .and_then(|o| o.properties.as_ref())
                .map(|p| (name.as_str(), half_turns(p)))
        })
        .collect();
    let mut out = Vec::new();
    let combinations = 4usize.saturating_pow(turnable.len() as u32);
    for code in 1..combinations {
        if out.len() >= max {
            break;
        }
        let mut object_from_variant = BTreeMap::new();
        let mut c = code;
        for (name, turns) in &turnable {
            let k = c % 4;
            c /= 4;
            if k > 0 {
                object_from_variant.insert((*name).to_owned(), turns[k - 1]);
            }
        }
        let scene = scene
            .iter()
            .map(|o| {
                let mut o = o.clone();
                if let Some(v) = object_from_variant.get(&o.name) {
                    o.world_from_object *= v;
                }
                o
            })
            .collect();
        out.push(SceneVariant {
            object_from_variant,
            symmetry_turns: BTreeMap::new(),
            scene,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn props(size: [f64; 3], bbox_z: f64) -> ObjectProperties {
        ObjectProperties {
            name: "button".into(),
            category: "button".into(),
            bbox_size_m: size,
            object_from_bbox: Isometry3::translation(0.0, 0.0, bbox_z),
            mesh: None,
            perceived_symmetry: None,
        }
    }

    #[test]
    fn a_half_turn_maps_the_box_onto_itself_and_flips_two_axes() {
        // A 4 × 4 × 2 cm cap whose origin is its bottom face's centre (box centre 1 cm up).
        let p = props([0.04, 0.04, 0.02], 0.01);
        let [about_x, about_y, about_z] = half_turns(&p);
        // The turned frame's origin is the top face's centre, its z points down.
        assert!((about_x.translation.vector - Vector3::new(0.0, 0.0, 0.02)).norm() < 1e-12);
        assert!((about_x.rotation * Vector3::z() + Vector3::z()).norm() < 1e-12);
        assert!((about_y.rotation * Vector3::z() + Vector3::z()).norm() < 1e-12);
        assert!((about_z.rotation * Vector3::z() - Vector3::z()).norm() < 1e-12);
        // The box centre stays put under every turn.
        let centre = p.object_from_bbox.translation.vector;
        for t in [about_x, about_y, about_z] {
            assert!((t.transform_point(&centre.into()).coords - centre).norm() < 1e-12);
            // Applying it twice is the identity.
            let twice = t * t;
            assert!(twice.translation.vector.norm() < 1e-12 && twice.rotation.angle() < 1e-9);
        }
    }

    #[test]
    fn a_button_grasp_learned_upside_down_is_refused_and_its_half_turn_is_feasible() {
        use super::super::collision_shapes::scene_shapes;
        use super::super::feasibility::{FeasibilityParams, feasibility};
        use crate::adapter::RobotStep;
        use std::collections::BTreeSet;
        // The press_button cap (origin at its bottom, 3 cm above the table) as perceived; the
        // grasp learned in its half-turned frame: 2.9 cm "below" the origin, TCP z along the
        // object's z (up here), approached from 7.8 cm back along the TCP's z.
        let p = props([0.04, 0.04, 0.02], 0.01);
        let world_from_button = Isometry3::translation(0.1, 0.0, 0.03);
        let button_from_gripper = Isometry3::translation(0.0, 0.0, -0.029);
        let steps = |world_from_object: Isometry3<f64>| {
            let grasp = world_from_object * button_from_gripper;
            vec![
                RobotStep::MoveTo {
                    world_from_gripper: grasp * Isometry3::translation(0.0, 0.0, -0.078),
                    label: "approach".into(),
                },
                RobotStep::MoveTo {
                    world_from_gripper: grasp,
                    label: "grasp".into(),
                },
            ]
        };
        let start = Isometry3::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, 0.32),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        );
        let shapes = scene_shapes(&[], Some(0.0));
        let params = FeasibilityParams::default();
        let none = BTreeSet::new();
        let as_perceived = feasibility(&start, &steps(world_from_button), &shapes, &none, &params);
        // It truly goes through the table: refused.
        assert!(as_perceived.collisions > 0, "{as_perceived:?}");
        assert!(as_perceived.hard_violation(), "{as_perceived:?}");
        // Turned half about the cap's x axis, the same grasp comes from above and is free.
        let turned = world_from_button * half_turns(&p)[0];
        let f = feasibility(&start, &steps(turned), &shapes, &none, &params);
        assert_eq!(f.fraction, 1.0, "{f:?}");
        let tcp = turned * button_from_gripper;
        assert!((tcp.translation.z - 0.079).abs() < 1e-9, "{tcp}");
        assert!(
            (tcp.rotation * Vector3::z() + Vector3::z()).norm() < 1e-9,
            "points down"
        );
    }

    #[test]
    fn variants_cover_every_combination_except_the_perceived_scene() {
        let object = |name: &str, with: bool| SceneObject {
            name: name.into(),
            world_from_object: Isometry3::translation(0.1, 0.0, 0.0),
            properties: with.then(|| props([0.04, 0.04, 0.02], 0.01)),
            symmetry_turn_rad: 0.0,
        };
        let scene = vec![object("a", true), object("b", true), object("c", false)];
        let names = ["a".to_owned(), "b".to_owned(), "c".to_owned()];
        let v = scene_variants(&scene, &names, 100);
        // c has no properties: 4 × 4 − 1 combinations of a and b.
        assert_eq!(v.len(), 15);
        assert!(v.iter().all(|s| !s.object_from_variant.is_empty()));
        assert!(v.iter().all(|s| !s.object_from_variant.contains_key("c")));
        assert_eq!(scene_variants(&scene, &names, 4).len(), 4);
        // The turned object's pose is world_from_object · object_from_variant.
        let first = &v[0];
        let turn = first.object_from_variant["a"];
        let a = first.scene.iter().find(|o| o.name == "a").unwrap();
        let expected = Isometry3::translation(0.1, 0.0, 0.0) * turn;
        assert!(
            (a.world_from_object.translation.vector - expected.translation.vector).norm() < 1e-12
        );
    }

    #[test]
    fn symmetry_turns_are_every_kth_turn_of_each_named_object_alone() {
        let object = |name: &str| SceneObject {
            name: name.into(),
            world_from_object: Isometry3::translation(0.1, 0.0, 0.0),
            properties: Some(props([0.18, 0.18, 0.036], 0.015)),
            symmetry_turn_rad: 0.0,
        };
        let scene = vec![object("lid"), object("saucepan")];
        // An object not in the scene gives none.
        let names = ["ghost".to_owned(), "lid".to_owned()];
        let names: Vec<(String, Option<Vec<f64>>)> = names.into_iter().map(|n| (n, None)).collect();
        let v = symmetry_turn_variants(&scene, &names, 4, 100);
        assert_eq!(v.len(), 3);
        for (k, variant) in v.iter().enumerate() {
            let turn = std::f64::consts::FRAC_PI_2 * (k + 1) as f64;
            assert!((variant.symmetry_turns["lid"] - turn).abs() < 1e-12);
            assert_eq!(variant.symmetry_turns.len(), 1);
            assert!(variant.object_from_variant.is_empty());
            let lid = variant.scene.iter().find(|o| o.name == "lid").unwrap();
            let pan = variant.scene.iter().find(|o| o.name == "saucepan").unwrap();
            assert!((lid.symmetry_turn_rad - turn).abs() < 1e-12);
            assert_eq!(pan.symmetry_turn_rad, 0.0);
            // The pose stays as perceived: the adapter turns the canonical frame.
            assert_eq!(lid.world_from_object, scene[0].world_from_object);
        }
        assert_eq!(symmetry_turn_variants(&scene, &names, 4, 2).len(), 2);
        assert!(symmetry_turn_variants(&scene, &names, 1, 100).is_empty());
    }
}
