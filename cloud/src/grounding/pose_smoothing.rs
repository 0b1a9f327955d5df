//! Smoothing of an object pose track ξ_O (after interaction estimation's frame-to-frame ICP):
//! a factor graph over the poses X_k of consecutive frames, solved by Levenberg–Marquardt on
//! SE(3) with the right perturbation X ← X · Exp(δ) (tangent `[ω; v]`, as GTSAM's Pose3).
//!
//! Rotation and translation have factors of their own: a symmetric object (a plate, a ball)
//! has no observable rotation about its axis, and its ICP rotation wanders there, which must not
//! take the well-observed translation with it (one Huber loss over a joint SE(3) residual did).
//!
//! - Unary factors, two per ICP estimate Z_k: r_R = Log(R_Z⁻¹ R_k) and r_t = t_k − t_Z, each
//!   whitened by σ / fitness (a poorly supported ICP pose counts less) under a Huber loss on
//!   its whitened norm, so that a frame where ICP slipped does not drag its neighbours.
//! - Motion prior (zero acceleration, i.e. constant velocity) on each three consecutive frames:
//!   r_R = Log(ΔR_a⁻¹ ΔR_b) with ΔR_a = R_{k−1}⁻¹ R_k, ΔR_b = R_k⁻¹ R_{k+1}, and
//!   r_t = t_{k+1} − 2 t_k + t_{k−1}, whitened by the acceleration σ × dt².
//!
//! The cost Σ ρ_Huber(‖r_unary‖) + Σ ½‖r_motion‖² is what GTSAM minimises for the same
//! factors written as `CustomFactor`s with robust Huber and diagonal noise models
//! (`infra/bench/reference_smoothing.py` checks that). A track is cut into chains at gaps
//! longer than `max_gap_frames`; frames inside a chain without an estimate (occluded, or
//! skipped by the tracker) get poses from the motion prior.

use nalgebra::{Isometry3, Matrix3, UnitQuaternion, Vector3};
use thiserror::Error;

use super::banded_cholesky::BandMatrix;
use super::se3::{Tangent, exp, log, so3_right_jacobian_inverse};

/// Parameters of the smoother.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SmoothingParams {
    /// σ of an ICP pose of fitness 1: rotation (rad) and translation (m).
    pub prior_sigma_rad: f64,
    pub prior_sigma_m: f64,
    /// Huber threshold on the whitened unary residual norm.
    pub huber_k: f64,
    /// σ of the motion prior: angular (rad/s²) and linear (m/s²) acceleration.
    pub angular_acceleration_sigma_rad_s2: f64,
    pub acceleration_sigma_m_s2: f64,
    /// A gap of more frames than this without an estimate starts a new chain.
    pub max_gap_frames: u64,
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub relative_tolerance: f64,
}

impl Default for SmoothingParams {
    fn default() -> Self {
        Self {
            prior_sigma_rad: 0.01,
            prior_sigma_m: 0.001,
            huber_k: 2.0,
            angular_acceleration_sigma_rad_s2: 5.0,
            acceleration_sigma_m_s2: 0.5,
            max_gap_frames: 10,
            max_iterations: 50,
            relative_tolerance: 1e-10,
        }
    }
}

/// One ICP estimate of the track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseMeasurement {
    pub frame: u64,
    pub camera_from_object: Isometry3<f64>,
    /// ICP fitness in (0, 1].
    pub fitness: f64,
}

/// How one chain was solved.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ChainReport {
    pub first_frame: u64,
    pub last_frame: u64,
    pub measurements: usize,
    pub iterations: usize,
    pub initial_cost: f64,
    pub final_cost: f64,
}

/// The smoothed track: a pose for every frame of every chain, in frame order.
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothedTrack {
    pub poses: Vec<(u64, Isometry3<f64>)>,
    pub chains: Vec<ChainReport>,
}

#[derive(Debug, Error, PartialEq)]
pub enum SmoothingError {
    #[error("smoothing parameter {name} = {value}: expected a finite, positive value")]
    InvalidParameter { name: &'static str, value: f64 },
    #[error("frame period {0} s: expected a finite, positive value")]
    InvalidFramePeriod(f64),
    #[error("measurement of frame {frame} follows frame {previous}: frames must increase")]
    FrameOrder { frame: u64, previous: u64 },
    #[error("measurement of frame {frame}: {reason}")]
    BadMeasurement { frame: u64, reason: String },
    #[error("the normal equations of chain {first_frame}..={last_frame} are singular at {index}")]
    Singular {
        first_frame: u64,
        last_frame: u64,
        index: usize,
    },
}

fn check(params: &SmoothingParams) -> Result<(), SmoothingError> {
    for (name, value) in [
        ("prior_sigma_rad", params.prior_sigma_rad),
        ("prior_sigma_m", params.prior_sigma_m),
        ("huber_k", params.huber_k),
        (
            "angular_acceleration_sigma_rad_s2",
            params.angular_acceleration_sigma_rad_s2,
        ),
        ("acceleration_sigma_m_s2", params.acceleration_sigma_m_s2),
        ("relative_tolerance", params.relative_tolerance),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(SmoothingError::InvalidParameter { name, value });
        }
    }
    Ok(())
}

/// 1/σ of the four factor kinds.
#[derive(Debug, Clone, Copy)]
struct Whitening {
    rotation: f64,
    translation: f64,
    angular_acceleration: f64,
    acceleration: f64,
    huber_k: f64,
}

impl Whitening {
    fn new(params: &SmoothingParams, dt: f64) -> Self {
        Self {
            rotation: 1.0 / params.prior_sigma_rad,
            translation: 1.0 / params.prior_sigma_m,
            angular_acceleration: 1.0 / (params.angular_acceleration_sigma_rad_s2 * dt * dt),
            acceleration: 1.0 / (params.acceleration_sigma_m_s2 * dt * dt),
            huber_k: params.huber_k,
        }
    }
}

/// Huber loss of a whitened norm and the IRLS weight ρ'(e)/e.
fn huber(e: f64, k: f64) -> (f64, f64) {
    if e <= k {
        (0.5 * e * e, 1.0)
    } else {
        (k * (e - 0.5 * k), k / e)
    }
}

/// One ICP estimate in the chain: variable index, Z, and the fitness scaling 1/σ.
type Unary = (usize, Isometry3<f64>, f64);

fn rotation_of(x: &Isometry3<f64>) -> Matrix3<f64> {
    x.rotation.to_rotation_matrix().into_inner()
}

/// Unary residuals: r_R = Log(R_Z⁻¹ R_k), r_t = t_k − t_Z (camera frame).
fn unary_residuals(x: &Isometry3<f64>, z: &Isometry3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    (
        (z.rotation.inverse() * x.rotation).scaled_axis(),
        x.translation.vector - z.translation.vector,
    )
}

/// Motion residuals at k: r_R = Log(ΔR_a⁻¹ ΔR_b) with ΔR_a = R_{k−1}⁻¹ R_k, ΔR_b = R_k⁻¹ R_{k+1};
/// r_t = t_{k+1} − 2 t_k + t_{k−1}. Also returns E = ΔR_a⁻¹ ΔR_b and ΔR_b.
fn motion_residuals(
    x: &[Isometry3<f64>],
    k: usize,
) -> (
    Vector3<f64>,
    Vector3<f64>,
    UnitQuaternion<f64>,
    UnitQuaternion<f64>,
) {
    let da = x[k - 1].rotation.inverse() * x[k].rotation;
    let db = x[k].rotation.inverse() * x[k + 1].rotation;
    let e = da.inverse() * db;
    let t = |i: usize| x[i].translation.vector;
    (e.scaled_axis(), t(k + 1) - t(k) * 2.0 + t(k - 1), e, db)
}

fn cost(x: &[Isometry3<f64>], unary: &[Unary], w: &Whitening) -> f64 {
    let mut c = 0.0;
    for (k, z, fitness) in unary {
        let (r_rot, r_t) = unary_residuals(&x[*k], z);
        c += huber(r_rot.norm() * w.rotation * fitness, w.huber_k).0;
        c += huber(r_t.norm() * w.translation * fitness, w.huber_k).0;
    }
    for k in 1..x.len().saturating_sub(1) {
        let (r_rot, r_t, _, _) = motion_residuals(x, k);
        c += 0.5 * (r_rot * w.angular_acceleration).norm_squared();
        c += 0.5 * (r_t * w.acceleration).norm_squared();
    }
    c
}

/// Adds one whitened 3-D factor's Jacobian products to the normal equations; each block is
/// (variable, offset of ω (0) or v (3) in its tangent, ∂r/∂ω or ∂r/∂v).
fn accumulate(
    h: &mut BandMatrix,
    g: &mut [f64],
    blocks: &[(usize, usize, Matrix3<f64>)],
    r: &Vector3<f64>,
    weight: f64,
) {
    for (vi, oi, ji) in blocks {
        let jt_r = ji.transpose() * r * weight;
        let row = 6 * vi + oi;
        for a in 0..3 {
            g[row + a] += jt_r[a];
        }
        for (vj, oj, jj) in blocks {
            let col = 6 * vj + oj;
            if col > row {
                continue;
            }
            let block = ji.transpose() * jj * weight;
            for a in 0..3 {
                for b in 0..3 {
                    if row + a >= col + b {
                        h.add(row + a, col + b, block[(a, b)]);
                    }
                }
            }
        }
    }
}

/// Gauss–Newton normal equations (IRLS weights for the Huber factors) at x, for the right
/// perturbation X ← X · Exp([ω; v]): δR = Exp(ω), δt = R v to first order.
fn linearise(x: &[Isometry3<f64>], unary: &[Unary], w: &Whitening) -> (BandMatrix, Vec<f64>) {
    let n = x.len();
    let mut h = BandMatrix::zeros(6 * n, 17);
    let mut g = vec![0.0; 6 * n];
    for (k, z, fitness) in unary {
        let (r_rot, r_t) = unary_residuals(&x[*k], z);
        let s = w.rotation * fitness;
        let (_, weight) = huber(r_rot.norm() * s, w.huber_k);
        let j = so3_right_jacobian_inverse(&r_rot) * s;
        accumulate(&mut h, &mut g, &[(*k, 0, j)], &(r_rot * s), weight);
        let s = w.translation * fitness;
        let (_, weight) = huber(r_t.norm() * s, w.huber_k);
        let j = rotation_of(&x[*k]) * s;
        accumulate(&mut h, &mut g, &[(*k, 3, j)], &(r_t * s), weight);
    }
    for k in 1..n.saturating_sub(1) {
        let (r_rot, r_t, e, db) = motion_residuals(x, k);
        let s = w.angular_acceleration;
        let jr = so3_right_jacobian_inverse(&r_rot) * s;
        let db_t = db.inverse().to_rotation_matrix().into_inner();
        let e_t = e.inverse().to_rotation_matrix().into_inner();
        let blocks = [
            (k - 1, 0, jr * db_t),
            (k, 0, -(jr * (e_t + db_t))),
            (k + 1, 0, jr),
        ];
        accumulate(&mut h, &mut g, &blocks, &(r_rot * s), 1.0);
        let s = w.acceleration;
        let blocks = [
            (k - 1, 3, rotation_of(&x[k - 1]) * s),
            (k, 3, rotation_of(&x[k]) * (-2.0 * s)),
            (k + 1, 3, rotation_of(&x[k + 1]) * s),
        ];
        accumulate(&mut h, &mut g, &blocks, &(r_t * s), 1.0);
    }
    (h, g)
}

/// Initial values: the measurements, interpolated on SE(3) in between.
fn initial_values(first: u64, last: u64, measured: &[PoseMeasurement]) -> Vec<Isometry3<f64>> {
    let mut x = Vec::with_capacity((last - first + 1) as usize);
    for pair in measured.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        let step = log(&(a.camera_from_object.inverse() * b.camera_from_object));
        let span = (b.frame - a.frame) as f64;
        for f in a.frame..b.frame {
            let s = (f - a.frame) as f64 / span;
            x.push(a.camera_from_object * exp(&(step * s)));
        }
    }
    if let Some(m) = measured.last() {
        x.push(m.camera_from_object);
    }
    x
}

fn solve_chain(
    measured: &[PoseMeasurement],
    w: &Whitening,
    params: &SmoothingParams,
) -> Result<(Vec<Isometry3<f64>>, ChainReport), SmoothingError> {
    let (first, last) = (measured[0].frame, measured[measured.len() - 1].frame);
    let mut x = initial_values(first, last, measured);
    let unary: Vec<Unary> = measured
        .iter()
        .map(|m| ((m.frame - first) as usize, m.camera_from_object, m.fitness))
        .collect();
    let mut report = ChainReport {
        first_frame: first,
        last_frame: last,
        measurements: measured.len(),
        iterations: 0,
        initial_cost: cost(&x, &unary, w),
        final_cost: 0.0,
    };
    let mut current = report.initial_cost;
    let mut lambda = 1e-5;
    'outer: while report.iterations < params.max_iterations {
        report.iterations += 1;
        let (h, g) = linearise(&x, &unary, w);
        loop {
            let mut damped = h.clone();
            for i in 0..h.size() {
                damped.add(i, i, lambda * h.get(i, i).max(1e-9));
            }
            let minus_g: Vec<f64> = g.iter().map(|v| -v).collect();
            let delta = damped
                .solve(&minus_g)
                .map_err(|e| SmoothingError::Singular {
                    first_frame: first,
                    last_frame: last,
                    index: e.index,
                })?;
            let candidate: Vec<Isometry3<f64>> = x
                .iter()
                .enumerate()
                .map(|(k, xk)| xk * exp(&Tangent::from_column_slice(&delta[6 * k..6 * k + 6])))
                .collect();
            let next = cost(&candidate, &unary, w);
            if next <= current {
                let decrease = current - next;
                x = candidate;
                current = next;
                lambda = (lambda / 10.0).max(1e-12);
                if decrease <= params.relative_tolerance * current.max(f64::MIN_POSITIVE) {
                    break 'outer;
                }
                break;
            }
            lambda *= 10.0;
            if lambda > 1e8 {
                break 'outer;
            }
        }
    }
    report.final_cost = current;
    Ok((x, report))
}

/// Smooths one object's track; `measurements` in increasing frame order, `frame_period_s`
/// the time between consecutive frames.
pub fn smooth_track(
    measurements: &[PoseMeasurement],
    frame_period_s: f64,
    params: &SmoothingParams,
) -> Result<SmoothedTrack, SmoothingError> {
    check(params)?;
    if !(frame_period_s.is_finite() && frame_period_s > 0.0) {
        return Err(SmoothingError::InvalidFramePeriod(frame_period_s));
    }
    for pair in measurements.windows(2) {
        if pair[1].frame <= pair[0].frame {
            return Err(SmoothingError::FrameOrder {
                frame: pair[1].frame,
                previous: pair[0].frame,
            });
        }
    }
    for m in measurements {
        let bad = |reason: String| SmoothingError::BadMeasurement {
            frame: m.frame,
            reason,
        };
        if !(m.fitness > 0.0 && m.fitness <= 1.0) {
            return Err(bad(format!("fitness {} outside (0, 1]", m.fitness)));
        }
        let p = &m.camera_from_object;
        if !(p.translation.vector.iter().all(|v| v.is_finite())
            && p.rotation.coords.iter().all(|v| v.is_finite()))
        {
            return Err(bad("non-finite pose".into()));
        }
    }
    let w = Whitening::new(params, frame_period_s);
    let mut track = SmoothedTrack {
        poses: Vec::with_capacity(measurements.len()),
        chains: Vec::new(),
    };
    let mut start = 0;
    for end in 1..=measurements.len() {
        let split = end == measurements.len()
            || measurements[end].frame - measurements[end - 1].frame > params.max_gap_frames + 1;
        if !split {
            continue;
        }
        let chain = &measurements[start..end];
        start = end;
        if chain.len() < 3 {
            // Too short for the motion prior: the estimates stand as they are.
            track
                .poses
                .extend(chain.iter().map(|m| (m.frame, m.camera_from_object)));
            continue;
        }
        let (poses, report) = solve_chain(chain, &w, params)?;
        track.poses.extend(
            poses
                .into_iter()
                .enumerate()
                .map(|(k, p)| (chain[0].frame + k as u64, p)),
        );
        track.chains.push(report);
    }
    Ok(track)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// A smooth object motion: a drift with a turn, 30 Hz.
    fn truth(k: u64) -> Isometry3<f64> {
        let t = k as f64 / 30.0;
        Isometry3::from_parts(
            Translation3::new(0.1 * t, 0.05 * (2.0 * t).sin(), 0.6 + 0.02 * t * t),
            UnitQuaternion::from_euler_angles(0.3 * t, -0.2 * t, 0.5 * (1.5 * t).sin()),
        )
    }

    fn noisy(k: u64, rng: &mut ChaCha8Rng, sigma_m: f64, sigma_rad: f64) -> Isometry3<f64> {
        let (n_t, n_r) = (
            Normal::new(0.0, sigma_m).unwrap(),
            Normal::new(0.0, sigma_rad).unwrap(),
        );
        let d = Tangent::new(
            n_r.sample(rng),
            n_r.sample(rng),
            n_r.sample(rng),
            n_t.sample(rng),
            n_t.sample(rng),
            n_t.sample(rng),
        );
        truth(k) * exp(&d)
    }

    fn error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
        (
            (a.translation.vector - b.translation.vector).norm(),
            a.rotation.angle_to(&b.rotation),
        )
    }

    fn rms(values: &[f64]) -> f64 {
        (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt()
    }

    /// Known noise (1 mm, 0.01 rad per axis) on a smooth 3 s motion: smoothing lowers the RMS
    /// error to below 0.6× the raw one in translation and rotation (measured 0.54× / 0.46×), and a few 5 cm / 30° outliers do not leak
    /// into their neighbours.
    #[test]
    fn smoothing_lowers_the_error_of_a_noisy_track() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut measurements: Vec<PoseMeasurement> = (0..90)
            .map(|k| PoseMeasurement {
                frame: k,
                camera_from_object: noisy(k, &mut rng, 0.001, 0.01),
                fitness: 1.0,
            })
            .collect();
        for k in [20, 50, 51] {
            measurements[k].camera_from_object = truth(k as u64)
                * Isometry3::new(Vector3::new(0.05, 0.0, 0.0), Vector3::new(0.0, 0.5, 0.0));
        }
        let smoothed =
            smooth_track(&measurements, 1.0 / 30.0, &SmoothingParams::default()).unwrap();
        assert_eq!(smoothed.poses.len(), 90);
        let inliers: Vec<usize> = (0..90).filter(|k| ![20, 50, 51].contains(k)).collect();
        let raw: Vec<(f64, f64)> = inliers
            .iter()
            .map(|&k| error(&measurements[k].camera_from_object, &truth(k as u64)))
            .collect();
        let out: Vec<(f64, f64)> = inliers
            .iter()
            .map(|&k| error(&smoothed.poses[k].1, &truth(k as u64)))
            .collect();
        let (raw_t, raw_r) = (
            rms(&raw.iter().map(|e| e.0).collect::<Vec<_>>()),
            rms(&raw.iter().map(|e| e.1).collect::<Vec<_>>()),
        );
        let (out_t, out_r) = (
            rms(&out.iter().map(|e| e.0).collect::<Vec<_>>()),
            rms(&out.iter().map(|e| e.1).collect::<Vec<_>>()),
        );
        assert!(out_t < 0.6 * raw_t, "translation {out_t} vs raw {raw_t}");
        assert!(out_r < 0.6 * raw_r, "rotation {out_r} vs raw {raw_r}");
        // The outlier frames themselves come back near the truth.
        for k in [20u64, 50, 51] {
            let (t, r) = error(&smoothed.poses[k as usize].1, &truth(k));
            assert!(t < 0.003 && r < 0.03, "frame {k}: {t} m, {r} rad");
        }
        let chain = smoothed.chains[0];
        assert!(chain.final_cost < chain.initial_cost);
    }

    /// Frames without an estimate are filled from the motion prior; long gaps split chains.
    /// Exact estimates: what is left is the zero-acceleration prior's pull on a motion that
    /// accelerates (≈ 0.2 m/s²), 0.23 mm at most measured.
    #[test]
    fn gaps_are_filled_and_long_gaps_split_the_track() {
        let frames: Vec<u64> = (0..30).filter(|k| k % 3 == 0).chain(60..70).collect();
        let measurements: Vec<PoseMeasurement> = frames
            .iter()
            .map(|&k| PoseMeasurement {
                frame: k,
                camera_from_object: truth(k),
                fitness: 1.0,
            })
            .collect();
        let smoothed =
            smooth_track(&measurements, 1.0 / 30.0, &SmoothingParams::default()).unwrap();
        assert_eq!(smoothed.chains.len(), 2);
        assert_eq!(smoothed.poses.len(), 28 + 10);
        for (k, pose) in &smoothed.poses {
            let (t, r) = error(pose, &truth(*k));
            assert!(t < 5e-4 && r < 2e-3, "frame {k}: {t} m, {r} rad");
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        let m = |frame, fitness| PoseMeasurement {
            frame,
            camera_from_object: truth(frame),
            fitness,
        };
        let p = SmoothingParams::default();
        assert_eq!(
            smooth_track(&[m(1, 1.0), m(1, 1.0)], 0.1, &p),
            Err(SmoothingError::FrameOrder {
                frame: 1,
                previous: 1
            })
        );
        assert!(matches!(
            smooth_track(&[m(1, 1.5)], 0.1, &p),
            Err(SmoothingError::BadMeasurement { frame: 1, .. })
        ));
        assert_eq!(
            smooth_track(&[m(1, 1.0)], 0.0, &p),
            Err(SmoothingError::InvalidFramePeriod(0.0))
        );
        let bad = SmoothingParams { huber_k: -1.0, ..p };
        assert!(matches!(
            smooth_track(&[m(1, 1.0)], 0.1, &bad),
            Err(SmoothingError::InvalidParameter {
                name: "huber_k",
                ..
            })
        ));
    }
}
