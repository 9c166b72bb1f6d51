//! Pure geometry kernels: poses, cameras, point clouds, voxels, neighbour search, clustering
//! and robust fitting. No I/O, no async, no ROS: everything here is plain data in, data out.

pub mod boxes;
pub mod camera;
mod clip;
pub mod cloud;
pub mod dbscan;
mod eigen;
pub mod image;
pub mod kdtree;
pub mod math;
pub mod neighbourhoods;
pub mod normals;
pub mod outlier;
pub mod ransac;
pub mod voxel;

/// Why a geometry kernel refused its input. Camera models have their own
/// [`camera::CameraError`]; everything else in this module reports through this enum.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// A numeric parameter is outside the range the kernel accepts.
    #[error("parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    /// A point lies farther from the origin than the voxel key range covers.
    #[error(
        "coordinate {coordinate} is outside the voxel key range (+-{limit} voxels of {voxel_size} m)"
    )]
    VoxelKeyOutOfRange {
        coordinate: f64,
        voxel_size: f64,
        limit: i64,
    },
    /// A count parameter is below what the kernel needs.
    #[error("parameter `{name}` = {value}: must be at least {min}")]
    CountTooSmall {
        name: &'static str,
        value: usize,
        min: usize,
    },
    /// Two voxel grids of different voxel sizes cannot be merged.
    #[error("cannot merge voxel grids of voxel size {left} m and {right} m")]
    VoxelSizeMismatch { left: f32, right: f32 },
    /// The k-d tree stores point indices as `u32`.
    #[error("{count} points exceed the k-d tree capacity of {max}")]
    TooManyPoints { count: usize, max: usize },
    /// The k-d tree library refused to build (it reports why).
    #[error("k-d tree construction failed: {reason}")]
    KdTreeConstruction { reason: String },
}

/// Checks a parameter is finite and > 0.
pub(crate) fn check_positive(name: &'static str, value: f64) -> Result<(), GeometryError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(GeometryError::InvalidParameter {
            name,
            value,
            reason: "must be a finite number > 0",
        })
    }
}

/// Checks a count parameter is at least `min`.
pub(crate) fn check_at_least(
    name: &'static str,
    value: usize,
    min: usize,
) -> Result<(), GeometryError> {
    if value >= min {
        Ok(())
    } else {
        Err(GeometryError::CountTooSmall { name, value, min })
    }
}

/// True when every coordinate of `p` is finite.
#[inline]
pub(crate) fn is_finite_point(p: &math::Point3) -> bool {
    p.x.is_finite() && p.y.is_finite() && p.z.is_finite()
}
