//! Generates the registration benchmark clouds deterministically, registers them with our
//! kernels, and writes clouds and results for `infra/bench/reference_registration.py`, which
//! runs Open3D on the same clouds.
//!
//!   cargo run --release -p fmimic-shared --example registration_reference -- DIR
//!
//! Threads: rayon's pool size is taken from `RAYON_NUM_THREADS` (all cores when unset).
//!
//! Layout of DIR (arrays are NumPy `.npy` v1.0, little-endian f64, C order):
//!   icp_{k}/target.npy, source.npy      5000×3 points (metres)
//!   icp_{k}/truth.npy                    4×4 target_from_source
//!   global_{k}/target.npy, source.npy, truth.npy   likewise
//!   params.json                          every parameter both sides use
//!   ours_threads{T}.json                 our per-case errors, fitness, RMSE and times
//!
//! ICP cases: a 5k-point object model (sampled from the mesh, no noise) as target, an
//! independent 5k-point sample with 1 mm Gaussian noise, moved by 20° about a random axis and
//! 5 cm in a random direction, as source. Global cases: both clouds noisy (1 mm), a uniformly
//! random rotation and a translation of up to 30 cm.

use std::error::Error;
use std::fs;
use std::path::Path;
use std::time::Instant;

use fmimic_shared::geometry::{
    IcpConvergence, IcpParams, KdTree3, NeighbourSearch, NormalOrientation, NormalParams,
    PointCloud, RegisterParams, RegistrationTarget, TriangleMesh, add_gaussian_noise,
    estimate_normals, global_registration, icp_point_to_plane, prepare_features, random_isometry,
};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

const POINTS: usize = 5000;
const ICP_CASES: usize = 10;
const GLOBAL_CASES: usize = 100;
const NOISE: f64 = 0.001;
const VOXEL: f64 = 0.01;
const NORMAL_RADIUS: f64 = 0.01;
const ICP_COARSE: f64 = 0.08;
const ICP_FINE: f64 = 0.01;
const ICP_MAX_ITERATIONS: usize = 50;

fn write_npy(path: &Path, rows: usize, cols: usize, values: &[f64]) -> std::io::Result<()> {
    let mut header =
        format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = Vec::with_capacity(10 + header.len() + values.len() * 8);
    bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in values {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    fs::write(path, bytes)
}

fn write_case(
    dir: &Path,
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    truth: &Isometry3<f64>,
) -> std::io::Result<()> {
    fs::create_dir_all(dir)?;
    let flat = |pts: &[Point3<f64>]| pts.iter().flat_map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>();
    write_npy(&dir.join("source.npy"), source.len(), 3, &flat(source))?;
    write_npy(&dir.join("target.npy"), target.len(), 3, &flat(target))?;
    let m = truth.to_homogeneous();
    let row_major: Vec<f64> = (0..4)
        .flat_map(|r| (0..4).map(move |c| m[(r, c)]))
        .collect();
    write_npy(&dir.join("truth.npy"), 4, 4, &row_major)
}

fn error(estimate: &Isometry3<f64>, truth: &Isometry3<f64>) -> (f64, f64) {
    let e = estimate.inverse() * truth;
    (
        e.translation.vector.norm() * 1e3,
        e.rotation.angle().to_degrees(),
    )
}

fn unit(rng: &mut impl Rng) -> Vector3<f64> {
    Vector3::new(
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
    )
    .normalize()
}

fn main() -> Result<(), Box<dyn Error>> {
    let dir = std::env::args()
        .nth(1)
        .ok_or("usage: registration_reference DIR")?;
    let dir = Path::new(&dir);
    fs::create_dir_all(dir)?;
    let threads = std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let meshes = [TriangleMesh::l_bracket(), TriangleMesh::mug()];

    // Point-to-plane ICP: two stages (coarse, fine) with Open3D's default relative criteria.
    let normal_params = NormalParams {
        search: NeighbourSearch::Hybrid {
            radius: NORMAL_RADIUS,
            max_nn: 30,
        },
        orientation: NormalOrientation::AwayFromCentroid,
    };
    let mut icp_rows = Vec::new();
    for k in 0..ICP_CASES {
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + k as u64);
        let mesh = &meshes[k % 2];
        let target = mesh.sample_surface(POINTS, &mut rng)?.points;
        let mut observed = mesh.sample_surface(POINTS, &mut rng)?.points;
        add_gaussian_noise(&mut observed, NOISE, &mut rng)?;
        let translation = unit(&mut rng) * 0.05;
        let truth = Isometry3::new(translation, unit(&mut rng) * 20f64.to_radians());
        let source: Vec<_> = observed.iter().map(|p| truth.inverse() * p).collect();
        write_case(&dir.join(format!("icp_{k}")), &source, &target, &truth)?;

        let start = Instant::now();
        let tree = KdTree3::new(&target)?;
        let normals = estimate_normals(&target, &tree, &normal_params)?.normals;
        let normals_ms = start.elapsed().as_secs_f64() * 1e3;
        let start = Instant::now();
        let registration_target =
            RegistrationTarget::new(PointCloud::with_normals(target, normals)?)?;
        let mut params = IcpParams::new(ICP_COARSE);
        params.convergence = IcpConvergence {
            max_iterations: ICP_MAX_ITERATIONS,
            ..IcpConvergence::default()
        };
        let coarse = icp_point_to_plane(
            &source,
            &registration_target,
            &Isometry3::identity(),
            &params,
        )?;
        params.max_correspondence_distance = ICP_FINE;
        let fine = icp_point_to_plane(
            &source,
            &registration_target,
            &coarse.target_from_source,
            &params,
        )?;
        let icp_ms = start.elapsed().as_secs_f64() * 1e3;
        let (mm, deg) = error(&fine.target_from_source, &truth);
        icp_rows.push(json!({
            "case": k, "translation_mm": mm, "rotation_deg": deg, "fitness": fine.fitness, "inlier_rmse": fine.inlier_rmse,
            "iterations": coarse.iterations + fine.iterations, "normals_ms": normals_ms, "icp_ms": icp_ms,
        }));
    }

    // FPFH + RANSAC global registration, then point-to-plane refinement.
    let register_params = RegisterParams::from_voxel_size(VOXEL);
    let mut global_rows = Vec::new();
    for k in 0..GLOBAL_CASES {
        let mut rng = ChaCha8Rng::seed_from_u64(2000 + k as u64);
        let mesh = &meshes[k % 2];
        let mut target = mesh.sample_surface(POINTS, &mut rng)?.points;
        let mut observed = mesh.sample_surface(POINTS, &mut rng)?.points;
        add_gaussian_noise(&mut target, NOISE, &mut rng)?;
        add_gaussian_noise(&mut observed, NOISE, &mut rng)?;
        let truth = random_isometry(0.3, &mut rng);
        let source: Vec<_> = observed.iter().map(|p| truth.inverse() * p).collect();
        write_case(&dir.join(format!("global_{k}")), &source, &target, &truth)?;

        let start = Instant::now();
        let (source_down, source_features) =
            prepare_features(&PointCloud::new(source.clone()), &register_params)?;
        let (target_down, target_features) =
            prepare_features(&PointCloud::new(target.clone()), &register_params)?;
        let features_ms = start.elapsed().as_secs_f64() * 1e3;
        let start = Instant::now();
        let global = global_registration(
            &source_down,
            &source_features,
            &target_down,
            &target_features,
            &register_params.global,
        )?;
        let global_ms = start.elapsed().as_secs_f64() * 1e3;
        let start = Instant::now();
        let tree = KdTree3::new(&target)?;
        let refine_normals = NormalParams {
            search: NeighbourSearch::Hybrid {
                radius: VOXEL,
                max_nn: 30,
            },
            ..register_params.normals
        };
        let normals = estimate_normals(&target, &tree, &refine_normals)?.normals;
        let registration_target =
            RegistrationTarget::new(PointCloud::with_normals(target, normals)?)?;
        let refined = icp_point_to_plane(
            &source,
            &registration_target,
            &global.target_from_source,
            &register_params.icp,
        )?;
        let refine_ms = start.elapsed().as_secs_f64() * 1e3;
        let (global_mm, global_deg) = error(&global.target_from_source, &truth);
        let (mm, deg) = error(&refined.target_from_source, &truth);
        global_rows.push(json!({
            "case": k, "global_translation_mm": global_mm, "global_rotation_deg": global_deg,
            "translation_mm": mm, "rotation_deg": deg, "global_fitness": global.fitness, "fitness": refined.fitness,
            "inlier_rmse": refined.inlier_rmse, "correspondences": global.correspondences,
            "ransac_iterations": global.iterations, "features_ms": features_ms, "global_ms": global_ms, "refine_ms": refine_ms,
            "downsampled_points": [source_down.len(), target_down.len()],
        }));
    }

    let params = json!({
        "points": POINTS, "noise_sigma": NOISE, "icp_cases": ICP_CASES, "global_cases": GLOBAL_CASES,
        "icp": { "normal_radius": NORMAL_RADIUS, "normal_max_nn": 30, "coarse_distance": ICP_COARSE, "fine_distance": ICP_FINE,
                 "relative_fitness": 1e-6, "relative_rmse": 1e-6, "max_iterations": ICP_MAX_ITERATIONS },
        "global": { "voxel": VOXEL, "normal_radius": 2.0 * VOXEL, "normal_max_nn": 30, "fpfh_radius": 5.0 * VOXEL, "fpfh_max_nn": 100,
                    "distance": 1.5 * VOXEL, "edge_length": 0.9, "max_iterations": 100_000, "confidence": 0.999, "mutual_filter": true,
                    "refine_normal_radius": VOXEL, "refine_distance": VOXEL, "refine_max_iterations": 60 },
    });
    fs::write(
        dir.join("params.json"),
        serde_json::to_string_pretty(&params)?,
    )?;
    let ours = json!({ "threads": threads, "icp": icp_rows, "global": global_rows });
    fs::write(
        dir.join(format!("ours_threads{threads}.json")),
        serde_json::to_string_pretty(&ours)?,
    )?;
    let ok = global_rows
        .iter()
        .filter(|r| {
            r["translation_mm"].as_f64().is_some_and(|v| v < 5.0)
                && r["rotation_deg"].as_f64().is_some_and(|v| v < 2.0)
        })
        .count();
    println!(
        "threads {threads}: global registration + ICP within 5 mm / 2°: {ok} of {GLOBAL_CASES}"
    );
    Ok(())
}
