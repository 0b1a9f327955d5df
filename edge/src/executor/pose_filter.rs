//! Perceived object poses filtered over several observations before a subtask is planned
//! (paper "Skill Adapter": the trajectory candidates are computed from the perceived object
//! poses x^O_W; "Fine-grained action correction": "real-time object pose data"). A perception
//! whose error differs between frames (the sim bridge: σ 5 mm / 2° drawn afresh per reply)
//! gives a pose estimate √N times tighter when N observations of a scene that does not move
//! are averaged (translation mean, Markley's quaternion mean). An object is averaged only over
//! the observations within `gate_m` of the samples' median position, so that one outlier (a
//! detection on the wrong blob) does not drag the mean.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Vector3};

use fmimic_shared::geometry::average_poses;

use crate::robot::Observation;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseFilterParams {
    /// Observations averaged per estimate (1: no filtering). 48 brings the sim bridge's
    /// σ 5 mm to about 0.7 mm a axis: a tool skimming 2 mm over a surface (a brush on a pie)
    /// needs that; with 12 (1.4 mm) its head caught the surface on 6 of 20 seeds.
    pub observations: usize,
    /// Samples farther than this from the per-axis median position are left out (m).
    pub gate_m: f64,
}

impl Default for PoseFilterParams {
    fn default() -> Self {
        Self {
            observations: 48,
            gate_m: 0.03,
        }
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n.is_multiple_of(2) {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    } else {
        v[n / 2]
    }
}

/// The filtered pose of each object named in `samples` (every observation of one static
/// scene); the last observation with its object poses replaced by the filtered ones. An object
/// missing from some observations is averaged over those that have it; one whose poses cannot
/// be averaged (non-finite, or rotations with no unique mean) keeps its last pose.
pub fn filtered(samples: &[Observation], gate_m: f64) -> Option<Observation> {
    let mut out = samples.last()?.clone();
    let mut by_name: BTreeMap<&str, Vec<Isometry3<f64>>> = BTreeMap::new();
    for s in samples {
        for o in &s.objects {
            by_name
                .entry(o.name.as_str())
                .or_default()
                .push(o.world_from_object);
        }
    }
    for o in &mut out.objects {
        let Some(poses) = by_name.get(o.name.as_str()) else {
            continue;
        };
        if let Some(p) = robust_mean(poses, gate_m) {
            o.world_from_object = p;
        }
    }
    Some(out)
}

/// The mean of the poses within `gate_m` of their per-axis median position.
pub fn robust_mean(poses: &[Isometry3<f64>], gate_m: f64) -> Option<Isometry3<f64>> {
    if poses.is_empty() {
        return None;
    }
    let m =
        Vector3::from_fn(|k, _| median(poses.iter().map(|p| p.translation.vector[k]).collect()));
    let kept: Vec<Isometry3<f64>> = poses
        .iter()
        .filter(|p| (p.translation.vector - m).norm() <= gate_m)
        .copied()
        .collect();
    let use_ = if kept.is_empty() {
        poses.to_vec()
    } else {
        kept
    };
    average_poses(&use_, None).ok()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn gauss(rng: &mut ChaCha8Rng, sigma: f64) -> f64 {
        // Box–Muller.
        let (u, v): (f64, f64) = (rng.random::<f64>().max(1e-12), rng.random());
        sigma * (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    #[test]
    fn averaging_noisy_poses_tightens_the_estimate_and_ignores_an_outlier() {
        let truth = Isometry3::from_parts(
            Translation3::new(0.1, -0.05, 0.02),
            UnitQuaternion::from_euler_angles(0.1, -0.2, 1.3),
        );
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (mut single, mut mean) = (0.0, 0.0);
        let trials = 200;
        for _ in 0..trials {
            let mut poses: Vec<Isometry3<f64>> = (0..12)
                .map(|_| {
                    let dt = Vector3::from_fn(|_, _| gauss(&mut rng, 0.005));
                    let dr = Vector3::from_fn(|_, _| gauss(&mut rng, 2f64.to_radians()));
                    Isometry3::from_parts(
                        Translation3::from(truth.translation.vector + dt),
                        UnitQuaternion::from_scaled_axis(dr) * truth.rotation,
                    )
                })
                .collect();
            single += (poses[0].translation.vector - truth.translation.vector).norm();
            // One detection 20 cm off.
            poses[5].translation.vector.x += 0.2;
            let m = robust_mean(&poses, 0.03).unwrap();
            mean += (m.translation.vector - truth.translation.vector).norm();
            assert!(m.rotation.angle_to(&truth.rotation) < 2f64.to_radians());
        }
        let (single, mean) = (single / trials as f64, mean / trials as f64);
        // σ 5 mm per axis: a single sample is ≈ 8 mm off on average; 11 kept samples ≈ 2.4 mm.
        assert!(single > 0.006, "{single}");
        assert!(mean < 0.5 * single, "mean {mean} single {single}");
    }
}
