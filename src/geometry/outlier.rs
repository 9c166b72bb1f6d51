//! Statistical outlier removal (Open3D's `remove_statistical_outlier`): a point is an outlier
//! when its mean distance to its `nb_neighbors` nearest points is far above the cloud's
//! typical mean distance. Used to clean object clouds before boxes are taken from them.

use super::GeometryError;
use super::kdtree::{KdTree, dist_sq_f64};
use super::math::Point3;
use crate::config::OutlierConfig;

/// Indices (ascending) of the points kept by statistical outlier removal.
///
/// As Open3D: each finite point's `nb_neighbors` nearest points include the point itself; a
/// point is kept when its mean neighbour distance is below `mean + std_ratio * std` of those
/// means (sample standard deviation). Deliberate differences, for degenerate input only: a
/// point whose neighbours all coincide with it is kept (Open3D drops it), a mean exactly at
/// the threshold is kept (so a perfectly uniform cloud survives whole), and a cloud of one
/// point keeps it. Non-finite points are never kept.
pub fn remove_statistical_outliers(
    points: &[Point3],
    config: &OutlierConfig,
) -> Result<Vec<usize>, GeometryError> {
    super::check_at_least("outlier.nb_neighbors", config.nb_neighbors, 1)?;
    super::check_positive("outlier.std_ratio", config.std_ratio as f64)?;
    let tree = KdTree::new(points)?;
    let mut means: Vec<(usize, f64)> = Vec::with_capacity(tree.len());
    tree.for_each_hybrid_neighbourhood(f64::INFINITY, config.nb_neighbors, |i, nbrs| {
        let sum: f64 = nbrs
            .iter()
            .map(|&j| dist_sq_f64(&points[i], &points[j as usize]).sqrt())
            .sum();
        means.push((i, sum / nbrs.len().max(1) as f64));
    });
    // Visited in spatial order; the statistics below and the output want index order.
    means.sort_unstable_by_key(|m| m.0);
    let n = means.len();
    if n <= 1 {
        return Ok(means.into_iter().map(|(i, _)| i).collect());
    }
    let mean = means.iter().map(|m| m.1).sum::<f64>() / n as f64;
    let var = means.iter().map(|m| (m.1 - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let threshold = mean + config.std_ratio as f64 * var.sqrt();
    Ok(means
        .into_iter()
        .filter(|m| m.1 <= threshold)
        .map(|m| m.0)
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(nb_neighbors: usize, std_ratio: f32) -> OutlierConfig {
        OutlierConfig {
            nb_neighbors,
            std_ratio,
        }
    }

    #[test]
    fn grid_with_far_points_known_answer() -> Result<(), GeometryError> {
        // A 10 x 10 grid of spacing 0.01 plus two far points: only those two go.
        let mut pts: Vec<Point3> = (0..10)
            .flat_map(|i| (0..10).map(move |j| Point3::new(i as f32 * 0.01, j as f32 * 0.01, 0.0)))
            .collect();
        pts.push(Point3::new(1.0, 1.0, 1.0));
        pts.push(Point3::new(-1.0, 0.5, 0.0));
        let kept = remove_statistical_outliers(&pts, &cfg(5, 2.0))?;
        assert_eq!(kept, (0..100).collect::<Vec<_>>());
        Ok(())
    }

    #[test]
    fn hand_computed_threshold() -> Result<(), GeometryError> {
        // Line 0, 1, 2, 3, 10 with k = 2 (self + nearest): means 0.5, 0.5, 0.5, 0.5, 3.5.
        // mean 1.1, sample std = sqrt(4 * 0.36 + 5.76) / 2 = 1.3416...; threshold with ratio
        // 1.0 is 2.44: the point at 10 goes. With ratio 2.0 (3.78) it stays.
        let pts: Vec<Point3> = [0.0, 1.0, 2.0, 3.0, 10.0]
            .iter()
            .map(|&x| Point3::new(x, 0.0, 0.0))
            .collect();
        assert_eq!(
            remove_statistical_outliers(&pts, &cfg(2, 1.0))?,
            vec![0, 1, 2, 3]
        );
        assert_eq!(
            remove_statistical_outliers(&pts, &cfg(2, 2.0))?,
            vec![0, 1, 2, 3, 4]
        );
        Ok(())
    }

    #[test]
    fn degenerate_inputs() -> Result<(), GeometryError> {
        let c = cfg(20, 2.0);
        assert!(remove_statistical_outliers(&[], &c)?.is_empty());
        assert_eq!(
            remove_statistical_outliers(&[Point3::origin()], &c)?,
            vec![0]
        );
        let same = vec![Point3::new(1.0, 2.0, 3.0); 30];
        assert_eq!(remove_statistical_outliers(&same, &c)?.len(), 30);
        let nan = vec![
            Point3::new(f32::NAN, 0.0, 0.0),
            Point3::origin(),
            Point3::origin(),
        ];
        assert_eq!(remove_statistical_outliers(&nan, &c)?, vec![1, 2]);
        assert!(remove_statistical_outliers(&same, &cfg(0, 2.0)).is_err());
        assert!(remove_statistical_outliers(&same, &cfg(5, -1.0)).is_err());
        Ok(())
    }
}
