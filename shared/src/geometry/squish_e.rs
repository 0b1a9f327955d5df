//! SQUISH-E trajectory compression (Muckell et al. 2014, "Compression of trajectory data: a
//! comprehensive evaluation and new approach", GeoInformatica 18(3), Algorithms 1–3), extended
//! from timestamped positions to timestamped SE(3) poses.
//!
//! FMimic compresses the relative keypoint trajectory `ξ'_F` into the waypoints `χ` with it
//! (paper §III-B, interaction estimation).
//!
//! **Pose SED.** The synchronized Euclidean distance of pose `j` between kept neighbours `a` and
//! `b` compares it with the pose interpolated at its own time `tⱼ` (linear position, slerp
//! rotation, `s = (tⱼ − t_a)/(t_b − t_a)`):
//!
//! ```text
//! SED(j) = ‖pⱼ − p̃(tⱼ)‖ + L · ∠(R̃(tⱼ), Rⱼ)
//! ```
//!
//! with a length factor `L` in metres per radian. We chose one combined measure over a separate
//! rotation bound because it has a physical reading: a point of the moving body at distance
//! `r ≤ L` from the frame origin is displaced by at most `‖Δp‖ + 2 sin(θ/2) r ≤ ‖Δp‖ + L θ`, so
//! `SED` bounds the synchronized error of every point of an object of radius `L` carried by the
//! frame, and SQUISH-E's single priority queue and μ bound apply unchanged. `L = 0` gives the
//! original position-only SQUISH-E.
//!
//! **Bound.** SQUISH-E(μ) guarantees a position SED error ≤ μ (the priority `π + SED` upper
//! bounds the error of the points removed so far, Muckell et al. §4). For the rotation term the
//! same argument holds to first order: slerp arcs from a common rotation diverge slightly faster
//! than linearly (factor ≤ sin(sθ)/(s sin θ) ≈ 1 + θ²/6 for a segment turning by θ).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use nalgebra::Isometry3;

use super::error::{GeometryError, GeometryResult};
use super::se3::{check_pose, interpolate, rotation_angle};

/// A pose with its timestamp (seconds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StampedPose {
    pub time_s: f64,
    pub pose: Isometry3<f64>,
}

/// Parameters of [`squish_e`]. SQUISH-E(λ) is `{λ, μ = 0}`, SQUISH-E(μ) is `{λ = 1, μ}`; both
/// at once are allowed (the ratio bound acts while reading, the error bound after).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SquishEConfig {
    /// λ ≥ 1: keep about `n / λ` poses (the buffer capacity β grows by one every λ poses). 1
    /// disables the ratio bound.
    pub compression_ratio_lambda: f64,
    /// μ ≥ 0 (metres of pose SED): afterwards, remove poses while the lowest priority is ≤ μ.
    pub sed_bound_mu: f64,
    /// `L` (metres per radian) weighing the rotation deviation into the pose SED.
    pub rotation_length: f64,
}

impl SquishEConfig {
    /// SQUISH-E(λ): compression ratio bound only.
    pub fn ratio(lambda: f64, rotation_length: f64) -> Self {
        Self {
            compression_ratio_lambda: lambda,
            sed_bound_mu: 0.0,
            rotation_length,
        }
    }

    /// SQUISH-E(μ): SED error bound only.
    pub fn error_bound(mu: f64, rotation_length: f64) -> Self {
        Self {
            compression_ratio_lambda: 1.0,
            sed_bound_mu: mu,
            rotation_length,
        }
    }
}

/// The pose SED of `p` against the interpolation between `a` and `b` at `p`'s time (see the
/// module documentation).
pub fn pose_sed(a: &StampedPose, p: &StampedPose, b: &StampedPose, rotation_length: f64) -> f64 {
    let s = (p.time_s - a.time_s) / (b.time_s - a.time_s);
    let expected = interpolate(&a.pose, &b.pose, s);
    (p.pose.translation.vector - expected.translation.vector).norm()
        + rotation_length * rotation_angle(&expected, &p.pose)
}

/// The largest pose SED of any original pose against the trajectory through the `kept` poses
/// (sorted indices including the first and last), i.e. the compression error.
pub fn max_sed_error(trajectory: &[StampedPose], kept: &[usize], rotation_length: f64) -> f64 {
    kept.windows(2)
        .flat_map(|w| (w[0] + 1..w[1]).map(move |j| (w[0], j, w[1])))
        .map(|(a, j, b)| {
            pose_sed(
                &trajectory[a],
                &trajectory[j],
                &trajectory[b],
                rotation_length,
            )
        })
        .fold(0.0, f64::max)
}

/// A queue entry; stale entries (older `version`) are skipped when popped.
#[derive(Debug, PartialEq)]
struct Entry {
    priority: f64,
    index: usize,
    version: u32,
}

impl Eq for Entry {}

impl Ord for Entry {
    // Reversed: `BinaryHeap` is a max-heap and we pop the lowest priority (then lowest index).
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .priority
            .total_cmp(&self.priority)
            .then_with(|| other.index.cmp(&self.index))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// SQUISH-E's priority queue with neighbour links (Muckell et al. 2014, Algorithm 1).
struct Squish<'a> {
    trajectory: &'a [StampedPose],
    rotation_length: f64,
    heap: BinaryHeap<Entry>,
    priority: Vec<f64>,
    version: Vec<u32>,
    pi: Vec<f64>,
    pred: Vec<Option<usize>>,
    succ: Vec<Option<usize>>,
    in_queue: Vec<bool>,
    len: usize,
}

impl Squish<'_> {
    fn set_priority(&mut self, j: usize, priority: f64) {
        self.priority[j] = priority;
        self.version[j] += 1;
        self.heap.push(Entry {
            priority,
            index: j,
            version: self.version[j],
        });
    }

    fn insert(&mut self, i: usize) {
        self.in_queue[i] = true;
        self.len += 1;
        self.set_priority(i, f64::INFINITY);
        if i > 0 {
            self.pred[i] = Some(i - 1);
            self.succ[i - 1] = Some(i);
            self.adjust_priority(i - 1);
        }
    }

    /// ADJUST_PRIORITY (Algorithm 3): `π[j] + SED(j)` when `j` has both neighbours.
    fn adjust_priority(&mut self, j: usize) {
        if let (Some(a), Some(b)) = (self.pred[j], self.succ[j]) {
            let t = self.trajectory;
            let sed = pose_sed(&t[a], &t[j], &t[b], self.rotation_length);
            self.set_priority(j, self.pi[j] + sed);
        }
    }

    /// The live entry of lowest priority, dropping stale ones.
    fn peek_min(&mut self) -> Option<(usize, f64)> {
        while let Some(top) = self.heap.peek() {
            if self.in_queue[top.index] && top.version == self.version[top.index] {
                return Some((top.index, top.priority));
            }
            self.heap.pop();
        }
        None
    }

    /// REDUCE (Algorithm 2): remove the lowest-priority pose and hand its priority on to its
    /// neighbours' π, which keeps `π + SED` an upper bound of the error of removed poses.
    fn reduce(&mut self) {
        let Some((j, priority)) = self.peek_min() else {
            return;
        };
        self.heap.pop();
        self.in_queue[j] = false;
        self.len -= 1;
        let (Some(a), Some(b)) = (self.pred[j], self.succ[j]) else {
            return;
        };
        self.pi[a] = self.pi[a].max(priority);
        self.pi[b] = self.pi[b].max(priority);
        self.succ[a] = Some(b);
        self.pred[b] = Some(a);
        self.adjust_priority(a);
        self.adjust_priority(b);
    }
}

fn check_input(trajectory: &[StampedPose], config: &SquishEConfig) -> GeometryResult<()> {
    const WHAT: &str = "squish-e trajectory";
    if trajectory.is_empty() {
        return Err(GeometryError::EmptyInput { what: WHAT });
    }
    for (index, p) in trajectory.iter().enumerate() {
        if !p.time_s.is_finite() {
            return Err(GeometryError::NonFinite { what: WHAT, index });
        }
        check_pose(&p.pose, WHAT).map_err(|e| match e {
            GeometryError::NonFinite { what, .. } => GeometryError::NonFinite { what, index },
            other => other,
        })?;
    }
    if let Some(w) = trajectory.windows(2).find(|w| w[1].time_s <= w[0].time_s) {
        return Err(GeometryError::InvalidParameter {
            name: "time_s",
            value: w[1].time_s,
            expected: "strictly increasing timestamps",
        });
    }
    let lambda = config.compression_ratio_lambda;
    if !lambda.is_finite() || lambda < 1.0 {
        return Err(GeometryError::InvalidParameter {
            name: "compression_ratio_lambda",
            value: lambda,
            expected: "finite, ≥ 1",
        });
    }
    for (name, value) in [
        ("sed_bound_mu", config.sed_bound_mu),
        ("rotation_length", config.rotation_length),
    ] {
        if !value.is_finite() || value < 0.0 {
            return Err(GeometryError::InvalidParameter {
                name,
                value,
                expected: "finite, ≥ 0",
            });
        }
    }
    Ok(())
}

/// Compresses `trajectory` with SQUISH-E (Algorithm 1): returns the sorted indices of the kept
/// poses, always including the first and the last.
///
/// Refuses an empty trajectory, non-finite times or poses, timestamps that do not strictly
/// increase, `λ < 1`, and negative `μ` or `L`.
pub fn squish_e(trajectory: &[StampedPose], config: &SquishEConfig) -> GeometryResult<Vec<usize>> {
    check_input(trajectory, config)?;
    let n = trajectory.len();
    let mut q = Squish {
        trajectory,
        rotation_length: config.rotation_length,
        heap: BinaryHeap::with_capacity(3 * n),
        priority: vec![f64::INFINITY; n],
        version: vec![0; n],
        pi: vec![0.0; n],
        pred: vec![None; n],
        succ: vec![None; n],
        in_queue: vec![false; n],
        len: 0,
    };
    // β, the buffer capacity, starts at 4 and grows by one each time i/λ reaches it (i counted
    // from 1, as in the paper); with λ = 1 the buffer never fills.
    let mut capacity = 4usize;
    for i in 0..n {
        if (i + 1) as f64 / config.compression_ratio_lambda >= capacity as f64 {
            capacity += 1;
        }
        q.insert(i);
        if q.len == capacity {
            q.reduce();
        }
    }
    // The first and last poses keep priority ∞, so this stops at them.
    while let Some((_, priority)) = q.peek_min() {
        if priority > config.sed_bound_mu {
            break;
        }
        q.reduce();
    }
    Ok((0..n).filter(|&i| q.in_queue[i]).collect())
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn at(time_s: f64, p: [f64; 3], rv: [f64; 3]) -> StampedPose {
        StampedPose {
            time_s,
            pose: Isometry3::new(Vector3::from(p), Vector3::from(rv)),
        }
    }

    /// Constant-velocity legs 0→(1,0,0)→(1,1,0)→(1,1,1), 10 samples each, constant turn rate.
    fn three_legs() -> Vec<StampedPose> {
        let corners = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [1.0, 1.0, 1.0],
        ];
        let mut out = Vec::new();
        for (leg, w) in corners.windows(2).enumerate() {
            for k in 0..10 {
                let s = k as f64 / 10.0;
                let p = [0, 1, 2].map(|c| w[0][c] + s * (w[1][c] - w[0][c]));
                let time_s = leg as f64 + s;
                out.push(at(time_s, p, [0.0, 0.0, 0.2 * time_s]));
            }
        }
        out.push(at(3.0, corners[3], [0.0, 0.0, 0.6]));
        out
    }

    fn random_walk(seed: u64, n: usize) -> Vec<StampedPose> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut pose = Isometry3::identity();
        (0..n)
            .map(|i| {
                let step = Isometry3::new(
                    Vector3::new(
                        rng.random_range(-0.01..0.02),
                        rng.random_range(-0.01..0.01),
                        rng.random_range(-0.01..0.01),
                    ),
                    Vector3::new(
                        rng.random_range(-0.02..0.02),
                        rng.random_range(-0.02..0.02),
                        rng.random_range(-0.02..0.02),
                    ),
                );
                pose *= step;
                StampedPose {
                    time_s: i as f64 / 30.0,
                    pose,
                }
            })
            .collect()
    }

    #[test]
    fn keeps_exactly_the_corners_of_constant_velocity_legs() {
        let t = three_legs();
        for l in [0.0, 0.1] {
            let kept = squish_e(&t, &SquishEConfig::error_bound(1e-9, l)).expect("compression");
            assert_eq!(kept, [0, 10, 20, 30]);
            assert!(max_sed_error(&t, &kept, l) < 1e-9);
        }
    }

    #[test]
    fn sed_is_known_for_an_offset_midpoint() {
        let a = at(0.0, [0.0; 3], [0.0; 3]);
        let b = at(2.0, [2.0, 0.0, 0.0], [0.0, 0.0, 0.4]);
        // At t = 0.5 the interpolation is at (0.5, 0, 0) turned by 0.1 rad.
        let p = at(0.5, [0.5, 0.3, 0.0], [0.0, 0.0, 0.3]);
        approx::assert_relative_eq!(pose_sed(&a, &p, &b, 0.0), 0.3, epsilon = 1e-12);
        approx::assert_relative_eq!(pose_sed(&a, &p, &b, 0.5), 0.3 + 0.5 * 0.2, epsilon = 1e-12);
    }

    #[test]
    fn ratio_mode_keeps_n_over_lambda() {
        let t = random_walk(1, 300);
        for lambda in [2.0, 5.0, 10.0, 30.0] {
            let kept = squish_e(&t, &SquishEConfig::ratio(lambda, 0.1)).expect("compression");
            let expected = (300.0 / lambda).round() as usize;
            assert!(
                kept.len().abs_diff(expected) <= 1,
                "λ = {lambda}: kept {} (expected ≈ {expected})",
                kept.len()
            );
            assert_eq!((kept[0], kept[kept.len() - 1]), (0, 299));
        }
    }

    #[test]
    fn short_trajectories_are_kept_whole() {
        let t = random_walk(2, 2);
        assert_eq!(
            squish_e(&t, &SquishEConfig::ratio(10.0, 0.0)).expect("two poses"),
            [0, 1]
        );
        assert_eq!(
            squish_e(&t[..1], &SquishEConfig::error_bound(1.0, 0.0)).expect("one pose"),
            [0]
        );
    }

    #[test]
    fn refuses_bad_input() {
        let t = random_walk(3, 10);
        let ok = SquishEConfig::error_bound(0.01, 0.1);
        assert!(matches!(
            squish_e(&[], &ok),
            Err(GeometryError::EmptyInput { .. })
        ));
        let mut nan_time = t.clone();
        nan_time[4].time_s = f64::NAN;
        assert!(matches!(
            squish_e(&nan_time, &ok),
            Err(GeometryError::NonFinite { index: 4, .. })
        ));
        let mut nan_pose = t.clone();
        nan_pose[6].pose.translation = Translation3::new(0.0, f64::NAN, 0.0);
        assert!(matches!(
            squish_e(&nan_pose, &ok),
            Err(GeometryError::NonFinite { index: 6, .. })
        ));
        let mut bad_rotation = t.clone();
        bad_rotation[2].pose.rotation =
            UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(0.5, 0.0, 0.0, 0.0));
        assert!(matches!(
            squish_e(&bad_rotation, &ok),
            Err(GeometryError::Degenerate { .. })
        ));
        let mut repeated = t.clone();
        repeated[5].time_s = repeated[4].time_s;
        assert!(matches!(
            squish_e(&repeated, &ok),
            Err(GeometryError::InvalidParameter { name: "time_s", .. })
        ));
        for bad in [
            SquishEConfig::ratio(0.5, 0.1),
            SquishEConfig::error_bound(-1.0, 0.1),
            SquishEConfig::error_bound(0.1, -0.1),
        ] {
            assert!(matches!(
                squish_e(&t, &bad),
                Err(GeometryError::InvalidParameter { .. })
            ));
        }
    }

    proptest! {
        #[test]
        fn error_mode_bounds_the_position_sed(seed in 0u64..500, mu in 0.001..0.05f64) {
            let t = random_walk(seed, 150);
            let kept = squish_e(&t, &SquishEConfig::error_bound(mu, 0.0)).expect("compression");
            prop_assert!(max_sed_error(&t, &kept, 0.0) <= mu * (1.0 + 1e-9));
            prop_assert_eq!((kept[0], kept[kept.len() - 1]), (0, 149));
        }

        #[test]
        fn error_mode_bounds_the_pose_sed_to_first_order(seed in 0u64..500, mu in 0.005..0.05f64) {
            let t = random_walk(seed, 150);
            let kept = squish_e(&t, &SquishEConfig::error_bound(mu, 0.1)).expect("compression");
            prop_assert!(max_sed_error(&t, &kept, 0.1) <= mu * 1.05);
        }

        #[test]
        fn larger_bounds_keep_fewer_poses(seed in 0u64..500) {
            let t = random_walk(seed, 150);
            let count = |mu| squish_e(&t, &SquishEConfig::error_bound(mu, 0.1)).expect("compression").len();
            prop_assert!(count(0.002) >= count(0.01) && count(0.01) >= count(0.05));
        }
    }
}
