//! Seeded synthetic point sets for the kernel benchmarks (criterion and `dovsg bench`): a
//! room scan for voxel downsampling and 1-NN, object surfaces with noise for DBSCAN, object
//! surfaces for normals. Each set has a known answer (clusters, surface normals).

use crate::geometry::cloud::PointCloud;
use crate::geometry::math::{Point3, Real, Vec3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Points of the voxel-downsampling set (Issue 2: 1 M points at 1 cm).
pub const VOXEL_POINTS: usize = 1_000_000;
/// Points of the DBSCAN set: 6 object surfaces plus 2 % noise.
pub const DBSCAN_POINTS: usize = 50_000;
/// Objects in the DBSCAN set (its known cluster count).
pub const DBSCAN_OBJECTS: usize = 6;
/// Base points and queries of the 1-NN set.
pub const KNN_BASE: usize = 1_000_000;
pub const KNN_QUERIES: usize = 100_000;
/// Points of the normals set.
pub const NORMALS_POINTS: usize = 100_000;

/// A primitive surface to sample.
#[derive(Clone, Copy, Debug)]
enum Surface {
    /// Rectangle `origin + s * u + t * v`, s, t in [0, 1].
    Rect { origin: Point3, u: Vec3, v: Vec3 },
    /// Sphere.
    Sphere { centre: Point3, radius: Real },
    /// Surface of an axis-aligned box.
    Box { min: Point3, max: Point3 },
    /// Closed cylinder along z standing on `base`.
    Cylinder {
        base: Point3,
        radius: Real,
        height: Real,
    },
}

impl Surface {
    fn area(&self) -> Real {
        match *self {
            Surface::Rect { u, v, .. } => u.cross(&v).norm(),
            Surface::Sphere { radius, .. } => 4.0 * std::f32::consts::PI * radius * radius,
            Surface::Box { min, max } => {
                let e = max - min;
                2.0 * (e.x * e.y + e.y * e.z + e.x * e.z)
            }
            Surface::Cylinder { radius, height, .. } => {
                2.0 * std::f32::consts::PI * radius * (radius + height)
            }
        }
    }

    /// A uniform point on the surface and its outward (or +u x v) normal.
    fn sample(&self, rng: &mut ChaCha8Rng) -> (Point3, Vec3) {
        match *self {
            Surface::Rect { origin, u, v } => {
                let (s, t): (Real, Real) = (rng.random(), rng.random());
                (origin + u * s + v * t, u.cross(&v).normalize())
            }
            Surface::Sphere { centre, radius } => {
                // Archimedes: z uniform in [-1, 1], azimuth uniform.
                let z: Real = rng.random_range(-1.0..1.0);
                let phi: Real = rng.random_range(0.0..std::f32::consts::TAU);
                let r = (1.0 - z * z).max(0.0).sqrt();
                let n = Vec3::new(r * phi.cos(), r * phi.sin(), z);
                (centre + n * radius, n)
            }
            Surface::Box { min, max } => {
                let e = max - min;
                let faces = [
                    e.y * e.z,
                    e.y * e.z,
                    e.x * e.z,
                    e.x * e.z,
                    e.x * e.y,
                    e.x * e.y,
                ];
                let total: Real = faces.iter().sum();
                let mut pick = rng.random_range(0.0..total);
                let mut face = 5;
                for (i, a) in faces.iter().enumerate() {
                    if pick < *a {
                        face = i;
                        break;
                    }
                    pick -= a;
                }
                let (s, t): (Real, Real) = (rng.random(), rng.random());
                let axis = face / 2;
                let high = face % 2 == 1;
                let mut p = [0.0; 3];
                let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
                p[axis] = if high { max[axis] } else { min[axis] };
                p[a1] = min[a1] + s * e[a1];
                p[a2] = min[a2] + t * e[a2];
                let mut n = Vec3::zeros();
                n[axis] = if high { 1.0 } else { -1.0 };
                (Point3::from(p), n)
            }
            Surface::Cylinder {
                base,
                radius,
                height,
            } => {
                let side = radius * height;
                let cap = radius * radius * 0.5;
                let pick = rng.random_range(0.0..side + 2.0 * cap);
                let phi: Real = rng.random_range(0.0..std::f32::consts::TAU);
                if pick < side {
                    let z = rng.random_range(0.0..height);
                    let n = Vec3::new(phi.cos(), phi.sin(), 0.0);
                    (base + n * radius + Vec3::z() * z, n)
                } else {
                    // Uniform on a disc: radius sqrt(u).
                    let r = radius * rng.random::<Real>().sqrt();
                    let top = pick >= side + cap;
                    let z = if top { height } else { 0.0 };
                    let p = base + Vec3::new(r * phi.cos(), r * phi.sin(), z);
                    (p, if top { Vec3::z() } else { -Vec3::z() })
                }
            }
        }
    }
}

/// Samples `n` points over `surfaces` in proportion to their areas; returns points, true
/// normals and the surface index of each point.
fn sample_surfaces(
    rng: &mut ChaCha8Rng,
    surfaces: &[Surface],
    n: usize,
) -> (Vec<Point3>, Vec<Vec3>, Vec<usize>) {
    let areas: Vec<Real> = surfaces.iter().map(|s| s.area()).collect();
    let total: Real = areas.iter().sum();
    let mut pts = Vec::with_capacity(n);
    let mut normals = Vec::with_capacity(n);
    let mut which = Vec::with_capacity(n);
    // Deterministic counts per surface: floor of the share, remainder to the first ones.
    let mut counts: Vec<usize> = areas
        .iter()
        .map(|a| (a / total * n as Real) as usize)
        .collect();
    let mut short = n - counts.iter().sum::<usize>();
    for c in counts.iter_mut() {
        if short == 0 {
            break;
        }
        *c += 1;
        short -= 1;
    }
    for (i, (s, &c)) in surfaces.iter().zip(&counts).enumerate() {
        for _ in 0..c {
            let (p, nn) = s.sample(rng);
            pts.push(p);
            normals.push(nn);
            which.push(i);
        }
    }
    (pts, normals, which)
}

/// A 3 m x 3 m room corner scan: floor and two walls (a few mm thick), a table, boxes and
/// balls; colours per surface with a little noise. Every coordinate is >= 0 and point 0 is
/// the origin, so the cloud's minimum corner is a voxel centre for any voxel size.
pub fn room_scan(seed: u64, n: usize) -> PointCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let thick = 0.004;
    let surfaces = [
        Surface::Box {
            min: Point3::new(0.0, 0.0, 0.0),
            max: Point3::new(3.0, 3.0, thick),
        },
        Surface::Box {
            min: Point3::new(0.0, 0.0, 0.0),
            max: Point3::new(thick, 3.0, 2.0),
        },
        Surface::Box {
            min: Point3::new(0.0, 0.0, 0.0),
            max: Point3::new(3.0, thick, 2.0),
        },
        Surface::Box {
            min: Point3::new(1.0, 1.0, 0.72),
            max: Point3::new(2.0, 1.6, 0.75),
        },
        Surface::Box {
            min: Point3::new(0.3, 2.0, 0.0),
            max: Point3::new(0.8, 2.6, 0.45),
        },
        Surface::Sphere {
            centre: Point3::new(1.3, 1.2, 0.81),
            radius: 0.06,
        },
        Surface::Cylinder {
            base: Point3::new(1.7, 1.3, 0.75),
            radius: 0.04,
            height: 0.12,
        },
        Surface::Sphere {
            centre: Point3::new(2.4, 0.6, 0.2),
            radius: 0.2,
        },
    ];
    let base_colours: [[Real; 3]; 8] = [
        [0.55, 0.45, 0.35],
        [0.9, 0.9, 0.85],
        [0.85, 0.88, 0.9],
        [0.4, 0.25, 0.15],
        [0.2, 0.3, 0.6],
        [0.8, 0.1, 0.1],
        [0.95, 0.95, 0.95],
        [0.1, 0.6, 0.2],
    ];
    let n = n.max(1);
    let (mut pts, _, which) = sample_surfaces(&mut rng, &surfaces, n - 1);
    let mut cloud = PointCloud::with_capacity(n);
    cloud.push(Point3::origin(), base_colours[0]);
    for (p, w) in pts.drain(..).zip(which) {
        let c = base_colours[w];
        let jitter =
            |v: Real, rng: &mut ChaCha8Rng| (v + rng.random_range(-0.05..0.05)).clamp(0.0, 1.0);
        let rgb = [
            jitter(c[0], &mut rng),
            jitter(c[1], &mut rng),
            jitter(c[2], &mut rng),
        ];
        cloud.push(p.sup(&Point3::origin()), rgb);
    }
    cloud
}

/// The six objects of the DBSCAN and normals sets, at least 0.2 m apart.
fn objects() -> [Surface; DBSCAN_OBJECTS] {
    [
        Surface::Sphere {
            centre: Point3::new(0.2, 0.2, 0.1),
            radius: 0.08,
        },
        Surface::Box {
            min: Point3::new(0.7, 0.12, 0.0),
            max: Point3::new(0.9, 0.27, 0.1),
        },
        Surface::Cylinder {
            base: Point3::new(1.4, 0.2, 0.0),
            radius: 0.05,
            height: 0.2,
        },
        Surface::Rect {
            origin: Point3::new(0.08, 0.68, 0.3),
            u: Vec3::new(0.25, 0.0, 0.0),
            v: Vec3::new(0.0, 0.25, 0.02),
        },
        Surface::Sphere {
            centre: Point3::new(0.8, 0.8, 0.12),
            radius: 0.12,
        },
        Surface::Box {
            min: Point3::new(1.35, 0.65, 0.0),
            max: Point3::new(1.45, 0.95, 0.2),
        },
    ]
}

/// DBSCAN set: `n` points, 98 % on six object surfaces and 2 % uniform noise around them,
/// shuffled. Returns the points and each point's object (or -1 for noise).
pub fn dbscan_scene(seed: u64, n: usize) -> (Vec<Point3>, Vec<i32>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n_noise = n / 50;
    let (mut pts, _, which) = sample_surfaces(&mut rng, &objects(), n - n_noise);
    let mut truth: Vec<i32> = which.iter().map(|&w| w as i32).collect();
    for _ in 0..n_noise {
        pts.push(Point3::new(
            rng.random_range(-0.1..1.6),
            rng.random_range(-0.1..1.1),
            rng.random_range(0.0..0.4),
        ));
        truth.push(-1);
    }
    let mut order: Vec<usize> = (0..pts.len()).collect();
    order.shuffle(&mut rng);
    (
        order.iter().map(|&i| pts[i]).collect(),
        order.iter().map(|&i| truth[i]).collect(),
    )
}

/// 1-NN set: a room scan as the base and queries near its surfaces (up to 5 mm off).
pub fn knn_sets(seed: u64, n_base: usize, n_queries: usize) -> (Vec<Point3>, Vec<Point3>) {
    let base = room_scan(seed, n_base).positions;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
    let near = room_scan(seed.wrapping_add(1), n_queries).positions;
    let queries = near
        .into_iter()
        .map(|p| {
            p + Vec3::new(
                rng.random_range(-0.005..0.005),
                rng.random_range(-0.005..0.005),
                rng.random_range(-0.005..0.005),
            )
        })
        .collect();
    (base, queries)
}

/// Normals set: `n` points on the six objects with 0.3 mm jitter, shuffled, and the true
/// surface normal of each.
pub fn normals_scene(seed: u64, n: usize) -> (Vec<Point3>, Vec<Vec3>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (pts, normals, _) = sample_surfaces(&mut rng, &objects(), n);
    let mut order: Vec<usize> = (0..pts.len()).collect();
    order.shuffle(&mut rng);
    let jittered = order
        .iter()
        .map(|&i| pts[i] + normals[i] * rng.random_range(-0.0003..0.0003))
        .collect();
    (jittered, order.iter().map(|&i| normals[i]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::dbscan::dbscan;

    #[test]
    fn room_scan_is_seeded_and_anchored() {
        let a = room_scan(1, 5000);
        assert_eq!(a, room_scan(1, 5000));
        assert_ne!(a, room_scan(2, 5000));
        assert_eq!(a.len(), 5000);
        assert_eq!(a.positions[0], Point3::origin());
        assert!(
            a.positions
                .iter()
                .all(|p| p.x >= 0.0 && p.y >= 0.0 && p.z >= 0.0)
        );
        assert!(a.colors.iter().flatten().all(|c| (0.0..=1.0).contains(c)));
    }

    #[test]
    fn dbscan_scene_has_six_clusters() -> Result<(), crate::geometry::GeometryError> {
        let (pts, truth) = dbscan_scene(3, DBSCAN_POINTS);
        assert_eq!(pts.len(), DBSCAN_POINTS);
        assert_eq!(truth.iter().filter(|&&t| t < 0).count(), DBSCAN_POINTS / 50);
        let c = dbscan(&pts, 0.02, 10)?;
        assert_eq!(c.n_clusters, DBSCAN_OBJECTS);
        // Every surface point is clustered with its own object's points.
        for obj in 0..DBSCAN_OBJECTS as i32 {
            let labels: std::collections::BTreeSet<i32> = (0..pts.len())
                .filter(|&i| truth[i] == obj)
                .map(|i| c.labels[i])
                .collect();
            assert_eq!(labels.len(), 1, "object {obj}: {labels:?}");
            assert!(!labels.contains(&crate::geometry::dbscan::NOISE));
        }
        Ok(())
    }

    #[test]
    fn normals_scene_normals_are_unit() {
        let (pts, normals) = normals_scene(4, 1000);
        assert_eq!(pts.len(), 1000);
        assert!(normals.iter().all(|n| (n.norm() - 1.0).abs() < 1e-5));
    }
}
