//! Criterion benches of the geometry kernels on the seeded synthetic sets of
//! `dovsg::bench::synth` (the same data `dovsg bench kernels` and the Open3D side-by-side
//! script use): voxel downsampling (1 M points, 1 cm), DBSCAN (50 k points, eps 0.02,
//! min_points 10), 1-NN (100 k queries on 1 M points) and normals (100 k points, hybrid
//! 0.05 m / 30). Each bench checks its known answer once before timing.

use criterion::{Criterion, criterion_group, criterion_main};
use dovsg::bench::synth;
use dovsg::geometry::dbscan::dbscan;
use dovsg::geometry::kdtree::KdTree;
use dovsg::geometry::normals::estimate_normals_with_tree;
use dovsg::geometry::voxel::voxel_downsample;
use std::hint::black_box;
use std::time::Duration;

const SEED: u64 = 2024;

fn voxel(c: &mut Criterion) {
    let cloud = synth::room_scan(SEED, synth::VOXEL_POINTS);
    let once = voxel_downsample(&cloud, 0.01).expect("in range");
    assert!(
        once.len() > 100_000 && once.len() < cloud.len(),
        "{}",
        once.len()
    );
    let mut g = c.benchmark_group("voxel");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    g.bench_function("downsample_1M_1cm", |b| {
        b.iter(|| voxel_downsample(black_box(&cloud), 0.01).expect("in range"))
    });
    g.finish();
}

fn cluster(c: &mut Criterion) {
    let (pts, _) = synth::dbscan_scene(SEED + 10, synth::DBSCAN_POINTS);
    let once = dbscan(&pts, 0.02, 10).expect("valid parameters");
    assert_eq!(once.n_clusters, synth::DBSCAN_OBJECTS);
    let mut g = c.benchmark_group("dbscan");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    g.bench_function("50k_eps0.02_min10", |b| {
        b.iter(|| dbscan(black_box(&pts), 0.02, 10).expect("valid parameters"))
    });
    g.finish();
}

fn nearest(c: &mut Criterion) {
    let (base, queries) = synth::knn_sets(SEED + 20, synth::KNN_BASE, synth::KNN_QUERIES);
    let tree = KdTree::new(&base).expect("fits");
    // Known answer: the batch finds each query's nearest point (checked by single searches
    // on every 100th query; a different index must be an exact distance tie), and queries
    // lie near the scanned surfaces.
    let batch = tree.nearest_batch(&queries);
    for (q, b) in queries.iter().zip(&batch).step_by(100) {
        let (b, one) = (b.expect("finite"), tree.nearest(q).expect("finite"));
        assert!(b.index == one.index || b.dist_sq == one.dist_sq);
    }
    let mean = batch.iter().flatten().map(|n| n.distance()).sum::<f64>() / queries.len() as f64;
    assert!(mean < 0.01, "mean nearest distance {mean}");

    let mut g = c.benchmark_group("knn");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    g.bench_function("build_1M", |b| {
        b.iter(|| KdTree::new(black_box(&base)).expect("fits"))
    });
    g.bench_function("nearest_100k_on_1M", |b| {
        b.iter(|| tree.nearest_batch(black_box(&queries)))
    });
    g.finish();
}

fn normals(c: &mut Criterion) {
    let (pts, truth) = synth::normals_scene(SEED + 30, synth::NORMALS_POINTS);
    let tree = KdTree::new(&pts).expect("fits");
    let once = estimate_normals_with_tree(&tree, 0.05, 30).expect("valid parameters");
    let good = once
        .iter()
        .zip(&truth)
        .filter(|(n, t)| n.dot(t).abs() > 0.9)
        .count();
    assert!(good as f64 > 0.9 * pts.len() as f64, "{good}");
    let mut g = c.benchmark_group("normals");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    g.bench_function("hybrid_100k_r0.05_nn30", |b| {
        b.iter(|| {
            let tree = KdTree::new(black_box(&pts)).expect("fits");
            estimate_normals_with_tree(&tree, 0.05, 30).expect("valid parameters")
        })
    });
    g.finish();
}

criterion_group!(benches, voxel, cluster, nearest, normals);
criterion_main!(benches);
