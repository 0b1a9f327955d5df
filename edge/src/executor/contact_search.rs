//! Contact search for high-precision skills (paper "Fine-grained action correction": contact
//! refinement before high-precision skills such as insertion). An insertion planned on
//! perceived poses is off by the perception's residual error (about a millimetre after
//! filtering), more than a peg's clearance (0.5 mm a side), so its descent stops on the
//! hole's rim. When a step of a high-precision skill stops short of its pose along its motion
//! (`blocked`), the gripper presses lightly where it stopped and probes an Archimedean spiral
//! of small offsets across the motion (`spiral_offsets`), watching the TCP: once it moves on
//! along the motion the part has found the hole, and the rest of the skill runs shifted by
//! that offset.

use nalgebra::{Isometry3, Translation3, Vector3};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactSearchParams {
    /// A step whose TCP stops farther than this short of its pose along the motion is blocked (m).
    pub blocked_m: f64,
    /// How far past the contact the gripper is commanded while probing (m): a light press.
    pub press_m: f64,
    /// The TCP moving on this far past the contact means the part went in (m).
    pub entered_m: f64,
    /// Spiral pitch and the spacing of probes along it (m).
    pub pitch_m: f64,
    pub spacing_m: f64,
    /// The largest offset probed (m).
    pub max_radius_m: f64,
}

impl Default for ContactSearchParams {
    fn default() -> Self {
        Self {
            blocked_m: 0.0025,
            press_m: 0.003,
            entered_m: 0.0018,
            pitch_m: 0.0006,
            spacing_m: 0.0005,
            max_radius_m: 0.004,
        }
    }
}

/// How far the TCP at `reached` stopped short of `goal` along the motion from `from` (m);
/// `None` when the motion is too short to have a direction.
pub fn shortfall(
    from: &Isometry3<f64>,
    goal: &Isometry3<f64>,
    reached: &Isometry3<f64>,
) -> Option<(f64, Vector3<f64>)> {
    let d = goal.translation.vector - from.translation.vector;
    let n = d.norm();
    if n < 1e-4 {
        return None;
    }
    let dir = d / n;
    Some((
        (goal.translation.vector - reached.translation.vector).dot(&dir),
        dir,
    ))
}

/// Offsets across `direction` on an Archimedean spiral r = pitch·θ/2π, a probe every
/// `spacing` along it, out to `max_radius`.
pub fn spiral_offsets(direction: &Vector3<f64>, params: &ContactSearchParams) -> Vec<Vector3<f64>> {
    let d = direction.normalize();
    let helper = if d.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = d.cross(&helper).normalize();
    let v = d.cross(&u);
    let b = params.pitch_m / std::f64::consts::TAU;
    let mut out = Vec::new();
    let mut theta: f64 = std::f64::consts::TAU * params.spacing_m / params.pitch_m.max(1e-9);
    // Bounded: the spiral's length to max_radius is π r² / pitch.
    for _ in 0..10_000 {
        let r = b * theta;
        if r > params.max_radius_m {
            break;
        }
        out.push(u * (r * theta.cos()) + v * (r * theta.sin()));
        // Arc length ds ≈ r dθ (dθ capped near the centre).
        theta += (params.spacing_m / r.max(params.spacing_m)).min(1.0);
    }
    out
}

/// `pose` moved by the world-frame offset.
pub fn offset_pose(pose: &Isometry3<f64>, offset: &Vector3<f64>) -> Isometry3<f64> {
    Translation3::from(*offset) * pose
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn spiral_probes_lie_across_the_motion_densely_out_to_the_radius() {
        let p = ContactSearchParams::default();
        let down = -Vector3::z();
        let s = spiral_offsets(&down, &p);
        assert!(s.len() > 50, "{}", s.len());
        for o in &s {
            assert!(o.dot(&down).abs() < 1e-12);
            assert!(o.norm() <= p.max_radius_m + 1e-12);
        }
        // Every point of the disc lies within about one pitch of a probe.
        for i in -6..=6 {
            for j in -6..=6 {
                let q = Vector3::new(i as f64, j as f64, 0.0) * 0.0005;
                if q.norm() > p.max_radius_m - p.pitch_m {
                    continue;
                }
                let near = s
                    .iter()
                    .map(|o| (o - q).norm())
                    .fold(f64::INFINITY, f64::min);
                assert!(near <= p.pitch_m, "{q:?}: {near}");
            }
        }
    }

    #[test]
    fn a_descent_stopped_on_a_rim_falls_short() {
        let from = Isometry3::translation(0.0, 0.0, 0.10);
        let goal = Isometry3::translation(0.0, 0.0, 0.06);
        let reached = Isometry3::translation(0.0004, 0.0, 0.07);
        let (short, dir) = shortfall(&from, &goal, &reached).unwrap();
        assert!((short - 0.01).abs() < 1e-12);
        assert!((dir + Vector3::z()).norm() < 1e-12);
        assert!(shortfall(&goal, &goal, &reached).is_none());
    }
}
