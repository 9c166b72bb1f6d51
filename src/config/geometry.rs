//! Sections of the geometry kernels and the sensor: camera range, map voxels, DBSCAN,
//! normals, outlier removal, RANSAC plane.

use super::{ConfigError, in_range, invalid, positive};
use serde::{Deserialize, Serialize};

/// Depth camera (RealSense D455 defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Nearest depth used, metres (the D455 sees from about 0.4 m; closer readings are noise).
    pub depth_min_m: f32,
    /// Farthest depth used, metres (D455 error grows with z^2; beyond 6 m it exceeds 4 cm).
    pub depth_max_m: f32,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            depth_min_m: 0.1,
            depth_max_m: 6.0,
        }
    }
}

impl CameraConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range("camera.depth_min_m", self.depth_min_m, 0.0, 100.0)?;
        positive("camera.depth_max_m", self.depth_max_m)?;
        if self.depth_max_m <= self.depth_min_m {
            return Err(invalid(
                "camera.depth_max_m",
                format!(
                    "{} must be greater than camera.depth_min_m = {}",
                    self.depth_max_m, self.depth_min_m
                ),
            ));
        }
        Ok(())
    }
}

/// The object-centric voxel map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapConfig {
    /// Edge of a voxel, metres (DovSG: 0.01).
    pub voxel_size_m: f32,
    /// Every n-th frame of a scan is a keyframe (DovSG: 3).
    pub keyframe_every: u32,
    /// The world frame poses are resolved in (REP-105 `map`).
    pub world_frame: String,
    /// Detected classes that are never objects (used for floor alignment, then dropped).
    pub background_classes: Vec<String>,
    /// The class whose pixels floor alignment fits its plane to.
    pub floor_class: String,
}

impl Default for MapConfig {
    fn default() -> Self {
        Self {
            voxel_size_m: 0.01,
            keyframe_every: 3,
            world_frame: "map".to_string(),
            background_classes: vec!["floor".into(), "wall".into(), "ceiling".into()],
            floor_class: "floor".to_string(),
        }
    }
}

impl MapConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range("map.voxel_size_m", self.voxel_size_m, 0.001, 1.0)?;
        in_range("map.keyframe_every", self.keyframe_every, 1.0, 1000.0)?;
        if self.world_frame.trim().is_empty() {
            return Err(invalid("map.world_frame", "must not be empty"));
        }
        if self.floor_class.trim().is_empty() {
            return Err(invalid("map.floor_class", "must not be empty"));
        }
        Ok(())
    }
}

/// DBSCAN denoising of each detection's points (DovSG defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DbscanConfig {
    /// Minimum neighbours (the point included) for a core point.
    pub min_points: usize,
    /// k of the k-NN distance the adaptive eps is taken from.
    pub eps_knn: usize,
    /// Percentile (fraction in (0, 1]) of the per-point k-NN distances used as eps.
    pub eps_percentile: f32,
    /// Upper bound on the adaptive eps, metres (guards against sparse clouds merging objects).
    pub eps_max_m: f32,
    /// The eps percentile is estimated from at most this many sampled points (0: all).
    pub eps_max_samples: usize,
    /// If the largest cluster has fewer points than this, keep all points instead.
    pub keep_all_below_points: usize,
    /// Clusters whose box comes this close to the kept ones are kept too, metres (0 keeps
    /// only the largest cluster, as DovSG; joints hidden by a table top split off its legs).
    pub attach_distance_m: f32,
    /// Clusters holding at least this share of the largest cluster's points are kept when
    /// their box comes within `attach_large_distance_m` (0 = off): the back and the seat of a
    /// chair under a table, split by the table top in the view.
    pub attach_large_share: f32,
    /// See `attach_large_share`, metres. 0.5: the seat's edge under a table top and the back
    /// above it lie 0.30-0.45 m apart (box gap) when seen in one view (seed 8: at 0.35 the
    /// seat's piece was dropped and the chair mapped as its back's top strip).
    pub attach_large_distance_m: f32,
    /// Lower bound on eps when an object's fused voxels are denoised (not one detection's
    /// points), metres (0 = none). Not DovSG: the fused voxels hold faces seen head-on (every
    /// 1 cm voxel filled) and tops seen at a grazing angle (every 2nd-3rd), and the 95th
    /// percentile, set by the dense faces, called a cabinet's whole top noise.
    pub fused_min_eps_m: f32,
}

impl Default for DbscanConfig {
    fn default() -> Self {
        Self {
            min_points: 10,
            eps_knn: 10,
            eps_percentile: 0.95,
            eps_max_m: 0.1,
            eps_max_samples: 2000,
            keep_all_below_points: 5,
            attach_distance_m: 0.05,
            attach_large_share: 0.2,
            attach_large_distance_m: 0.5,
            fused_min_eps_m: 0.03,
        }
    }
}

impl DbscanConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range("dbscan.min_points", self.min_points, 1.0, 10_000.0)?;
        in_range("dbscan.eps_knn", self.eps_knn, 1.0, 1_000.0)?;
        if !(self.eps_percentile > 0.0 && self.eps_percentile <= 1.0) {
            return Err(invalid(
                "dbscan.eps_percentile",
                format!("{} must be in (0, 1]", self.eps_percentile),
            ));
        }
        positive("dbscan.eps_max_m", self.eps_max_m)?;
        in_range("dbscan.attach_distance_m", self.attach_distance_m, 0.0, 1.0)?;
        in_range(
            "dbscan.attach_large_share",
            self.attach_large_share,
            0.0,
            1.0,
        )?;
        in_range(
            "dbscan.attach_large_distance_m",
            self.attach_large_distance_m,
            0.0,
            2.0,
        )?;
        in_range("dbscan.fused_min_eps_m", self.fused_min_eps_m, 0.0, 1.0)?;
        if self.fused_min_eps_m > self.eps_max_m {
            return Err(invalid(
                "dbscan.fused_min_eps_m",
                format!(
                    "{} must not exceed dbscan.eps_max_m ({})",
                    self.fused_min_eps_m, self.eps_max_m
                ),
            ));
        }
        Ok(())
    }
}

/// Normal estimation (Open3D `KDTreeSearchParamHybrid` semantics: at most `max_nn`
/// neighbours within `radius_m`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NormalsConfig {
    /// Search radius, metres.
    pub radius_m: f32,
    /// Maximum neighbours used.
    pub max_nn: usize,
}

impl Default for NormalsConfig {
    fn default() -> Self {
        Self {
            radius_m: 0.05,
            max_nn: 30,
        }
    }
}

impl NormalsConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("normals.radius_m", self.radius_m)?;
        in_range("normals.max_nn", self.max_nn, 3.0, 1_000.0)?;
        Ok(())
    }
}

/// Statistical outlier removal (Open3D `remove_statistical_outlier` semantics).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutlierConfig {
    /// Neighbours whose mean distance is compared.
    pub nb_neighbors: usize,
    /// A point is an outlier when its mean distance exceeds mean + std_ratio * std.
    pub std_ratio: f32,
}

impl Default for OutlierConfig {
    fn default() -> Self {
        Self {
            nb_neighbors: 20,
            std_ratio: 2.0,
        }
    }
}

impl OutlierConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range("outlier.nb_neighbors", self.nb_neighbors, 1.0, 1_000.0)?;
        positive("outlier.std_ratio", self.std_ratio)?;
        Ok(())
    }
}

/// RANSAC plane fitting (floor alignment).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlaneConfig {
    /// Inlier distance to the plane, metres.
    pub distance_threshold_m: f32,
    /// Hypotheses drawn.
    pub iterations: usize,
    /// Seed of the hypothesis sampler (determinism).
    pub seed: u64,
}

impl Default for PlaneConfig {
    fn default() -> Self {
        Self {
            distance_threshold_m: 0.01,
            iterations: 1000,
            seed: 0,
        }
    }
}

impl PlaneConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("plane.distance_threshold_m", self.distance_threshold_m)?;
        in_range("plane.iterations", self.iterations, 1.0, 1e7)?;
        Ok(())
    }
}
