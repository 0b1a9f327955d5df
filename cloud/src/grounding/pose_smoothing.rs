//! Smoothing of an object pose track ξ_O (after interaction estimation's frame-to-frame ICP):
//! a factor graph over the poses X_k of consecutive frames, solved by Levenberg–Marquardt on
//! SE(3) with the right perturbation X ← X · Exp(δ) (tangent `[ω; v]`, as GTSAM's Pose3).
//!
//! - Unary factors, one per ICP estimate Z_k: r = Log(Z_k⁻¹ X_k), whitened by σ / fitness
//!   (a poorly supported ICP pose counts less), under a Huber loss on the whitened norm, so
//!   that a frame where ICP slipped does not drag its neighbours.
//! - Motion prior (zero acceleration, i.e. constant velocity): for each three consecutive
//!   frames, with Δ_a = X_{k−1}⁻¹ X_k and Δ_b = X_k⁻¹ X_{k+1}, r = Log(Δ_a⁻¹ Δ_b), whitened by
//!   the acceleration σ × dt².
//!
//! The cost Σ ρ_Huber(‖r_unary‖) + Σ ½‖r_motion‖² is exactly what GTSAM minimises for
//! `PriorFactorPose3` with a robust Huber noise model plus a three-pose custom factor
//! (`infra/bench/reference_smoothing.py` checks that). A track is cut into chains at gaps
//! longer than `max_gap_frames`; frames inside a chain without an estimate (occluded, or
//! skipped by the tracker) get poses from the motion prior.

use nalgebra::{Isometry3, Matrix6, Vector6};
use thiserror::Error;

use super::banded_cholesky::BandMatrix;
use super::se3::{Tangent, adjoint, exp, log, right_jacobian_inverse};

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

/// Whitening of the two factor kinds: 1/σ per tangent component.
#[derive(Debug, Clone, Copy)]
struct Whitening {
    unary: Vector6<f64>,
    motion: Vector6<f64>,
    huber_k: f64,
}

impl Whitening {
    fn new(params: &SmoothingParams, dt: f64) -> Self {
        let r = 1.0 / params.prior_sigma_rad;
        let t = 1.0 / params.prior_sigma_m;
        let a = 1.0 / (params.angular_acceleration_sigma_rad_s2 * dt * dt);
        let l = 1.0 / (params.acceleration_sigma_m_s2 * dt * dt);
        Self {
            unary: Vector6::new(r, r, r, t, t, t),
            motion: Vector6::new(a, a, a, l, l, l),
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

/// The unary factors of a chain: (variable index, Z, whitening = 1/σ · fitness).
type Unary = (usize, Isometry3<f64>, Vector6<f64>);

fn motion_residual(x: &[Isometry3<f64>], k: usize) -> (Tangent, Isometry3<f64>, Isometry3<f64>) {
    let da = x[k - 1].inverse() * x[k];
    let db = x[k].inverse() * x[k + 1];
    let e = da.inverse() * db;
    (log(&e), e, db)
}

fn cost(x: &[Isometry3<f64>], unary: &[Unary], w: &Whitening) -> f64 {
    let mut c = 0.0;
    for (k, z, wk) in unary {
        let r = log(&(z.inverse() * x[*k])).component_mul(wk);
        c += huber(r.norm(), w.huber_k).0;
    }
    for k in 1..x.len().saturating_sub(1) {
        c += 0.5
            * motion_residual(x, k)
                .0
                .component_mul(&w.motion)
                .norm_squared();
    }
    c
}

/// Adds wᵀ-weighted Jacobian products of one factor to the normal equations.
fn accumulate(
    h: &mut BandMatrix,
    g: &mut [f64],
    blocks: &[(usize, Matrix6<f64>)],
    r: &Tangent,
    weight: f64,
) {
    for (vi, ji) in blocks {
        let jt_r = ji.transpose() * r * weight;
        for a in 0..6 {
            g[6 * vi + a] += jt_r[a];
        }
        for (vj, jj) in blocks {
            if vj > vi {
                continue;
            }
            let block = ji.transpose() * jj * weight;
            for a in 0..6 {
                for b in 0..6 {
                    h.add(6 * vi + a, 6 * vj + b, block[(a, b)]);
                }
            }
        }
    }
}

/// Gauss–Newton normal equations (IRLS weights for the Huber factors) at x.
fn linearise(x: &[Isometry3<f64>], unary: &[Unary], w: &Whitening) -> (BandMatrix, Vec<f64>) {
    let n = x.len();
    let mut h = BandMatrix::zeros(6 * n, 17);
    let mut g = vec![0.0; 6 * n];
    for (k, z, wk) in unary {
        let r = log(&(z.inverse() * x[*k]));
        let whiten = Matrix6::from_diagonal(wk);
        let rw = r.component_mul(wk);
        let (_, weight) = huber(rw.norm(), w.huber_k);
        let j = whiten * right_jacobian_inverse(&r);
        accumulate(&mut h, &mut g, &[(*k, j)], &rw, weight);
    }
    let whiten = Matrix6::from_diagonal(&w.motion);
    for k in 1..n.saturating_sub(1) {
        let (r, e, db) = motion_residual(x, k);
        let jr = whiten * right_jacobian_inverse(&r);
        let ad_db = adjoint(&db.inverse());
        let blocks = [
            (k - 1, jr * ad_db),
            (k, -(jr * (adjoint(&e.inverse()) + ad_db))),
            (k + 1, jr),
        ];
        accumulate(&mut h, &mut g, &blocks, &r.component_mul(&w.motion), 1.0);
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
        .map(|m| {
            (
                (m.frame - first) as usize,
                m.camera_from_object,
                w.unary * m.fitness,
            )
        })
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
    /// error to below 0.6× the raw one in translation and rotation (measured 0.53× / 0.44×), and a few 5 cm / 30° outliers do not leak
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
