//! Criterion benchmarks of the keypoint-transfer, trajectory and camera kernels.
//!
//! ```text
//! cargo bench -p fmimic-shared --bench kernels
//! ```

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fmimic_shared::geometry::{
    BackProjectionOptions, BestBuddiesConfig, CpdConfig, CpdDeformableConfig, CpdRigidConfig,
    DepthImage, FeatureDistance, InstanceMask, OtsuConfig, PinholeIntrinsics, SquishEConfig,
    StampedPose, average_poses, back_project_depth, best_buddies, cpd_deformable, cpd_rigid, otsu,
    squish_e,
};
use nalgebra::{DMatrix, Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn rng() -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(42)
}

fn bench_otsu(c: &mut Criterion) {
    let mut r = rng();
    // 32³ voxel similarities, bimodal.
    let scores: Vec<f64> = (0..32 * 32 * 32)
        .map(|i| {
            if i % 5 == 0 {
                r.random_range(0.6..0.95)
            } else {
                r.random_range(-0.2..0.4)
            }
        })
        .collect();
    c.bench_function("otsu 32768 scores 256 bins", |b| {
        b.iter(|| otsu(black_box(&scores), &OtsuConfig::default()).expect("split"))
    });
}

fn bench_best_buddies(c: &mut Criterion) {
    let mut r = rng();
    let reference = DMatrix::from_fn(1000, 64, |_, _| r.random_range(-1.0..1.0));
    let target = DMatrix::from_fn(1000, 64, |_, _| r.random_range(-1.0..1.0));
    let mut group = c.benchmark_group("best buddies 1000x1000 dim 64 cosine");
    for d_t in [0.0, 0.3] {
        let config = BestBuddiesConfig {
            neighbourhood_d_t: d_t,
            distance: FeatureDistance::Cosine,
        };
        group.bench_function(format!("d_t = {d_t}"), |b| {
            b.iter(|| {
                best_buddies(black_box(&reference), black_box(&target), &config).expect("matches")
            })
        });
    }
    group.finish();
}

fn cloud(r: &mut ChaCha8Rng, n: usize) -> DMatrix<f64> {
    DMatrix::from_fn(n, 3, |_, k| r.random_range(-1.0..1.0) * [1.0, 0.7, 0.4][k])
}

fn bench_cpd(c: &mut Criterion) {
    let mut r = rng();
    let y = cloud(&mut r, 500);
    let truth = Isometry3::new(Vector3::new(0.1, -0.05, 0.2), Vector3::new(0.1, 0.2, 0.3));
    let x = DMatrix::from_fn(500, 3, |i, k| {
        let p = truth * nalgebra::Point3::new(y[(i, 0)], y[(i, 1)], y[(i, 2)]);
        p[k]
    });
    let em = CpdConfig {
        tolerance: 1e-6,
        max_iterations: 50,
        ..CpdConfig::default()
    };
    let mut group = c.benchmark_group("cpd 500x500 (≤ 50 iterations)");
    group.sample_size(10);
    group.bench_function("rigid", |b| {
        b.iter(|| {
            cpd_rigid(
                black_box(&x),
                black_box(&y),
                &CpdRigidConfig {
                    em,
                    estimate_scale: true,
                },
            )
            .expect("rigid")
        })
    });
    let bent = DMatrix::from_fn(500, 3, |i, k| {
        y[(i, k)] + [0.1 * (1.5 * y[(i, 1)]).sin(), 0.08 * y[(i, 0)].powi(2), 0.0][k]
    });
    let config = CpdDeformableConfig {
        em,
        beta: 0.8,
        lambda: 0.5,
    };
    group.bench_function("deformable", |b| {
        b.iter(|| cpd_deformable(black_box(&bent), black_box(&y), &config).expect("deformable"))
    });
    group.finish();
}

fn bench_squish_e(c: &mut Criterion) {
    let mut r = rng();
    let mut pose = Isometry3::identity();
    let trajectory: Vec<StampedPose> = (0..3000)
        .map(|i| {
            pose *= Isometry3::new(
                Vector3::new(
                    r.random_range(-0.002..0.004),
                    r.random_range(-0.002..0.002),
                    r.random_range(-0.002..0.002),
                ),
                Vector3::new(
                    r.random_range(-0.01..0.01),
                    r.random_range(-0.01..0.01),
                    r.random_range(-0.01..0.01),
                ),
            );
            StampedPose {
                time_s: i as f64 / 30.0,
                pose,
            }
        })
        .collect();
    let mut group = c.benchmark_group("squish-e 3000 poses");
    group.bench_function("λ = 10", |b| {
        b.iter(|| squish_e(black_box(&trajectory), &SquishEConfig::ratio(10.0, 0.1)).expect("λ"))
    });
    group.bench_function("μ = 5 mm", |b| {
        b.iter(|| {
            squish_e(
                black_box(&trajectory),
                &SquishEConfig::error_bound(0.005, 0.1),
            )
            .expect("μ")
        })
    });
    group.finish();
}

fn bench_back_projection(c: &mut Criterion) {
    let intrinsics =
        PinholeIntrinsics::new(615.0, 615.0, 320.0, 240.0, 640, 480).expect("intrinsics");
    let mut r = rng();
    let depth_mm: Vec<u16> = (0..640 * 480)
        .map(|_| {
            if r.random_bool(0.05) {
                0
            } else {
                r.random_range(400..2000)
            }
        })
        .collect();
    let labels: Vec<u16> = (0..640 * 480)
        .map(|i| u16::from((i % 640) > 200 && (i % 640) < 400))
        .collect();
    let mut group = c.benchmark_group("back-projection 640x480 u16 mm");
    group.bench_function("full", |b| {
        b.iter(|| {
            back_project_depth(
                &intrinsics,
                DepthImage::Millimetres(black_box(&depth_mm)),
                &BackProjectionOptions::default(),
            )
            .expect("points")
        })
    });
    let masked = BackProjectionOptions {
        stride: 1,
        mask: Some(InstanceMask {
            labels: &labels,
            label: 1,
        }),
    };
    group.bench_function("instance mask", |b| {
        b.iter(|| {
            back_project_depth(
                &intrinsics,
                DepthImage::Millimetres(black_box(&depth_mm)),
                &masked,
            )
            .expect("points")
        })
    });
    let strided = BackProjectionOptions {
        stride: 4,
        mask: None,
    };
    group.bench_function("stride 4", |b| {
        b.iter(|| {
            back_project_depth(
                &intrinsics,
                DepthImage::Millimetres(black_box(&depth_mm)),
                &strided,
            )
            .expect("points")
        })
    });
    group.finish();
}

fn bench_pose_average(c: &mut Criterion) {
    let mut r = rng();
    let poses: Vec<Isometry3<f64>> = (0..500)
        .map(|_| {
            Isometry3::new(
                Vector3::from_fn(|_, _| r.random_range(-0.01..0.01)),
                Vector3::new(0.3, 0.2, 0.1) + Vector3::from_fn(|_, _| r.random_range(-0.05..0.05)),
            )
        })
        .collect();
    let weights: Vec<f64> = (0..500).map(|_| r.random_range(0.1..1.0)).collect();
    c.bench_function("pose average 500 weighted (Markley)", |b| {
        b.iter(|| average_poses(black_box(&poses), Some(&weights)).expect("mean"))
    });
}

criterion_group!(
    kernels,
    bench_otsu,
    bench_best_buddies,
    bench_cpd,
    bench_squish_e,
    bench_back_projection,
    bench_pose_average
);
criterion_main!(kernels);
