//! RANSAC plane fitting (floor alignment finds the floor with it): seeded hypotheses from
//! three points, the plane with most inliers wins, then a least-squares refit on its inliers.

use super::GeometryError;
use super::eigen::{Moments, smallest_eigenvector};
use super::is_finite_point;
use super::math::{Point3, Real, Vec3};
use crate::config::PlaneConfig;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Probability of having drawn at least one all-inlier sample at which the search stops early
/// (the hypothesis count still never exceeds `PlaneConfig::iterations`).
const CONFIDENCE: f64 = 0.999_999;

/// The plane `normal . p + offset = 0`, `normal` a unit vector signed canonically (z > 0, else
/// y > 0, else x > 0) so the same plane always comes out the same.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    pub normal: Vec3,
    pub offset: Real,
}

impl Plane {
    /// Signed distance of `p` to the plane, metres (positive on the normal's side).
    pub fn signed_distance(&self, p: &Point3) -> Real {
        self.normal.dot(&p.coords) + self.offset
    }

    /// The plane through three points; `None` when they are (nearly) collinear.
    pub fn through(a: &Point3, b: &Point3, c: &Point3) -> Option<Plane> {
        let a64 = a.coords.cast::<f64>();
        let n = (b.coords.cast::<f64>() - a64).cross(&(c.coords.cast::<f64>() - a64));
        let len = n.norm();
        let scale = (b.coords.cast::<f64>() - a64)
            .norm()
            .max((c.coords.cast::<f64>() - a64).norm());
        if !(len.is_finite() && len > 1e-12 * scale * scale && len > 0.0) {
            return None;
        }
        Some(Self::canonical(n / len, a64))
    }

    fn canonical(n: nalgebra::Vector3<f64>, on_plane: nalgebra::Vector3<f64>) -> Plane {
        let flip = n.z < 0.0 || (n.z == 0.0 && (n.y < 0.0 || (n.y == 0.0 && n.x < 0.0)));
        let n = if flip { -n } else { n };
        Plane {
            normal: n.cast::<Real>(),
            offset: (-n.dot(&on_plane)) as Real,
        }
    }

    #[inline]
    fn distance_f64(n: &nalgebra::Vector3<f64>, d: f64, p: &Point3) -> f64 {
        (n.x * p.x as f64 + n.y * p.y as f64 + n.z * p.z as f64 + d).abs()
    }

    fn inliers(&self, points: &[Point3], threshold: f64) -> Vec<usize> {
        let n = self.normal.cast::<f64>();
        let d = self.offset as f64;
        (0..points.len())
            .filter(|&i| {
                is_finite_point(&points[i]) && Self::distance_f64(&n, d, &points[i]) <= threshold
            })
            .collect()
    }
}

/// A fitted plane and the indices of its inliers (ascending).
#[derive(Clone, Debug, PartialEq)]
pub struct PlaneFit {
    pub plane: Plane,
    pub inliers: Vec<usize>,
}

/// Fits the dominant plane of `points`: points within `distance_threshold_m` are inliers.
/// `Ok(None)` when there are fewer than three finite points or every sample was collinear.
/// The same input and seed give the same plane and inliers.
pub fn fit_plane(
    points: &[Point3],
    config: &PlaneConfig,
) -> Result<Option<PlaneFit>, GeometryError> {
    let threshold = config.distance_threshold_m as f64;
    super::check_positive("plane.distance_threshold_m", threshold)?;
    super::check_at_least("plane.iterations", config.iterations, 1)?;
    let finite: Vec<usize> = (0..points.len())
        .filter(|&i| is_finite_point(&points[i]))
        .collect();
    let m = finite.len();
    if m < 3 {
        return Ok(None);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut best: Option<(Plane, usize)> = None;
    let mut needed = config.iterations;
    let mut it = 0;
    while it < needed.min(config.iterations) {
        it += 1;
        let s = rand::seq::index::sample(&mut rng, m, 3);
        let (a, b, c) = (
            &points[finite[s.index(0)]],
            &points[finite[s.index(1)]],
            &points[finite[s.index(2)]],
        );
        let Some(plane) = Plane::through(a, b, c) else {
            continue;
        };
        let n = plane.normal.cast::<f64>();
        let d = plane.offset as f64;
        let count = finite
            .iter()
            .filter(|&&i| Plane::distance_f64(&n, d, &points[i]) <= threshold)
            .count();
        if best.is_none_or(|(_, c)| count > c) {
            best = Some((plane, count));
            let w = count as f64 / m as f64;
            let p_good = w * w * w;
            needed = if p_good >= 1.0 {
                it
            } else {
                let k = (1.0 - CONFIDENCE).ln() / (1.0 - p_good).ln();
                if k.is_finite() {
                    k.ceil().max(1.0) as usize
                } else {
                    usize::MAX
                }
            };
        }
    }
    let Some((plane, _)) = best else {
        return Ok(None);
    };
    let inliers = plane.inliers(points, threshold);
    // Least-squares refit on the inliers; kept only when it loses no inlier.
    if let Some(refined) = refit(points, &inliers) {
        let again = refined.inliers(points, threshold);
        if again.len() >= inliers.len() {
            return Ok(Some(PlaneFit {
                plane: refined,
                inliers: again,
            }));
        }
    }
    Ok(Some(PlaneFit { plane, inliers }))
}

/// Total least squares plane of the points at `indices` (PCA).
fn refit(points: &[Point3], indices: &[usize]) -> Option<Plane> {
    let first = points.get(*indices.first()?)?;
    let mut m = Moments::new(first);
    for &i in indices {
        m.add(&points[i]);
    }
    if m.count() < 3 {
        return None;
    }
    let n = smallest_eigenvector(&m.covariance())?;
    Some(Plane::canonical(n, m.mean()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    fn cfg(threshold: Real, seed: u64) -> PlaneConfig {
        PlaneConfig {
            distance_threshold_m: threshold,
            iterations: 1000,
            seed,
        }
    }

    /// A floor at z = 0.02 with +-3 mm noise, plus box-shaped clutter above it.
    fn floor_scene(seed: u64) -> (Vec<Point3>, usize) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut pts: Vec<Point3> = (0..3000)
            .map(|_| {
                Point3::new(
                    rng.random_range(0.0..4.0),
                    rng.random_range(0.0..3.0),
                    0.02 + rng.random_range(-0.003..0.003),
                )
            })
            .collect();
        let n_floor = pts.len();
        pts.extend((0..2000).map(|_| {
            Point3::new(
                rng.random_range(1.0..1.5),
                rng.random_range(1.0..1.4),
                rng.random_range(0.1..0.8),
            )
        }));
        (pts, n_floor)
    }

    #[test]
    fn finds_the_floor() -> Result<(), GeometryError> {
        let (pts, n_floor) = floor_scene(1);
        let fit = fit_plane(&pts, &cfg(0.01, 0))?.expect("a plane");
        assert!(
            (fit.plane.normal - Vec3::z()).norm() < 0.01,
            "{:?}",
            fit.plane
        );
        assert!((fit.plane.offset + 0.02).abs() < 0.002);
        assert_eq!(fit.inliers, (0..n_floor).collect::<Vec<_>>());
        Ok(())
    }

    #[test]
    fn tilted_plane_exact() -> Result<(), GeometryError> {
        // Noise-free plane x + 2y + 2z = 3: normal (1, 2, 2) / 3, offset -1.
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let pts: Vec<Point3> = (0..500)
            .map(|_| {
                let (x, y): (f32, f32) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
                Point3::new(x, y, (3.0 - x - 2.0 * y) / 2.0)
            })
            .collect();
        let fit = fit_plane(&pts, &cfg(0.001, 3))?.expect("plane");
        assert!((fit.plane.normal - Vec3::new(1.0, 2.0, 2.0) / 3.0).norm() < 1e-5);
        assert!((fit.plane.offset + 1.0).abs() < 1e-5);
        assert_eq!(fit.inliers.len(), 500);
        assert!(fit.plane.signed_distance(&Point3::new(1.0, 2.0, 2.0)) > 0.0);
        Ok(())
    }

    #[test]
    fn deterministic_twice() -> Result<(), GeometryError> {
        let (pts, _) = floor_scene(2);
        let a = fit_plane(&pts, &cfg(0.01, 7))?;
        let b = fit_plane(&pts, &cfg(0.01, 7))?;
        assert_eq!(a, b);
        Ok(())
    }

    #[test]
    fn degenerate_inputs() -> Result<(), GeometryError> {
        assert_eq!(fit_plane(&[], &cfg(0.01, 0))?, None);
        assert_eq!(fit_plane(&[Point3::origin(); 2], &cfg(0.01, 0))?, None);
        // Coincident and collinear points span no plane.
        assert_eq!(fit_plane(&[Point3::origin(); 10], &cfg(0.01, 0))?, None);
        let line: Vec<Point3> = (0..10).map(|i| Point3::new(i as Real, 0.0, 0.0)).collect();
        assert_eq!(fit_plane(&line, &cfg(0.01, 0))?, None);
        // NaN points are ignored, never inliers.
        let mut tri = vec![
            Point3::origin(),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(f32::NAN, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ];
        let fit = fit_plane(&tri, &cfg(0.01, 0))?.expect("three points");
        assert_eq!(fit.inliers, vec![0, 1, 3]);
        assert_eq!(fit.plane.normal, Vec3::z());
        tri.clear();
        assert!(fit_plane(&tri, &cfg(0.0, 0)).is_err());
        Ok(())
    }
}
