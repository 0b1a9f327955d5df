//! Feasibility of trajectory candidates (paper "Skill Adapter", last paragraph: end-effector
//! trajectory candidates are evaluated with a motion planner and the one with the highest
//! feasibility fraction is executed). The path from the gripper's present pose through every
//! commanded pose is sampled densely; a sample is feasible when the TCP is inside the
//! workspace, its step is within the speed/time limits, and the gripper's boxes hit none of
//! the scene's boxes — except the objects the skill is meant to touch (the grasped or held
//! object, the manipulation's target).
//!
//! An object the candidate carries is checked where it is put down: at each opening of the
//! fingers that lets it go, its box (shrunk by `PLACE_MARGIN_M` a side, so that boxes touching
//! at a face do not count) must hit no other object's box — except the skill's own objects and
//! those it already overlapped when it was taken (its structure: the cabinet a drawer slides in,
//! the beads inside a cup). A lid put down on the saucepan's handle is refused there.

use std::collections::BTreeSet;

use nalgebra::Isometry3;

use super::collision_shapes::{
    GripperGeometry, SceneShape, TABLE, box_collisions, gripper_collisions,
};
use crate::adapter::RobotStep;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeasibilityParams {
    /// The reachable box of the TCP in the world frame (m): the sim bridge's workspace.
    pub workspace_min_m: [f64; 3],
    pub workspace_max_m: [f64; 3],
    /// Speeds the steps are sent with, and the longest a single motion may take.
    pub linear_speed_m_s: f64,
    pub angular_speed_rad_s: f64,
    pub max_motion_s: f64,
    /// Path sampling density.
    pub path_step_m: f64,
    pub path_step_rad: f64,
    /// The table top, a collision slab below it (None: no table).
    pub table_z_m: Option<f64>,
    pub gripper: GripperGeometry,
    /// Finger opening before the first gripper command of a candidate (m).
    pub initial_width_m: f64,
}

impl Default for FeasibilityParams {
    fn default() -> Self {
        Self {
            workspace_min_m: [-0.45, -0.6, 0.0],
            workspace_max_m: [0.45, 0.6, 0.6],
            linear_speed_m_s: 0.25,
            angular_speed_rad_s: 1.5,
            max_motion_s: 30.0,
            path_step_m: 0.01,
            path_step_rad: 0.1,
            table_z_m: Some(0.0),
            gripper: GripperGeometry::default(),
            initial_width_m: 0.08,
        }
    }
}

/// How feasible one candidate is.
#[derive(Debug, Clone, PartialEq)]
pub struct Feasibility {
    /// Feasible samples / samples.
    pub fraction: f64,
    pub samples: usize,
    pub collisions: usize,
    pub out_of_workspace: usize,
    /// Steps whose motion would exceed `max_motion_s`, or with non-finite poses.
    pub over_limit: usize,
    /// What the first infeasible sample ran into.
    pub first_problem: Option<String>,
}

impl Feasibility {
    /// Whether the robot would refuse or be unable to run it (not merely collide).
    pub fn hard_violation(&self) -> bool {
        self.out_of_workspace > 0 || self.over_limit > 0
    }

    /// Whether every sample is feasible: the executor tries other frames of symmetric objects
    /// only when no candidate is (`pose_variants.rs`).
    pub fn fully_feasible(&self) -> bool {
        self.fraction >= 1.0 && !self.hard_violation()
    }
}

/// Boxes touching at a face, or a box's looseness around its object, are no collision of a
/// carried object: its box is shrunk by this a side (m).
pub const PLACE_MARGIN_M: f64 = 0.005;

/// Finger commands closer than this to the present opening neither grasp nor release (m).
const WIDTH_EPS_M: f64 = 0.001;

/// An object a candidate carries.
#[derive(Debug, Clone, PartialEq)]
pub struct Carried {
    /// Its box in the world where it is taken (as perceived before the grasp).
    pub shape: SceneShape,
    /// Where the gripper holds the box when the candidate starts with it held; `None`: taken
    /// at the candidate's first closing of the fingers, from the pose the gripper stands at.
    pub gripper_from_box: Option<Isometry3<f64>>,
}

/// Feasibility of `steps` started from `start` (the gripper's present pose), with `excluded`
/// object names not counted as collisions.
pub fn feasibility(
    start: &Isometry3<f64>,
    steps: &[RobotStep],
    shapes: &[SceneShape],
    excluded: &BTreeSet<String>,
    params: &FeasibilityParams,
) -> Feasibility {
    feasibility_carrying(start, steps, shapes, excluded, None, params)
}

fn shrunk(h: &[f64; 3]) -> [f64; 3] {
    h.map(|x| (x - PLACE_MARGIN_M).max(0.1 * x))
}

/// [`feasibility`], with `carried` checked where it is put down (module docs).
pub fn feasibility_carrying(
    start: &Isometry3<f64>,
    steps: &[RobotStep],
    shapes: &[SceneShape],
    excluded: &BTreeSet<String>,
    carried: Option<&Carried>,
    params: &FeasibilityParams,
) -> Feasibility {
    feasibility_approaching(start, steps, shapes, excluded, None, carried, params)
}

/// [`feasibility_carrying`] of a grasp's steps: until the fingers first close, the gripper
/// reaches for `approached` alone, so only that object is no obstacle — the objects the
/// following skills act on (the cup a pour is for) are, and a grasp whose approach runs
/// through one of them is a collision. After the fingers close, `excluded` as before.
pub fn feasibility_approaching(
    start: &Isometry3<f64>,
    steps: &[RobotStep],
    shapes: &[SceneShape],
    excluded: &BTreeSet<String>,
    approached: Option<&str>,
    carried: Option<&Carried>,
    params: &FeasibilityParams,
) -> Feasibility {
    let obstacles: Vec<&SceneShape> = shapes
        .iter()
        .filter(|s| !excluded.contains(&s.name))
        .collect();
    let approach_obstacles: Option<Vec<&SceneShape>> =
        approached.map(|name| shapes.iter().filter(|s| s.name != name).collect());
    let mut closed = false;
    let mut f = Feasibility {
        fraction: 1.0,
        samples: 0,
        collisions: 0,
        out_of_workspace: 0,
        over_limit: 0,
        first_problem: None,
    };
    let mut bad = 0usize;
    let note = |f: &mut Feasibility, what: String| {
        if f.first_problem.is_none() {
            f.first_problem = Some(what);
        }
    };
    let mut width = params.initial_width_m;
    let mut from = *start;
    // The carried object's obstacles (not the skill's objects, not the table, not its own
    // structure), and where the gripper holds its box while it is carried.
    let carried_obstacles = |world_from_box: &Isometry3<f64>, c: &Carried| -> Vec<&SceneShape> {
        let structure = box_collisions(
            world_from_box,
            &shrunk(&c.shape.half_extents_m),
            obstacles.iter().copied(),
        );
        obstacles
            .iter()
            .copied()
            .filter(|s| s.name != c.shape.name && s.name != TABLE)
            .filter(|s| !structure.contains(&s.name.as_str()))
            .collect()
    };
    let mut carrying: Option<(Isometry3<f64>, Vec<&SceneShape>)> = carried.and_then(|c| {
        c.gripper_from_box
            .map(|g| (g, carried_obstacles(&(start * g), c)))
    });
    for step in steps {
        let (to, label) = match step {
            RobotStep::SetGripper { width_m, .. } => {
                closed |= *width_m < width - WIDTH_EPS_M;
                if let Some(c) = carried {
                    if *width_m < width - WIDTH_EPS_M && carrying.is_none() {
                        // Taken here: the box stays where the gripper found it.
                        carrying = Some((
                            from.inverse() * c.shape.world_from_box,
                            carried_obstacles(&c.shape.world_from_box, c),
                        ));
                    } else if *width_m > width + WIDTH_EPS_M
                        && let Some((gripper_from_box, around)) = carrying.take()
                    {
                        // Let go here: it must not be put down on another object.
                        f.samples += 1;
                        let hits = box_collisions(
                            &(from * gripper_from_box),
                            &shrunk(&c.shape.half_extents_m),
                            around,
                        );
                        if !hits.is_empty() {
                            f.collisions += 1;
                            bad += 1;
                            note(
                                &mut f,
                                format!(
                                    "release: the carried {} would be put down on {}",
                                    c.shape.name,
                                    hits.join(", ")
                                ),
                            );
                        }
                    }
                }
                width = *width_m;
                continue;
            }
            RobotStep::MoveTo {
                world_from_gripper,
                label,
            } => (*world_from_gripper, label.as_str()),
        };
        if !fmimic_shared::model::pose::pose_is_finite(&to) {
            f.over_limit += 1;
            f.samples += 1;
            bad += 1;
            note(&mut f, format!("{label}: pose is not finite"));
            continue;
        }
        let distance = (to.translation.vector - from.translation.vector).norm();
        let angle = to.rotation.angle_to(&from.rotation);
        let duration = (distance / params.linear_speed_m_s).max(angle / params.angular_speed_rad_s);
        if duration > params.max_motion_s {
            f.over_limit += 1;
            note(
                &mut f,
                format!("{label}: a {distance:.2} m motion takes {duration:.1} s"),
            );
        }
        let n = ((distance / params.path_step_m).max(angle / params.path_step_rad)).ceil() as usize;
        let n = n.clamp(1, 10_000);
        for k in 1..=n {
            let s = k as f64 / n as f64;
            let p = from.lerp_slerp(&to, s);
            f.samples += 1;
            let t = p.translation.vector;
            let inside = (0..3)
                .all(|i| t[i] >= params.workspace_min_m[i] && t[i] <= params.workspace_max_m[i]);
            let mut ok = true;
            if !inside {
                f.out_of_workspace += 1;
                ok = false;
                note(
                    &mut f,
                    format!(
                        "{label}: TCP at [{:.3}, {:.3}, {:.3}] is outside the workspace",
                        t.x, t.y, t.z
                    ),
                );
            }
            let around = match &approach_obstacles {
                Some(o) if !closed => o,
                _ => &obstacles,
            };
            let hits = gripper_collisions(&params.gripper, &p, width, around.iter().copied());
            if !hits.is_empty() {
                f.collisions += 1;
                ok = false;
                note(
                    &mut f,
                    format!("{label}: the gripper hits {}", hits.join(", ")),
                );
            }
            if !ok {
                bad += 1;
            }
        }
        from = to;
    }
    if f.samples > 0 {
        f.fraction = 1.0 - bad as f64 / f.samples as f64;
    }
    f
}

/// Candidate indices, most feasible first: those without hard violations before those with,
/// then by feasibility fraction, then in candidate order (the first is the region's centre).
pub fn rank(feasibilities: &[Feasibility]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..feasibilities.len()).collect();
    order.sort_by(|&a, &b| {
        let (fa, fb) = (&feasibilities[a], &feasibilities[b]);
        fa.hard_violation()
            .cmp(&fb.hard_violation())
            .then(fb.fraction.total_cmp(&fa.fraction))
            .then(a.cmp(&b))
    });
    order
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn down(x: f64, y: f64, z: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        )
    }

    fn move_to(p: Isometry3<f64>) -> RobotStep {
        RobotStep::MoveTo {
            world_from_gripper: p,
            label: "test".into(),
        }
    }

    #[test]
    fn a_candidate_through_an_obstacle_ranks_below_a_free_one() {
        // A 10 cm box between the start and the goal at table height; one candidate goes
        // straight through it, the other over it.
        let obstacle = SceneShape {
            name: "box".into(),
            world_from_box: Isometry3::translation(0.2, 0.0, 0.05),
            half_extents_m: [0.05, 0.05, 0.05],
        };
        let start = down(0.0, 0.0, 0.08);
        let through = vec![move_to(down(0.4, 0.0, 0.08))];
        let over = vec![
            move_to(down(0.0, 0.0, 0.25)),
            move_to(down(0.4, 0.0, 0.25)),
            move_to(down(0.4, 0.0, 0.08)),
        ];
        let params = FeasibilityParams::default();
        let none = BTreeSet::new();
        let f_through = feasibility(
            &start,
            &through,
            std::slice::from_ref(&obstacle),
            &none,
            &params,
        );
        let f_over = feasibility(
            &start,
            &over,
            std::slice::from_ref(&obstacle),
            &none,
            &params,
        );
        assert!(
            f_through.collisions > 0 && f_through.fraction < 1.0,
            "{f_through:?}"
        );
        assert_eq!(f_over.fraction, 1.0, "{f_over:?}");
        assert_eq!(rank(&[f_through.clone(), f_over.clone()]), [1, 0]);
        // The obstacle is the object the skill means to touch: then both are free.
        let excluded = BTreeSet::from(["box".to_owned()]);
        let f = feasibility(&start, &through, &[obstacle], &excluded, &params);
        assert_eq!(f.fraction, 1.0);
    }

    #[test]
    fn a_grasps_approach_through_another_skill_object_collides_until_the_fingers_close() {
        // The target cup (a skill after the grasp acts on it) stands between the start and the
        // source cup the gripper reaches for; after the fingers close, the path runs through
        // it again (the pour itself), which is the skills' business.
        let target = SceneShape {
            name: "target_cup".into(),
            world_from_box: Isometry3::translation(0.2, 0.0, 0.05),
            half_extents_m: [0.05, 0.05, 0.05],
        };
        let source = SceneShape {
            name: "source_cup".into(),
            world_from_box: Isometry3::translation(0.4, 0.0, 0.04),
            half_extents_m: [0.03, 0.03, 0.04],
        };
        let shapes = [target, source];
        let start = down(0.0, 0.0, 0.08);
        let approach_through = vec![
            move_to(down(0.4, 0.0, 0.08)),
            RobotStep::SetGripper {
                width_m: 0.0,
                max_force_n: 20.0,
            },
        ];
        let approach_over = vec![
            move_to(down(0.0, 0.0, 0.25)),
            move_to(down(0.4, 0.0, 0.25)),
            move_to(down(0.4, 0.0, 0.08)),
            RobotStep::SetGripper {
                width_m: 0.0,
                max_force_n: 20.0,
            },
            move_to(down(0.2, 0.0, 0.08)),
        ];
        let params = FeasibilityParams::default();
        let excluded = BTreeSet::from(["target_cup".to_owned(), "source_cup".to_owned()]);
        let approaching = |steps: &[RobotStep], approached| {
            feasibility_approaching(&start, steps, &shapes, &excluded, approached, None, &params)
        };
        let f = approaching(&approach_through, Some("source_cup"));
        assert!(f.collisions > 0, "{f:?}");
        assert!(
            f.first_problem
                .as_deref()
                .unwrap_or("")
                .contains("target_cup"),
            "{f:?}"
        );
        // As before without the approached object: every skill object is exempt.
        assert_eq!(approaching(&approach_through, None).fraction, 1.0);
        // Over the target, then through it once the fingers have closed: free.
        assert_eq!(
            approaching(&approach_over, Some("source_cup")).fraction,
            1.0
        );
    }

    #[test]
    fn leaving_the_workspace_is_a_hard_violation() {
        let params = FeasibilityParams::default();
        let start = down(0.0, 0.0, 0.3);
        let f = feasibility(
            &start,
            &[move_to(down(0.0, 0.0, 0.8))],
            &[],
            &BTreeSet::new(),
            &params,
        );
        assert!(f.out_of_workspace > 0 && f.hard_violation(), "{f:?}");
        let free = feasibility(
            &start,
            &[move_to(down(0.1, 0.0, 0.3))],
            &[],
            &BTreeSet::new(),
            &params,
        );
        assert_eq!(rank(&[f, free]), [1, 0]);
    }

    /// A lid held 3 cm below the TCP, over a saucepan whose box reaches out along +x to the
    /// end of its handle (x ≤ 0.205, z ≤ 0.07).
    fn lid_over_saucepan() -> (Isometry3<f64>, SceneShape, Carried) {
        let start = down(0.0, 0.0, 0.12);
        let saucepan = SceneShape {
            name: "saucepan".into(),
            world_from_box: Isometry3::translation(0.06, 0.0, 0.035),
            half_extents_m: [0.145, 0.085, 0.035],
        };
        let lid = Carried {
            shape: SceneShape {
                name: "lid".into(),
                world_from_box: Isometry3::translation(0.0, 0.0, 0.09),
                half_extents_m: [0.09, 0.09, 0.018],
            },
            gripper_from_box: Some(Isometry3::translation(0.0, 0.0, 0.03)),
        };
        (start, saucepan, lid)
    }

    /// Up over to `x`, down to 7 cm, open the fingers.
    fn put_down_at(x: f64) -> Vec<RobotStep> {
        vec![
            move_to(down(x, 0.0, 0.12)),
            move_to(down(x, 0.0, 0.07)),
            RobotStep::SetGripper {
                width_m: 0.08,
                max_force_n: 20.0,
            },
        ]
    }

    #[test]
    fn a_lid_released_over_the_saucepans_handle_is_infeasible_and_beside_it_feasible() {
        let (start, saucepan, lid) = lid_over_saucepan();
        let params = FeasibilityParams {
            initial_width_m: 0.02,
            ..FeasibilityParams::default()
        };
        let excluded = BTreeSet::from(["lid".to_owned()]);
        let shapes = [saucepan];
        let on_handle = put_down_at(0.25);
        let beside = put_down_at(-0.3);
        let f_on =
            feasibility_carrying(&start, &on_handle, &shapes, &excluded, Some(&lid), &params);
        assert_eq!(f_on.collisions, 1, "{f_on:?}");
        assert!(f_on.fraction < 1.0);
        let problem = f_on.first_problem.as_deref().unwrap_or_default();
        assert!(
            problem.contains("lid would be put down on saucepan"),
            "{problem}"
        );
        let f_beside =
            feasibility_carrying(&start, &beside, &shapes, &excluded, Some(&lid), &params);
        assert_eq!(f_beside.fraction, 1.0, "{f_beside:?}");
        assert_eq!(rank(&[f_on, f_beside]), [1, 0]);
        // The gripper itself clears the handle: without the carried lid both are free.
        let f = feasibility(&start, &on_handle, &shapes, &excluded, &params);
        assert_eq!(f.fraction, 1.0, "{f:?}");
    }

    #[test]
    fn a_carried_object_is_free_of_what_it_stood_in_when_taken() {
        // The lid taken from inside the pan's box (its structure) may be put down there again.
        let (start, saucepan, mut lid) = lid_over_saucepan();
        lid.shape.world_from_box = Isometry3::translation(0.0, 0.0, 0.05);
        lid.gripper_from_box = Some(Isometry3::translation(0.0, 0.0, 0.07));
        let params = FeasibilityParams {
            initial_width_m: 0.02,
            ..FeasibilityParams::default()
        };
        let excluded = BTreeSet::from(["lid".to_owned()]);
        let f = feasibility_carrying(
            &start,
            &put_down_at(0.25),
            &[saucepan],
            &excluded,
            Some(&lid),
            &params,
        );
        assert_eq!(f.collisions, 0, "{f:?}");
    }
}
