//! Writes deterministic deformable-CPD cases and our results, for comparison with pycpd
//! (`infra/bench/reference_cpd.py`).
//!
//! ```text
//! cargo run --release -p fmimic-shared --example cpd_reference -- [OUT_DIR]   (default target/cpd_reference)
//! ```
//!
//! Each case is a directory `OUT_DIR/<case>/` holding plain text matrices, one point per line,
//! coordinates separated by spaces (`numpy.loadtxt` reads them):
//! `x.txt` the target X (N×3), `y.txt` the source Y (M×3), `ty_truth.txt` the true position of
//! every source point, `ty_rust.txt` our `T(Y)`, and `params.json` with the CPD parameters, our
//! iteration count, σ², and the median wall time of our registration over `repeats` runs.
//!
//! The shape is a bunny-like blob (an ellipsoid with two "ears" and a bump), sampled with a
//! seeded RNG; the target is a smooth bend–twist of it plus 5 mm-scale noise, in shuffled order.

use std::error::Error;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use fmimic_shared::geometry::{CpdConfig, CpdDeformableConfig, cpd_deformable};
use nalgebra::{DMatrix, Vector3};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

struct Case {
    name: &'static str,
    points: usize,
    config: CpdDeformableConfig,
    repeats: usize,
}

/// A point on the blob's surface in direction `dir` (unit vector).
fn blob_point(dir: Vector3<f64>) -> Vector3<f64> {
    let bump = |centre: Vector3<f64>, width: f64, height: f64| {
        height * (-(dir - centre.normalize()).norm_squared() / width).exp()
    };
    let r = 1.0
        + bump(Vector3::new(0.3, 0.25, 1.0), 0.05, 0.6)
        + bump(Vector3::new(-0.3, 0.25, 1.0), 0.05, 0.6)
        + bump(Vector3::new(1.0, 0.0, 0.3), 0.2, 0.25);
    let p = dir * r;
    Vector3::new(p.x, 0.7 * p.y, 0.6 * p.z)
}

/// The known smooth deformation: a bend, a shear and a twist.
fn deform(p: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(
        p.x + 0.15 * (1.2 * p.y).sin(),
        p.y + 0.1 * p.x * p.x,
        p.z + 0.12 * p.x * p.y,
    )
}

/// The target X, the source Y, and the true position of every source point.
type CaseClouds = (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>);

fn make_case(seed: u64, m: usize) -> Result<CaseClouds, Box<dyn Error>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, 1.0)?;
    let noise = Normal::new(0.0, 0.005)?;
    let source: Vec<Vector3<f64>> = (0..m)
        .map(|_| {
            let d = Vector3::new(
                normal.sample(&mut rng),
                normal.sample(&mut rng),
                normal.sample(&mut rng),
            );
            blob_point(d.normalize())
        })
        .collect();
    let truth: Vec<Vector3<f64>> = source.iter().map(deform).collect();
    let mut order: Vec<usize> = (0..m).collect();
    order.shuffle(&mut rng);
    let target: Vec<Vector3<f64>> = order
        .iter()
        .map(|&i| {
            truth[i]
                + Vector3::new(
                    noise.sample(&mut rng),
                    noise.sample(&mut rng),
                    noise.sample(&mut rng),
                )
        })
        .collect();
    let to_matrix = |v: &[Vector3<f64>]| DMatrix::from_fn(v.len(), 3, |i, k| v[i][k]);
    Ok((to_matrix(&target), to_matrix(&source), to_matrix(&truth)))
}

fn write_matrix(path: &Path, m: &DMatrix<f64>) -> Result<(), Box<dyn Error>> {
    let mut out = std::io::BufWriter::new(fs::File::create(path)?);
    for row in m.row_iter() {
        let line: Vec<String> = row.iter().map(|v| format!("{v:.17e}")).collect();
        writeln!(out, "{}", line.join(" "))?;
    }
    Ok(())
}

fn main() -> Result<(), Box<dyn Error>> {
    let out_dir = std::env::args()
        .nth(1)
        .map_or_else(|| PathBuf::from("target/cpd_reference"), PathBuf::from);
    let defaults = CpdDeformableConfig::default();
    let tight = CpdDeformableConfig {
        em: CpdConfig {
            tolerance: 1e-6,
            max_iterations: 150,
            ..CpdConfig::default()
        },
        beta: 0.7,
        lambda: 0.5,
    };
    let cases = [
        // The fixture of the Rust agreement test (`src/geometry/testdata/`).
        Case {
            name: "small_defaults",
            points: 40,
            config: defaults,
            repeats: 20,
        },
        Case {
            name: "bunny300_defaults",
            points: 300,
            config: defaults,
            repeats: 10,
        },
        Case {
            name: "bunny300_tight",
            points: 300,
            config: tight,
            repeats: 5,
        },
        Case {
            name: "bunny1000_tight",
            points: 1000,
            config: tight,
            repeats: 3,
        },
    ];
    for (seed, case) in cases.iter().enumerate() {
        let (x, y, truth) = make_case(seed as u64 + 1, case.points)?;
        let mut times_s = Vec::with_capacity(case.repeats);
        let mut result = None;
        for _ in 0..case.repeats {
            let start = Instant::now();
            result = Some(cpd_deformable(&x, &y, &case.config)?);
            times_s.push(start.elapsed().as_secs_f64());
        }
        let result = result.ok_or("no repeat ran")?;
        times_s.sort_by(f64::total_cmp);
        let median_s = times_s[times_s.len() / 2];

        let dir = out_dir.join(case.name);
        fs::create_dir_all(&dir)?;
        write_matrix(&dir.join("x.txt"), &x)?;
        write_matrix(&dir.join("y.txt"), &y)?;
        write_matrix(&dir.join("ty_truth.txt"), &truth)?;
        write_matrix(&dir.join("ty_rust.txt"), &result.registration.transformed)?;
        let params = serde_json::json!({
            "beta": case.config.beta,
            "lambda": case.config.lambda,
            "w": case.config.em.w,
            "tolerance": case.config.em.tolerance,
            "max_iterations": case.config.em.max_iterations,
            "rust_iterations": result.registration.iterations,
            "rust_sigma2": result.registration.sigma2,
            "rust_median_s": median_s,
            "repeats": case.repeats,
        });
        fs::write(
            dir.join("params.json"),
            serde_json::to_string_pretty(&params)?,
        )?;
        let err = (&result.registration.transformed - &truth)
            .row_iter()
            .map(|r| r.norm())
            .sum::<f64>()
            / case.points as f64;
        println!(
            "{:<18} M = N = {:>4}  iterations {:>3}  σ² {:.3e}  mean error vs truth {:.4}  median {:.2} ms",
            case.name,
            case.points,
            result.registration.iterations,
            result.registration.sigma2,
            err,
            median_s * 1e3
        );
    }
    println!("wrote {}", out_dir.display());
    Ok(())
}
