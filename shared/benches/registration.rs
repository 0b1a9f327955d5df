//! Registration kernels on a 5k-point cloud sampled from the L-bracket mesh (1 mm noise).
//!
//!   cargo bench -p fmimic-shared --bench registration
//!   RAYON_NUM_THREADS=1 cargo bench -p fmimic-shared --bench registration   (single thread)

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fmimic_shared::geometry::{
    FeatureMatcher, FpfhParams, IcpConvergence, IcpParams, KdTree3, NeighbourSearch,
    NormalOrientation, NormalParams, PointCloud, RegisterParams, RegistrationTarget, TriangleMesh,
    add_gaussian_noise, compute_fpfh, estimate_normals, global_registration, icp_point_to_plane,
    icp_point_to_point, match_features, prepare_features, random_isometry, voxel_downsample,
};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn cloud(seed: u64) -> Vec<Point3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pts = TriangleMesh::l_bracket()
        .sample_surface(5000, &mut rng)
        .expect("valid mesh")
        .points;
    add_gaussian_noise(&mut pts, 0.001, &mut rng).expect("valid sigma");
    pts
}

fn normal_params(radius: f64) -> NormalParams {
    NormalParams {
        search: NeighbourSearch::Hybrid { radius, max_nn: 30 },
        orientation: NormalOrientation::AwayFromCentroid,
    }
}

fn kernels(c: &mut Criterion) {
    let target = cloud(1);
    let tree = KdTree3::new(&target).expect("finite points");
    let queries = cloud(2);

    c.bench_function("kdtree build 5k", |b| {
        b.iter(|| KdTree3::new(black_box(&target)).expect("finite points"))
    });
    c.bench_function("kdtree nearest 5k queries", |b| {
        b.iter(|| {
            queries
                .iter()
                .map(|q| tree.nearest(q).distance_sq)
                .sum::<f64>()
        })
    });
    c.bench_function("kdtree knn30 5k queries", |b| {
        b.iter(|| queries.iter().map(|q| tree.knn(q, 30).len()).sum::<usize>())
    });
    c.bench_function("kdtree radius 1cm 5k queries", |b| {
        b.iter(|| {
            queries
                .iter()
                .map(|q| tree.within(q, 0.01).len())
                .sum::<usize>()
        })
    });
    let full = PointCloud::new(target.clone());
    c.bench_function("voxel downsample 5k @ 5 mm", |b| {
        b.iter(|| voxel_downsample(black_box(&full), 0.005).expect("valid"))
    });
    c.bench_function("normals 5k hybrid 1cm/30", |b| {
        b.iter(|| estimate_normals(black_box(&target), &tree, &normal_params(0.01)).expect("valid"))
    });

    let normals = estimate_normals(&target, &tree, &normal_params(0.01))
        .expect("valid")
        .normals;
    let registration_target = RegistrationTarget::new(
        PointCloud::with_normals(target.clone(), normals).expect("same length"),
    )
    .expect("valid");
    let truth = Isometry3::new(
        Vector3::new(0.01, -0.005, 0.008),
        Vector3::new(0.05, -0.04, 0.08),
    );
    let source: Vec<_> = queries.iter().map(|p| truth.inverse() * p).collect();
    // A fixed 10 iterations, so both variants do the same work.
    let params = IcpParams {
        convergence: IcpConvergence {
            relative_fitness: 0.0,
            relative_rmse: 0.0,
            max_iterations: 10,
            ..IcpConvergence::default()
        },
        ..IcpParams::new(0.03)
    };
    c.bench_function("icp point-to-point 5k, 10 iterations", |b| {
        b.iter(|| {
            icp_point_to_point(
                black_box(&source),
                &registration_target,
                &Isometry3::identity(),
                &params,
            )
            .expect("converges")
        })
    });
    c.bench_function("icp point-to-plane 5k, 10 iterations", |b| {
        b.iter(|| {
            icp_point_to_plane(
                black_box(&source),
                &registration_target,
                &Isometry3::identity(),
                &params,
            )
            .expect("converges")
        })
    });

    let register = RegisterParams::from_voxel_size(0.01);
    let down = voxel_downsample(&PointCloud::new(target.clone()), 0.01).expect("valid");
    let down_tree = KdTree3::new(&down.points).expect("finite");
    let down_normals = estimate_normals(&down.points, &down_tree, &register.normals)
        .expect("valid")
        .normals;
    let down = PointCloud::with_normals(down.points, down_normals).expect("same length");
    let fpfh = FpfhParams {
        radius: 0.05,
        max_neighbours: 100,
    };
    c.bench_function(&format!("fpfh {} points r 5cm", down.len()), |b| {
        b.iter(|| compute_fpfh(black_box(&down), &down_tree, &fpfh).expect("valid"))
    });

    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let source_from_target = random_isometry(0.3, &mut rng);
    let moved = PointCloud::new(queries.iter().map(|p| source_from_target * p).collect());
    let (source_down, source_features) = prepare_features(&moved, &register).expect("valid");
    let (target_down, target_features) =
        prepare_features(&PointCloud::new(target.clone()), &register).expect("valid");
    for matcher in [FeatureMatcher::BruteForce, FeatureMatcher::KdTree] {
        c.bench_function(
            &format!(
                "feature matching {matcher:?} {}x{}",
                source_features.len(),
                target_features.len()
            ),
            |b| {
                b.iter(|| {
                    match_features(black_box(&source_features), &target_features, matcher)
                        .expect("valid")
                })
            },
        );
    }
    c.bench_function("global registration (RANSAC, mutual filter)", |b| {
        b.iter(|| {
            global_registration(
                &source_down,
                &source_features,
                &target_down,
                &target_features,
                &register.global,
            )
            .expect("consensus")
        })
    });
    c.bench_function("prepare features 5k (downsample, normals, FPFH)", |b| {
        b.iter(|| prepare_features(black_box(&moved), &register).expect("valid"))
    });
}

criterion_group!(benches, kernels);
criterion_main!(benches);
