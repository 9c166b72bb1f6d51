//! Surface normals by PCA of each point's neighbourhood (Open3D's `estimate_normals` with
//! `KDTreeSearchParamHybrid`: at most `max_nn` nearest neighbours within a radius), and
//! orientation towards a viewpoint. Grasp and place planning read these normals.

use super::GeometryError;
use super::eigen::{Moments, smallest_eigenvector};
use super::kdtree::KdTree;
use super::math::{Point3, Real, Vec3};
use crate::config::NormalsConfig;

/// Normal given to a point whose neighbourhood has fewer than 3 points or no preferred
/// direction (Open3D's convention: +z).
pub const DEFAULT_NORMAL: Vec3 = Vec3::new(0.0, 0.0, 1.0);

/// Unit normals of `points` with the hybrid search of `config`. Builds its own k-d tree.
/// Signs are whatever the eigen solver gives (deterministic, not oriented); see
/// [`orient_towards`].
pub fn estimate_normals(
    points: &[Point3],
    config: &NormalsConfig,
) -> Result<Vec<Vec3>, GeometryError> {
    let tree = KdTree::new(points)?;
    estimate_normals_with_tree(&tree, config.radius_m as f64, config.max_nn)
}

/// [`estimate_normals`] on a prebuilt tree, with the radius in `f64` metres (benchmarks pass
/// the exact value another library is given).
pub fn estimate_normals_with_tree(
    tree: &KdTree<'_>,
    radius_m: f64,
    max_nn: usize,
) -> Result<Vec<Vec3>, GeometryError> {
    super::check_positive("normals.radius_m", radius_m)?;
    super::check_at_least("normals.max_nn", max_nn, 1)?;
    let points = tree.points();
    let mut out = vec![DEFAULT_NORMAL; points.len()];
    tree.for_each_hybrid_neighbourhood(radius_m, max_nn, |i, nbrs| {
        out[i] = normal_of(points, &points[i], nbrs);
    });
    Ok(out)
}

/// PCA normal of one neighbourhood (the smallest-eigenvalue direction of its covariance).
fn normal_of(points: &[Point3], centre: &Point3, nbrs: &[u32]) -> Vec3 {
    if nbrs.len() < 3 {
        return DEFAULT_NORMAL;
    }
    let mut m = Moments::new(centre);
    for &j in nbrs {
        m.add(&points[j as usize]);
    }
    match smallest_eigenvector(&m.covariance()) {
        Some(v) => Vec3::new(v.x as Real, v.y as Real, v.z as Real),
        None => DEFAULT_NORMAL,
    }
}

/// Flips each normal to face `viewpoint` (e.g. the camera centre the points were seen from).
/// Normals of points at the viewpoint, and non-finite ones, are left as they are.
pub fn orient_towards(points: &[Point3], normals: &mut [Vec3], viewpoint: &Point3) {
    for (p, n) in points.iter().zip(normals.iter_mut()) {
        if n.dot(&(viewpoint - p)) < 0.0 {
            *n = -*n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn cfg(radius_m: f32, max_nn: usize) -> NormalsConfig {
        NormalsConfig { radius_m, max_nn }
    }

    #[test]
    fn plane_and_sphere_known_normals() -> Result<(), GeometryError> {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        // Plane z = 0.5 tilted by nothing: every normal is +-z.
        let plane: Vec<Point3> = (0..2000)
            .map(|_| Point3::new(rng.random(), rng.random(), 0.5))
            .collect();
        let normals = estimate_normals(&plane, &cfg(0.1, 30))?;
        assert!(normals.iter().all(|n| n.z.abs() > 0.9999), "plane");
        // Unit sphere: normal = +-position.
        let sphere: Vec<Point3> = (0..5000)
            .map(|_| {
                let v = Vec3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                );
                Point3::from(v.normalize())
            })
            .collect();
        let mut normals = estimate_normals(&sphere, &cfg(0.2, 30))?;
        for (p, n) in sphere.iter().zip(&normals) {
            assert!(n.dot(&p.coords).abs() > 0.995, "{p} {n}");
        }
        // Oriented towards the centre, every normal points inward.
        orient_towards(&sphere, &mut normals, &Point3::origin());
        assert!(
            sphere
                .iter()
                .zip(&normals)
                .all(|(p, n)| n.dot(&p.coords) < 0.0)
        );
        Ok(())
    }

    #[test]
    fn radius_limits_neighbourhood() -> Result<(), GeometryError> {
        // Two parallel lines along z, 1 m apart in the plane x = 0. Within 0.5 m each
        // neighbourhood is one line: its normal is some direction orthogonal to z. Within 2 m
        // both lines are seen and the normal is the plane's, x.
        let mut pts = Vec::new();
        for i in 0..20 {
            pts.push(Point3::new(0.0, 0.0, i as f32 * 0.1));
            pts.push(Point3::new(0.0, 1.0, i as f32 * 0.1));
        }
        let narrow = estimate_normals(&pts, &cfg(0.5, 40))?;
        assert!(narrow.iter().all(|n| n.z.abs() < 1e-5), "{narrow:?}");
        let wide = estimate_normals(&pts, &cfg(2.0, 40))?;
        assert!(wide.iter().all(|n| n.x.abs() > 0.9999));
        Ok(())
    }

    #[test]
    fn degenerate_inputs() -> Result<(), GeometryError> {
        assert!(estimate_normals(&[], &cfg(0.1, 30))?.is_empty());
        // One point, two points: too few neighbours, default normal.
        assert_eq!(
            estimate_normals(&[Point3::origin()], &cfg(0.1, 30))?,
            vec![DEFAULT_NORMAL]
        );
        let two = [Point3::origin(), Point3::new(0.01, 0.0, 0.0)];
        assert_eq!(
            estimate_normals(&two, &cfg(0.1, 30))?,
            vec![DEFAULT_NORMAL; 2]
        );
        // Coincident points: zero covariance, default normal, no NaN.
        let same = vec![Point3::new(1.0, 1.0, 1.0); 10];
        assert_eq!(
            estimate_normals(&same, &cfg(0.1, 30))?,
            vec![DEFAULT_NORMAL; 10]
        );
        // A NaN point gets the default and does not disturb its neighbours.
        let mut pts: Vec<Point3> = (0..5)
            .flat_map(|i| (0..5).map(move |j| Point3::new(i as f32 * 0.01, j as f32 * 0.01, 0.0)))
            .collect();
        pts.push(Point3::new(f32::NAN, 0.0, 0.0));
        let n = estimate_normals(&pts, &cfg(0.05, 30))?;
        assert_eq!(n[25], DEFAULT_NORMAL);
        assert!(
            n[..25]
                .iter()
                .all(|v| v.z.abs() > 0.9999 && v.iter().all(|c| c.is_finite()))
        );
        // Bad parameters are errors, not panics.
        assert!(estimate_normals(&pts, &cfg(0.0, 30)).is_err());
        assert!(estimate_normals(&pts, &cfg(0.1, 0)).is_err());
        Ok(())
    }
}
