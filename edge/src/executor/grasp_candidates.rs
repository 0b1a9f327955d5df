//! Grasp candidates (paper "Skill Adapter": "we uniformly sample grasp pose candidates within
//! the learned grasping constraints"): poses drawn uniformly inside the bounded grasp regions
//! (TSRs) of a grasp skill, with a seeded generator so that a run replays. A region learned
//! from one demo is a single pose: its bounds are widened by a small pad so that feasibility
//! has a choice and a re-grasp after a slip is not the same grasp again.

use nalgebra::Isometry3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use fmimic_shared::model::{GraspRegion, SkillContent};

/// One grasp: where in which region, and the gripper pose in the object frame.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspCandidate {
    pub region: usize,
    /// Normalised coordinates in the region's bounds (translation x y z, roll pitch yaw).
    pub u: [f64; 6],
    pub object_from_gripper: Isometry3<f64>,
}

/// Candidates closer than this to an earlier one are the same grasp (m, rad).
const SAME_M: f64 = 1e-3;
const SAME_RAD: f64 = 1e-2;

/// The least half-extent a region is sampled over, per axis: bounds narrower than
/// ±`translation_m` / ±`rotation_rad` around their centre are widened to it (0: no padding).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspPad {
    pub translation_m: f64,
    pub rotation_rad: f64,
}

impl Default for GraspPad {
    /// Below the bridge's perception noise (σ 5 mm / 2°): a grasp that held in the demo
    /// still holds when moved this much.
    fn default() -> Self {
        Self {
            translation_m: 0.004,
            rotation_rad: 0.06,
        }
    }
}

fn padded(bounds: [[f64; 2]; 3], pad: f64) -> [[f64; 2]; 3] {
    bounds.map(|[lo, hi]| {
        let c = 0.5 * (lo + hi);
        [lo.min(c - pad), hi.max(c + pad)]
    })
}

/// The region with each bound at least ±pad around its centre (the centre is unchanged).
pub fn padded_region(region: &GraspRegion, pad: &GraspPad) -> GraspRegion {
    GraspRegion {
        translation_bounds_m: padded(region.translation_bounds_m, pad.translation_m.max(0.0)),
        rotation_bounds_rad: padded(region.rotation_bounds_rad, pad.rotation_rad.max(0.0)),
        ..region.clone()
    }
}

/// Up to `count` distinct grasps: the centre of each region first (the learned grasp), then
/// uniform samples — a region chosen uniformly, then `u` uniform in [0, 1]⁶ of its bounds
/// widened by `pad`. With a zero pad, regions with zero extent (learned from one demo) give
/// their centre only, so there may be fewer than `count`.
pub fn grasp_candidates(
    skill: &SkillContent,
    count: usize,
    pad: &GraspPad,
    rng: &mut ChaCha8Rng,
) -> Vec<GraspCandidate> {
    let regions: Vec<GraspRegion> = skill
        .grasp_regions
        .iter()
        .map(|r| padded_region(r, pad))
        .collect();
    let mut out: Vec<GraspCandidate> = Vec::new();
    if regions.is_empty() || count == 0 {
        return out;
    }
    let push = |c: GraspCandidate, out: &mut Vec<GraspCandidate>| {
        let same = out.iter().any(|o| {
            (o.object_from_gripper.translation.vector - c.object_from_gripper.translation.vector)
                .norm()
                < SAME_M
                && o.object_from_gripper
                    .rotation
                    .angle_to(&c.object_from_gripper.rotation)
                    < SAME_RAD
        });
        if !same {
            out.push(c);
        }
    };
    for (i, r) in regions.iter().enumerate() {
        if out.len() >= count {
            break;
        }
        let u = [0.5; 6];
        push(
            GraspCandidate {
                region: i,
                u,
                object_from_gripper: r.grasp_at(u),
            },
            &mut out,
        );
    }
    // Bounded draws: a degenerate region cannot loop forever.
    for _ in 0..count * 8 {
        if out.len() >= count {
            break;
        }
        let i = rng.random_range(0..regions.len());
        let u: [f64; 6] = std::array::from_fn(|_| rng.random::<f64>());
        push(
            GraspCandidate {
                region: i,
                u,
                object_from_gripper: regions[i].grasp_at(u),
            },
            &mut out,
        );
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use fmimic_shared::model::{GraspRegion, ObjectProperties, Phase, SemanticConstraint};
    use rand::SeedableRng;

    pub(crate) fn props(name: &str, size: [f64; 3]) -> ObjectProperties {
        ObjectProperties {
            name: name.into(),
            category: name.into(),
            bbox_size_m: size,
            object_from_bbox: Isometry3::translation(0.0, 0.0, size[2] / 2.0),
            mesh: None,
            perceived_symmetry: None,
        }
    }

    /// A grasp of a cup in a region of `bounds_m` about its centre.
    pub(crate) fn skill(bounds_m: [[f64; 2]; 3]) -> SkillContent {
        SkillContent {
            task_text: "pick up the cup".into(),
            subtask_text: "grasp the cup".into(),
            phase: Phase::Grasp,
            master: props("cup", [0.07, 0.07, 0.09]),
            slave: props("gripper", [0.1, 0.1, 0.1]),
            keypoint_frames: vec![],
            demo_waypoints: vec![],
            semantic: SemanticConstraint::default(),
            grasp_regions: vec![GraspRegion {
                group: 0,
                part: "side".into(),
                object_from_region: Isometry3::translation(0.0, 0.0, 0.05),
                region_from_grasp: Isometry3::identity(),
                translation_bounds_m: bounds_m,
                rotation_bounds_rad: [[0.0, 0.0], [0.0, 0.0], [-0.5, 0.5]],
            }],
            program: None,
            high_precision: false,
            source_demos: vec![],
            release_after: false,
            reproduction_error_m: None,
            program_error: None,
            open_width_m: None,
            symmetries: Default::default(),
            mating_turns: Default::default(),
            gathered: Vec::new(),
            goal: None,
        }
    }

    #[test]
    fn samples_lie_inside_the_region_and_replay_with_the_seed() {
        let s = skill([[-0.01, 0.01], [0.0, 0.0], [-0.02, 0.02]]);
        let none = GraspPad {
            translation_m: 0.0,
            rotation_rad: 0.0,
        };
        let a = grasp_candidates(&s, 16, &none, &mut ChaCha8Rng::seed_from_u64(7));
        let b = grasp_candidates(&s, 16, &none, &mut ChaCha8Rng::seed_from_u64(7));
        assert_eq!(a, b);
        assert_eq!(a.len(), 16);
        assert_eq!(a[0].u, [0.5; 6], "the region's centre comes first");
        for c in &a {
            let t = c.object_from_gripper.translation.vector;
            assert!(t.x.abs() <= 0.01 + 1e-12 && t.y.abs() <= 1e-12, "{t}");
            assert!((t.z - 0.05).abs() <= 0.02 + 1e-12, "{t}");
            let (_, _, yaw) = c.object_from_gripper.rotation.euler_angles();
            assert!(yaw.abs() <= 0.5 + 1e-9);
        }
        let other = grasp_candidates(&s, 16, &none, &mut ChaCha8Rng::seed_from_u64(8));
        assert_ne!(a, other);
    }

    #[test]
    fn a_point_region_is_padded_into_distinct_nearby_grasps() {
        let mut s = skill([[0.0, 0.0]; 3]);
        s.grasp_regions[0].rotation_bounds_rad = [[0.0, 0.0]; 3];
        let none = GraspPad {
            translation_m: 0.0,
            rotation_rad: 0.0,
        };
        let c = grasp_candidates(&s, 8, &none, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(c.len(), 1, "without a pad a point region is one grasp");
        let pad = GraspPad::default();
        let c = grasp_candidates(&s, 8, &pad, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(c.len(), 8);
        // The learned grasp first, exactly; the rest within the pad of it, all distinct.
        let learned = s.grasp_regions[0].grasp_at([0.5; 6]);
        assert_eq!(c[0].object_from_gripper, learned);
        for (k, g) in c.iter().enumerate() {
            let d = learned.inverse() * g.object_from_gripper;
            assert!(
                d.translation.vector.amax() <= pad.translation_m + 1e-12,
                "{k}: {d}"
            );
            let (r, p, y) = d.rotation.euler_angles();
            assert!(
                r.abs().max(p.abs()).max(y.abs()) <= pad.rotation_rad + 1e-9,
                "{k}"
            );
            for other in &c[..k] {
                let dd = (other.object_from_gripper.translation.vector
                    - g.object_from_gripper.translation.vector)
                    .norm();
                assert!(
                    dd >= SAME_M
                        || other
                            .object_from_gripper
                            .rotation
                            .angle_to(&g.object_from_gripper.rotation)
                            >= SAME_RAD
                );
            }
        }
        // A region already wider than the pad keeps its bounds.
        let wide = skill([[-0.01, 0.01], [0.0, 0.0], [-0.02, 0.02]]);
        let r = padded_region(&wide.grasp_regions[0], &pad);
        assert_eq!(r.translation_bounds_m[0], [-0.01, 0.01]);
        assert_eq!(
            r.translation_bounds_m[1],
            [-pad.translation_m, pad.translation_m]
        );
        assert_eq!(r.rotation_bounds_rad[2], [-0.5, 0.5]);
    }
}
