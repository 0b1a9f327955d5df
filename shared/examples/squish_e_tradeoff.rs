//! Compression ratio vs synchronized error of SQUISH-E on a synthetic, human-like
//! reach–grasp–lift–place–retreat hand trajectory at 30 Hz with pose-estimation noise.
//!
//! ```text
//! cargo run --release -p fmimic-shared --example squish_e_tradeoff
//! ```
//!
//! Prints one table row per λ (SQUISH-E(λ)) and per μ (SQUISH-E(μ)): poses kept, compression
//! ratio, max / mean pose SED (metres, `L` = 0.1 m per radian), max position SED (mm) and max
//! rotation deviation (degrees) against the original trajectory.

use std::error::Error;

use fmimic_shared::geometry::{SquishEConfig, StampedPose, interpolate, rotation_angle, squish_e};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const RATE_HZ: f64 = 30.0;
const ROTATION_LENGTH_M: f64 = 0.1;

/// One phase: move from the previous key pose to `to` in `duration_s` with a minimum-jerk
/// profile, plus a lateral arc of `arc_m` (sinusoidal bump along `arc_dir`).
struct Phase {
    duration_s: f64,
    to_position: [f64; 3],
    to_rotation_rpy: [f64; 3],
    arc_m: f64,
}

fn minimum_jerk(tau: f64) -> f64 {
    tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau)
}

fn key_pose(position: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(position[0], position[1], position[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

fn trajectory(seed: u64) -> Result<Vec<StampedPose>, Box<dyn Error>> {
    let start = key_pose([0.40, -0.25, 0.30], [3.1, 0.0, 0.0]);
    let phases = [
        // reach above the cup, turning the hand
        Phase {
            duration_s: 1.5,
            to_position: [0.62, 0.08, 0.16],
            to_rotation_rpy: [3.0, 0.2, 0.9],
            arc_m: 0.05,
        },
        // approach down and close the grasp
        Phase {
            duration_s: 0.8,
            to_position: [0.62, 0.10, 0.06],
            to_rotation_rpy: [3.0, 0.2, 1.0],
            arc_m: 0.0,
        },
        Phase {
            duration_s: 0.5,
            to_position: [0.62, 0.10, 0.06],
            to_rotation_rpy: [3.0, 0.2, 1.0],
            arc_m: 0.0,
        },
        // lift
        Phase {
            duration_s: 1.0,
            to_position: [0.60, 0.10, 0.26],
            to_rotation_rpy: [3.1, 0.1, 1.0],
            arc_m: 0.0,
        },
        // transport on an arc and turn
        Phase {
            duration_s: 2.0,
            to_position: [0.30, 0.32, 0.24],
            to_rotation_rpy: [3.1, -0.1, 2.4],
            arc_m: 0.08,
        },
        // place and release
        Phase {
            duration_s: 1.0,
            to_position: [0.30, 0.32, 0.07],
            to_rotation_rpy: [3.1, -0.1, 2.4],
            arc_m: 0.0,
        },
        Phase {
            duration_s: 0.5,
            to_position: [0.30, 0.32, 0.07],
            to_rotation_rpy: [3.1, -0.1, 2.4],
            arc_m: 0.0,
        },
        // retreat
        Phase {
            duration_s: 1.0,
            to_position: [0.28, 0.30, 0.25],
            to_rotation_rpy: [3.1, 0.0, 2.0],
            arc_m: 0.02,
        },
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let position_noise_m = Normal::new(0.0, 0.0015)?;
    let rotation_noise_rad = Normal::new(0.0, 0.01)?;
    let mut out = Vec::new();
    let mut from = start;
    let mut t0_s = 0.0;
    for phase in &phases {
        let to = key_pose(phase.to_position, phase.to_rotation_rpy);
        let samples = (phase.duration_s * RATE_HZ).round() as usize;
        let chord = to.translation.vector - from.translation.vector;
        let arc_dir = chord
            .cross(&Vector3::z())
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::z);
        for k in 0..samples {
            let tau = k as f64 / samples as f64;
            let s = minimum_jerk(tau);
            let mut pose = interpolate(&from, &to, s);
            pose.translation.vector += arc_dir * phase.arc_m * (std::f64::consts::PI * s).sin();
            pose.translation.vector += Vector3::from_fn(|_, _| position_noise_m.sample(&mut rng));
            pose.rotation = UnitQuaternion::from_scaled_axis(Vector3::from_fn(|_, _| {
                rotation_noise_rad.sample(&mut rng)
            })) * pose.rotation;
            out.push(StampedPose {
                time_s: t0_s + phase.duration_s * tau,
                pose,
            });
        }
        from = to;
        t0_s += phase.duration_s;
    }
    out.push(StampedPose {
        time_s: t0_s,
        pose: from,
    });
    Ok(out)
}

struct Errors {
    max_pose_sed_m: f64,
    mean_pose_sed_m: f64,
    max_position_mm: f64,
    max_rotation_deg: f64,
}

fn errors(t: &[StampedPose], kept: &[usize]) -> Errors {
    let mut e = Errors {
        max_pose_sed_m: 0.0,
        mean_pose_sed_m: 0.0,
        max_position_mm: 0.0,
        max_rotation_deg: 0.0,
    };
    for w in kept.windows(2) {
        let (a, b) = (&t[w[0]], &t[w[1]]);
        for p in &t[w[0] + 1..w[1]] {
            let expected = interpolate(
                &a.pose,
                &b.pose,
                (p.time_s - a.time_s) / (b.time_s - a.time_s),
            );
            let position_m = (p.pose.translation.vector - expected.translation.vector).norm();
            let rotation_rad = rotation_angle(&expected, &p.pose);
            let sed = position_m + ROTATION_LENGTH_M * rotation_rad;
            e.max_pose_sed_m = e.max_pose_sed_m.max(sed);
            e.mean_pose_sed_m += sed / t.len() as f64;
            e.max_position_mm = e.max_position_mm.max(position_m * 1e3);
            e.max_rotation_deg = e.max_rotation_deg.max(rotation_rad.to_degrees());
        }
    }
    e
}

fn main() -> Result<(), Box<dyn Error>> {
    let t = trajectory(7)?;
    let duration_s = t.last().map_or(0.0, |p| p.time_s);
    println!(
        "trajectory: {} poses at {RATE_HZ} Hz over {duration_s:.1} s; L = {ROTATION_LENGTH_M} m/rad",
        t.len()
    );
    println!(
        "| variant | parameter | kept | ratio | max pose SED (mm) | mean pose SED (mm) | max position SED (mm) | max rotation dev (°) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let mut rows: Vec<(String, SquishEConfig)> = [2.0, 3.0, 5.0, 10.0, 20.0, 40.0]
        .iter()
        .map(|&lambda| {
            (
                format!("SQUISH-E(λ) | λ = {lambda}"),
                SquishEConfig::ratio(lambda, ROTATION_LENGTH_M),
            )
        })
        .collect();
    rows.extend([0.002, 0.005, 0.01, 0.02, 0.04].iter().map(|&mu| {
        (
            format!("SQUISH-E(μ) | μ = {} mm", mu * 1e3),
            SquishEConfig::error_bound(mu, ROTATION_LENGTH_M),
        )
    }));
    for (label, config) in rows {
        let kept = squish_e(&t, &config)?;
        let e = errors(&t, &kept);
        println!(
            "| {label} | {} | {:.1} | {:.1} | {:.2} | {:.1} | {:.2} |",
            kept.len(),
            t.len() as f64 / kept.len() as f64,
            e.max_pose_sed_m * 1e3,
            e.mean_pose_sed_m * 1e3,
            e.max_position_mm,
            e.max_rotation_deg
        );
    }
    Ok(())
}
