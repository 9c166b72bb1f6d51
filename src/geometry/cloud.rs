//! Point cloud: positions with per-point colours and optional normals, kept in parallel arrays
//! so kernels (k-d tree, voxel grid) read positions without touching the rest.

use super::math::{Point3, Real, Vec3};

/// A coloured point cloud. Invariant: `colors.len() == positions.len()` and, when present,
/// `normals.len() == positions.len()`. Colours are RGB in [0, 1].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    pub positions: Vec<Point3>,
    pub colors: Vec<[Real; 3]>,
    pub normals: Option<Vec<Vec3>>,
}

impl PointCloud {
    /// An empty cloud.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty cloud with room for `n` points.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            positions: Vec::with_capacity(n),
            colors: Vec::with_capacity(n),
            normals: None,
        }
    }

    /// A cloud of uncoloured (grey) points.
    pub fn from_positions(positions: Vec<Point3>) -> Self {
        let colors = vec![[0.5; 3]; positions.len()];
        Self {
            positions,
            colors,
            normals: None,
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// True when the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Appends a point (normals are dropped if the cloud had them, to keep the invariant).
    pub fn push(&mut self, p: Point3, rgb: [Real; 3]) {
        self.positions.push(p);
        self.colors.push(rgb);
        self.normals = None;
    }

    /// The points at `indices`, in that order (normals kept when present).
    pub fn select(&self, indices: &[usize]) -> Self {
        Self {
            positions: indices.iter().map(|&i| self.positions[i]).collect(),
            colors: indices.iter().map(|&i| self.colors[i]).collect(),
            normals: self
                .normals
                .as_ref()
                .map(|n| indices.iter().map(|&i| n[i]).collect()),
        }
    }

    /// Applies a rigid transform `target_from_source` to positions and normals.
    pub fn transform(&mut self, target_from_source: &super::math::Iso3) {
        for p in &mut self.positions {
            *p = target_from_source.transform_point(p);
        }
        if let Some(normals) = &mut self.normals {
            for n in normals {
                *n = target_from_source.rotation * *n;
            }
        }
    }

    /// Mean of the positions, `None` for an empty cloud.
    pub fn centroid(&self) -> Option<Point3> {
        if self.positions.is_empty() {
            return None;
        }
        let mut sum = nalgebra::Vector3::<f64>::zeros();
        for p in &self.positions {
            sum += p.coords.cast::<f64>();
        }
        Some(Point3::from(
            (sum / self.positions.len() as f64).cast::<Real>(),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::math::Iso3;

    #[test]
    fn select_transform_centroid() {
        let mut c = PointCloud::from_positions(vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(2.0, 0.0, 0.0),
            Point3::new(4.0, 0.0, 0.0),
        ]);
        assert_eq!(c.centroid(), Some(Point3::new(2.0, 0.0, 0.0)));
        let s = c.select(&[2, 0]);
        assert_eq!(
            s.positions,
            vec![Point3::new(4.0, 0.0, 0.0), Point3::origin()]
        );
        c.transform(&Iso3::translation(0.0, 1.0, 0.0));
        assert_eq!(c.positions[0], Point3::new(0.0, 1.0, 0.0));
        assert_eq!(PointCloud::new().centroid(), None);
    }
}
