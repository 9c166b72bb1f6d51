//! DBSCAN clustering over the k-d tree, the adaptive eps of DovSG (a percentile of every
//! point's k-NN distance) and the denoising step the mapping pipeline runs on each detection's
//! back-projected points: keep the largest cluster, or everything when it is tiny.
//!
//! Clusters follow Open3D's `cluster_dbscan` exactly: a point is core when its eps-ball (itself
//! included, distance strictly below eps) holds at least `min_points` points; clusters grow
//! from seeds in index order, so a border point belongs to the earliest cluster reaching it.

use super::GeometryError;
use super::kdtree::{KdTree, dist_sq_f64};
use super::math::Point3;
use crate::config::DbscanConfig;

/// Label of a point that belongs to no cluster.
pub const NOISE: i32 = -1;
const UNVISITED: i32 = -2;
/// Smallest eps `denoise` uses, metres.
const MIN_EPS_M: f64 = 1e-9;

/// Labels of a clustering: `NOISE` or a cluster id in `0..n_clusters`, numbered by the index
/// of the first core point of each cluster.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Clustering {
    pub labels: Vec<i32>,
    pub n_clusters: usize,
}

impl Clustering {
    /// Points per cluster, by cluster id.
    pub fn cluster_sizes(&self) -> Vec<usize> {
        let mut sizes = vec![0usize; self.n_clusters];
        for &l in &self.labels {
            if l >= 0 {
                sizes[l as usize] += 1;
            }
        }
        sizes
    }

    /// Number of noise points.
    pub fn n_noise(&self) -> usize {
        self.labels.iter().filter(|&&l| l == NOISE).count()
    }

    /// The cluster with most points (lowest id on ties) and its size; `None` without clusters.
    pub fn largest(&self) -> Option<(i32, usize)> {
        let sizes = self.cluster_sizes();
        let (mut best, mut best_size) = (None, 0);
        for (i, &s) in sizes.iter().enumerate() {
            if best.is_none() || s > best_size {
                best = Some(i as i32);
                best_size = s;
            }
        }
        best.map(|b| (b, best_size))
    }

    /// Indices of the points of cluster `label`, ascending.
    pub fn members(&self, label: i32) -> Vec<usize> {
        (0..self.labels.len())
            .filter(|&i| self.labels[i] == label)
            .collect()
    }
}

/// DBSCAN of `points` with radius `eps` metres and `min_points` (the point itself included).
/// Non-finite points are noise.
pub fn dbscan(points: &[Point3], eps: f64, min_points: usize) -> Result<Clustering, GeometryError> {
    let tree = KdTree::new(points)?;
    dbscan_with_tree(&tree, eps, min_points)
}

/// [`dbscan`] on a prebuilt tree. Every neighbourhood is searched once and kept in one flat
/// array; the growth then only walks those arrays.
pub fn dbscan_with_tree(
    tree: &KdTree<'_>,
    eps: f64,
    min_points: usize,
) -> Result<Clustering, GeometryError> {
    super::check_positive("dbscan.eps", eps)?;
    super::check_at_least("dbscan.min_points", min_points, 1)?;
    let points = tree.points();
    let n = points.len();
    // Every neighbourhood, searched once (grouped queries, see `neighbourhoods`).
    let nb = tree.radius_neighbourhoods(eps);
    let is_core = |i: usize| nb.len_of(i) >= min_points;
    let mut labels = vec![UNVISITED; n];
    let mut n_clusters = 0usize;
    let mut stack: Vec<u32> = Vec::new();
    for seed in 0..n {
        if labels[seed] != UNVISITED {
            continue;
        }
        if !is_core(seed) {
            labels[seed] = NOISE;
            continue;
        }
        let label = n_clusters as i32;
        n_clusters += 1;
        labels[seed] = label;
        stack.push(seed as u32);
        while let Some(p) = stack.pop() {
            let p = p as usize;
            for &q in nb.of(p) {
                let q = q as usize;
                match labels[q] {
                    UNVISITED => {
                        labels[q] = label;
                        if is_core(q) {
                            stack.push(q as u32);
                        }
                    }
                    // Noise seen earlier is a border point of this cluster (never core).
                    NOISE => labels[q] = label,
                    _ => {}
                }
            }
        }
    }
    Ok(Clustering { labels, n_clusters })
}

/// DovSG's adaptive eps: the `percentile` (fraction in (0, 1], linear interpolation as numpy)
/// of every finite point's distance to its `k`-th nearest other point. `None` when there are
/// at most `k` finite points.
pub fn adaptive_eps(tree: &KdTree<'_>, k: usize, percentile: f64) -> Option<f64> {
    if k == 0 || tree.len() <= k || !(percentile > 0.0 && percentile <= 1.0) {
        return None;
    }
    let points = tree.points();
    let mut dists = Vec::with_capacity(tree.len());
    // k + 1 nearest: the point itself (or a coincident twin) is one of them.
    tree.for_each_hybrid_neighbourhood(f64::INFINITY, k + 1, |i, nbrs| {
        let far = nbrs
            .iter()
            .map(|&j| dist_sq_f64(&points[i], &points[j as usize]))
            .fold(0.0, f64::max);
        dists.push(far.sqrt());
    });
    percentile_linear(&mut dists, percentile)
}

/// [`adaptive_eps`] estimated from `max_samples` points picked by the golden-ratio sequence
/// (deterministic, and free of the aliasing a fixed stride has on grid-ordered points; their
/// neighbours are still searched among all points). The percentile of a distance distribution
/// is a statistic: a few thousand samples pin it to well under a millimetre, and the full
/// k-NN pass over a 20 000-point table top would cost more than its clustering.
pub fn adaptive_eps_sampled(
    tree: &KdTree<'_>,
    k: usize,
    percentile: f64,
    max_samples: usize,
) -> Option<f64> {
    let n = tree.len();
    if max_samples == 0 || n <= max_samples {
        return adaptive_eps(tree, k, percentile);
    }
    if k == 0 || n <= k || !(percentile > 0.0 && percentile <= 1.0) {
        return None;
    }
    let points = tree.points();
    let mut dists = Vec::with_capacity(max_samples);
    let mut nbrs = Vec::with_capacity(k + 1);
    const GOLDEN: f64 = 0.618_033_988_749_894_8;
    for s in 0..max_samples {
        let i = (((s as f64 * GOLDEN).fract()) * n as f64) as usize;
        let i = i.min(n - 1);
        if !super::is_finite_point(&points[i]) {
            continue;
        }
        tree.knn_into(&points[i], k + 1, &mut nbrs);
        if nbrs.len() == k + 1 {
            let far = nbrs.iter().map(|nb| nb.dist_sq).fold(0.0, f64::max);
            dists.push(far.sqrt());
        }
    }
    percentile_linear(&mut dists, percentile)
}

/// Linear-interpolation percentile of `values` (sorted in place); `None` when empty.
fn percentile_linear(values: &mut [f64], q: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_unstable_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (values.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(values.len() - 1);
    let t = pos - lo as f64;
    Some(values[lo] + (values[hi] - values[lo]) * t)
}

/// What [`denoise`] kept and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Denoised {
    /// Indices of the kept points, ascending.
    pub kept: Vec<usize>,
    /// The eps used, metres (`None` when there were too few points to compute one).
    pub eps: Option<f64>,
    /// Clusters found.
    pub n_clusters: usize,
    /// True when every finite point was kept (too few points, or the largest cluster had
    /// fewer than `keep_all_below_points`).
    pub kept_all: bool,
}

/// DovSG's denoising of one detection's points: eps adapted to the points' density (capped at
/// `eps_max_m`), DBSCAN with `min_points`, then keep the largest cluster, or every point if it
/// has fewer than `keep_all_below_points`. Non-finite points are never kept.
pub fn denoise(points: &[Point3], config: &DbscanConfig) -> Result<Denoised, GeometryError> {
    denoise_with_min_eps(points, config, 0.0)
}

/// [`denoise`] with eps at least `min_eps_m` (`dbscan.fused_min_eps_m` for fused objects).
pub fn denoise_with_min_eps(
    points: &[Point3],
    config: &DbscanConfig,
    min_eps_m: f64,
) -> Result<Denoised, GeometryError> {
    super::check_at_least("dbscan.min_points", config.min_points, 1)?;
    super::check_positive("dbscan.eps_max_m", config.eps_max_m as f64)?;
    let finite: Vec<usize> = (0..points.len())
        .filter(|&i| super::is_finite_point(&points[i]))
        .collect();
    let tree = KdTree::new(points)?;
    let Some(eps) = adaptive_eps_sampled(
        &tree,
        config.eps_knn,
        config.eps_percentile as f64,
        config.eps_max_samples,
    ) else {
        return Ok(Denoised {
            kept: finite,
            eps: None,
            n_clusters: 0,
            kept_all: true,
        });
    };
    // Coincident points give eps 0; a nanometre still joins them.
    let eps = eps
        .max(min_eps_m)
        .min(config.eps_max_m as f64)
        .max(MIN_EPS_M);
    let clustering = dbscan_with_tree(&tree, eps, config.min_points)?;
    match clustering.largest() {
        Some((label, size)) if size >= config.keep_all_below_points => {
            let rule = AttachRule {
                any_within_m: config.attach_distance_m as f64,
                large_share: config.attach_large_share as f64,
                large_within_m: config.attach_large_distance_m as f64,
            };
            let kept = attach_near_clusters(points, &clustering, label, &rule);
            Ok(Denoised {
                kept,
                eps: Some(eps),
                n_clusters: clustering.n_clusters,
                kept_all: false,
            })
        }
        _ => Ok(Denoised {
            kept: finite,
            eps: Some(eps),
            n_clusters: clustering.n_clusters,
            kept_all: true,
        }),
    }
}

/// Which clusters besides the largest one `denoise` keeps.
struct AttachRule {
    /// Any cluster whose box comes this close to the kept ones, metres.
    any_within_m: f64,
    /// Clusters with at least this share of the largest cluster's points...
    large_share: f64,
    /// ...whose box comes this close to the kept ones, metres.
    large_within_m: f64,
}

/// The largest cluster plus every cluster whose box comes within `any_within_m` of the boxes
/// kept so far, or within `large_within_m` when it holds at least `large_share` of the largest
/// cluster's points (repeatedly). DovSG keeps the largest cluster only; but a table seen from
/// above splits into its top and its legs where the top's edge hides the joints, and a chair
/// pushed under a table shows its back above the table top and its seat below it: dropping
/// all but the largest piece leaves a fragment whose pieces differ from view to view, so
/// views stop associating. Noise (flying pixels, background seen through a mask's edge) is
/// thin and sparse: DBSCAN leaves it unclustered or in small clusters. Indices ascending.
fn attach_near_clusters(
    points: &[Point3],
    clustering: &Clustering,
    largest: i32,
    rule: &AttachRule,
) -> Vec<usize> {
    let n = clustering.n_clusters;
    if (rule.any_within_m <= 0.0 && rule.large_within_m <= 0.0) || n <= 1 {
        return clustering.members(largest);
    }
    let mut size = vec![0usize; n];
    for &l in &clustering.labels {
        if l >= 0 {
            size[l as usize] += 1;
        }
    }
    let large_min = rule.large_share * size[largest as usize] as f64;
    let reach = |c: usize| {
        if size[c] as f64 >= large_min {
            rule.any_within_m.max(rule.large_within_m)
        } else {
            rule.any_within_m
        }
    };
    let mut lo = vec![[f64::INFINITY; 3]; n];
    let mut hi = vec![[f64::NEG_INFINITY; 3]; n];
    for (p, &l) in points.iter().zip(&clustering.labels) {
        if l < 0 {
            continue;
        }
        let l = l as usize;
        for a in 0..3 {
            lo[l][a] = lo[l][a].min(p[a] as f64);
            hi[l][a] = hi[l][a].max(p[a] as f64);
        }
    }
    let gap = |a: usize, b: usize| {
        (0..3)
            .map(|k| (lo[b][k] - hi[a][k]).max(lo[a][k] - hi[b][k]).max(0.0))
            .fold(0.0, f64::max)
    };
    let mut keep = vec![false; n];
    keep[largest as usize] = true;
    loop {
        let mut grew = false;
        for c in 0..n {
            if !keep[c] && (0..n).any(|k| keep[k] && gap(k, c) <= reach(c)) {
                keep[c] = true;
                grew = true;
            }
        }
        if !grew {
            break;
        }
    }
    (0..points.len())
        .filter(|&i| clustering.labels[i] >= 0 && keep[clustering.labels[i] as usize])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// `n` points uniform in a cube of side `side` at `c`.
    fn blob(rng: &mut ChaCha8Rng, c: [f32; 3], side: f32, n: usize) -> Vec<Point3> {
        (0..n)
            .map(|_| {
                Point3::new(
                    c[0] + rng.random_range(-side..side) * 0.5,
                    c[1] + rng.random_range(-side..side) * 0.5,
                    c[2] + rng.random_range(-side..side) * 0.5,
                )
            })
            .collect()
    }

    #[test]
    fn line_known_answer_with_border_points() -> Result<(), GeometryError> {
        // Points on a line at 0, 1, 2, ... ; eps 1.5 means neighbours at distance 1.
        // min_points 3: interior points are core (self + 2), ends are border.
        let xs = [0.0, 1.0, 2.0, 3.0, 10.0, 11.0, 12.0, 20.0];
        let pts: Vec<Point3> = xs.iter().map(|&x| Point3::new(x, 0.0, 0.0)).collect();
        let c = dbscan(&pts, 1.5, 3)?;
        assert_eq!(c.labels, vec![0, 0, 0, 0, 1, 1, 1, NOISE]);
        assert_eq!(c.n_clusters, 2);
        assert_eq!(c.cluster_sizes(), vec![4, 3]);
        assert_eq!(c.n_noise(), 1);
        assert_eq!(c.largest(), Some((0, 4)));
        // eps is strict: at exactly 1.0 nobody is a neighbour of anybody.
        let c = dbscan(&pts, 1.0, 2)?;
        assert!(c.labels.iter().all(|&l| l == NOISE));
        Ok(())
    }

    #[test]
    fn border_point_goes_to_earliest_cluster() -> Result<(), GeometryError> {
        // Two groups on a line, at x = 1.0 ..= 1.3 and x = -1.0 ..= -1.3, and a border point at
        // x = 0 (index 0) within eps of one point of each. It is seen first (noise, having only
        // 3 neighbours), then claimed by the first cluster grown, and kept by it.
        let xs = [0.0, 1.0, 1.1, 1.2, 1.3, -1.0, -1.1, -1.2, -1.3];
        let pts: Vec<Point3> = xs.iter().map(|&x| Point3::new(x, 0.0, 0.0)).collect();
        let c = dbscan(&pts, 1.05, 4)?;
        assert_eq!(c.n_clusters, 2);
        assert_eq!(c.labels, vec![0, 0, 0, 0, 0, 1, 1, 1, 1]);
        Ok(())
    }

    #[test]
    fn blobs_and_noise() -> Result<(), GeometryError> {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut pts = blob(&mut rng, [0.0, 0.0, 0.0], 0.1, 400);
        pts.extend(blob(&mut rng, [1.0, 0.0, 0.0], 0.1, 300));
        pts.extend(blob(&mut rng, [0.0, 1.0, 0.0], 0.1, 200));
        pts.extend([Point3::new(0.5, 0.5, 0.5), Point3::new(-0.5, 0.5, 0.5)]);
        let c = dbscan(&pts, 0.03, 10)?;
        assert_eq!(c.n_clusters, 3);
        assert_eq!(c.cluster_sizes(), vec![400, 300, 200]);
        assert_eq!(c.n_noise(), 2);
        Ok(())
    }

    #[test]
    fn deterministic_twice() -> Result<(), GeometryError> {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut pts = blob(&mut rng, [0.0, 0.0, 0.0], 0.3, 3000);
        pts.extend(blob(&mut rng, [0.5, 0.0, 0.0], 0.3, 3000));
        let a = dbscan(&pts, 0.02, 10)?;
        let b = dbscan(&pts, 0.02, 10)?;
        assert_eq!(a, b);
        let cfg = DbscanConfig::default();
        assert_eq!(denoise(&pts, &cfg)?, denoise(&pts, &cfg)?);
        Ok(())
    }

    #[test]
    fn degenerate_inputs() -> Result<(), GeometryError> {
        let c = dbscan(&[], 0.1, 5)?;
        assert_eq!(
            c,
            Clustering {
                labels: vec![],
                n_clusters: 0
            }
        );
        assert_eq!(dbscan(&[Point3::origin()], 0.1, 1)?.labels, vec![0]);
        assert_eq!(dbscan(&[Point3::origin()], 0.1, 2)?.labels, vec![NOISE]);
        let same = vec![Point3::new(1.0, 1.0, 1.0); 20];
        let c = dbscan(&same, 0.01, 10)?;
        assert_eq!((c.n_clusters, c.n_noise()), (1, 0));
        let nan = vec![
            Point3::new(f32::NAN, 0.0, 0.0),
            Point3::origin(),
            Point3::origin(),
        ];
        assert_eq!(dbscan(&nan, 0.1, 2)?.labels, vec![NOISE, 0, 0]);
        assert!(dbscan(&same, 0.0, 10).is_err());
        assert!(dbscan(&same, f64::NAN, 10).is_err());
        assert!(dbscan(&same, 0.1, 0).is_err());
        Ok(())
    }

    #[test]
    fn adaptive_eps_known_answer() -> Result<(), GeometryError> {
        // A regular grid of spacing 1: the 4th nearest other point is at distance 1 (the four
        // axis neighbours in the plane) for interior points and further at the corners.
        let pts: Vec<Point3> = (0..10)
            .flat_map(|i| (0..10).map(move |j| Point3::new(i as f32, j as f32, 0.0)))
            .collect();
        let tree = KdTree::new(&pts)?;
        let median = adaptive_eps(&tree, 4, 0.5).expect("enough points");
        // Below the sample cap the sampled estimate is the full one, exactly.
        assert_eq!(adaptive_eps_sampled(&tree, 4, 0.5, 1_000_000), Some(median));
        assert!((median - 1.0).abs() < 1e-12);
        assert!(adaptive_eps(&tree, 100, 0.5).is_none());
        assert!(
            (percentile_linear(&mut [3.0, 1.0, 2.0, 4.0], 0.5).expect("n") - 2.5).abs() < 1e-12
        );
        assert!((percentile_linear(&mut [0.0, 10.0], 0.95).expect("n") - 9.5).abs() < 1e-12);
        Ok(())
    }

    #[test]
    fn denoise_keeps_largest_cluster() -> Result<(), GeometryError> {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        // A mug-sized blob, a smaller blob behind it (a depth bleed), and stray points.
        let mut pts = blob(&mut rng, [0.0, 0.0, 1.0], 0.08, 2000);
        pts.extend(blob(&mut rng, [0.0, 0.0, 1.4], 0.04, 300));
        pts.extend(blob(&mut rng, [0.0, 0.0, 2.0], 1.0, 20));
        pts.push(Point3::new(f32::NAN, 0.0, 0.0));
        let d = denoise(&pts, &DbscanConfig::default())?;
        assert!(!d.kept_all);
        assert!(d.n_clusters >= 2);
        // The big blob survives (its few sparsest corner points may be noise), nothing else.
        assert!(
            d.kept.len() > 1980 && d.kept.iter().all(|&i| i < 2000),
            "{}",
            d.kept.len()
        );
        let eps = d.eps.expect("eps");
        assert!(eps > 0.0 && eps < 0.02, "{eps}");
        Ok(())
    }

    /// A chair pushed under a table: the table top hides the middle of its back, so the view
    /// holds the top of the back (above the table) and the seat (below it), 0.29 m apart.
    /// Both are large pieces of the object and stay; a small blob as far away does not.
    #[test]
    fn denoise_keeps_large_pieces_split_by_an_occluder() -> Result<(), GeometryError> {
        let grid = |x0: f32, y0: f32, z: f32, nx: usize, ny: usize| {
            (0..nx).flat_map(move |i| {
                (0..ny).map(move |j| Point3::new(x0 + i as f32 * 0.01, y0 + j as f32 * 0.01, z))
            })
        };
        let mut pts: Vec<Point3> = grid(0.0, 0.0, 0.47, 40, 40).collect(); // seat, 1600
        // The back's top: a vertical 40 x 12 slab from z 0.78 to 0.89 at the seat's rear edge.
        pts.extend((0..12).flat_map(|k| {
            (0..40).map(move |i| Point3::new(i as f32 * 0.01, 0.0, 0.78 + k as f32 * 0.01))
        }));
        let back = 1600..pts.len();
        let blob_start = pts.len();
        pts.extend(grid(0.0, 0.0, 0.80, 6, 6).map(|p| Point3::new(p.x + 0.8, p.y, p.z)));
        let d = denoise(&pts, &DbscanConfig::default())?;
        assert!(d.n_clusters >= 3, "{}", d.n_clusters);
        assert!(
            back.clone().all(|i| d.kept.contains(&i)),
            "the back's top stays"
        );
        assert!(
            d.kept.iter().all(|&i| i < blob_start),
            "the small far blob goes"
        );
        let dovsg = DbscanConfig {
            attach_large_share: 0.0,
            attach_large_distance_m: 0.0,
            ..DbscanConfig::default()
        };
        let d = denoise(&pts, &dovsg)?;
        assert!(
            d.kept.iter().all(|&i| i < 1600),
            "largest piece only without the rule"
        );
        Ok(())
    }

    #[test]
    fn denoise_keeps_all_when_tiny_or_sparse() -> Result<(), GeometryError> {
        let cfg = DbscanConfig::default();
        // Fewer points than eps_knn + 1: all finite points kept, no eps.
        let few = vec![
            Point3::origin(),
            Point3::new(f32::NAN, 0.0, 0.0),
            Point3::new(0.1, 0.0, 0.0),
        ];
        let d = denoise(&few, &cfg)?;
        assert_eq!((d.kept, d.eps, d.kept_all), (vec![0, 2], None, true));
        // Points far apart (eps capped at eps_max_m): no cluster, keep all.
        let sparse: Vec<Point3> = (0..30).map(|i| Point3::new(i as f32, 0.0, 0.0)).collect();
        let d = denoise(&sparse, &cfg)?;
        assert!(d.kept_all && d.kept.len() == 30 && d.n_clusters == 0);
        assert_eq!(d.eps, Some(0.1f32 as f64));
        // Coincident points form one cluster and are all kept.
        let same = vec![Point3::new(0.3, 0.3, 0.3); 50];
        let d = denoise(&same, &cfg)?;
        assert_eq!((d.kept.len(), d.n_clusters, d.kept_all), (50, 1, false));
        Ok(())
    }
}

#[cfg(test)]
mod sampled_tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn sampled_eps_matches_the_full_percentile_on_a_large_surface() -> Result<(), GeometryError> {
        // 40 000 points on a jittered 1 cm grid (a table top after voxelisation).
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let pts: Vec<Point3> = (0..200)
            .flat_map(|i| (0..200).map(move |j| (i, j)))
            .map(|(i, j)| {
                Point3::new(
                    i as f32 * 0.01 + rng.random_range(-0.003..0.003),
                    j as f32 * 0.01 + rng.random_range(-0.003..0.003),
                    rng.random_range(-0.002..0.002),
                )
            })
            .collect();
        let tree = KdTree::new(&pts)?;
        let full = adaptive_eps(&tree, 10, 0.95).expect("eps");
        let sampled = adaptive_eps_sampled(&tree, 10, 0.95, 2000).expect("eps");
        assert!(
            (full - sampled).abs() / full < 0.02,
            "full {full}, sampled {sampled}"
        );
        Ok(())
    }
}
