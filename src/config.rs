//! Typed configuration: one serde struct per component, defaults equal to
//! `config/default.toml`, and validation that names the offending key.
//!
//! A user file may set any subset of keys; everything else keeps its default. Unknown keys are
//! rejected (a typo must not silently fall back to a default on a robot).

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The defaults file shipped with the crate; `Config::default()` must equal it (tested).
pub const DEFAULT_TOML: &str = include_str!("../config/default.toml");

/// Why a configuration could not be used. Every variant names the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("config key `{key}`: {message}")]
    Parse { key: String, message: String },
    #[error("config key `{key}`: {reason}")]
    Invalid { key: String, reason: String },
}

impl ConfigError {
    /// The dotted key the error is about (empty when the file could not be read).
    pub fn key(&self) -> &str {
        match self {
            ConfigError::Read { .. } => "",
            ConfigError::Parse { key, .. } | ConfigError::Invalid { key, .. } => key,
        }
    }
}

fn invalid(key: &str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        key: key.to_string(),
        reason: reason.into(),
    }
}

/// Checks `lo <= v <= hi` (and finiteness) for the key `section.name`.
fn in_range(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(invalid(key, format!("{v} is outside [{lo}, {hi}]")))
    }
}

/// Checks `v > 0` (and finiteness).
fn positive(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, format!("{v} must be a finite number > 0")))
    }
}

/// The whole configuration of the daemon and its commands.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub camera: CameraConfig,
    pub map: MapConfig,
    pub dbscan: DbscanConfig,
    pub normals: NormalsConfig,
    pub outlier: OutlierConfig,
    pub plane: PlaneConfig,
    pub sim: SimConfig,
}

impl Config {
    /// Loads a file over the defaults and validates it. `None` gives the defaults.
    pub fn load(path: Option<&Path>) -> Result<Self, ConfigError> {
        let config = match path {
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|source| ConfigError::Read {
                    path: p.to_path_buf(),
                    source,
                })?;
                Self::from_toml_str(&text)?
            }
            None => Self::default(),
        };
        config.validate()?;
        Ok(config)
    }

    /// Parses TOML text over the defaults (no validation). Parse errors carry the dotted key.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let de = toml::Deserializer::parse(text).map_err(|e| ConfigError::Parse {
            key: String::new(),
            message: e.message().to_string(),
        })?;
        serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            ConfigError::Parse {
                key: if key == "." { String::new() } else { key },
                message: e.into_inner().message().to_string(),
            }
        })
    }

    /// The effective configuration as TOML (what `dovsg config dump` prints).
    pub fn to_toml(&self) -> String {
        // Serialising plain structs of numbers, strings and lists cannot fail; the fallback
        // keeps this total anyway.
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// Range and cross-field checks of every section.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.camera.validate()?;
        self.map.validate()?;
        self.dbscan.validate()?;
        self.normals.validate()?;
        self.outlier.validate()?;
        self.plane.validate()?;
        self.sim.validate()?;
        Ok(())
    }
}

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
    fn validate(&self) -> Result<(), ConfigError> {
        in_range("camera.depth_min_m", self.depth_min_m as f64, 0.0, 100.0)?;
        positive("camera.depth_max_m", self.depth_max_m as f64)?;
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
}

impl Default for MapConfig {
    fn default() -> Self {
        Self {
            voxel_size_m: 0.01,
            keyframe_every: 3,
            world_frame: "map".to_string(),
        }
    }
}

impl MapConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        in_range("map.voxel_size_m", self.voxel_size_m as f64, 0.001, 1.0)?;
        in_range(
            "map.keyframe_every",
            self.keyframe_every as f64,
            1.0,
            1000.0,
        )?;
        if self.world_frame.trim().is_empty() {
            return Err(invalid("map.world_frame", "must not be empty"));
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
    /// If the largest cluster has fewer points than this, keep all points instead.
    pub keep_all_below_points: usize,
}

impl Default for DbscanConfig {
    fn default() -> Self {
        Self {
            min_points: 10,
            eps_knn: 10,
            eps_percentile: 0.95,
            eps_max_m: 0.1,
            keep_all_below_points: 5,
        }
    }
}

impl DbscanConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        in_range("dbscan.min_points", self.min_points as f64, 1.0, 10_000.0)?;
        in_range("dbscan.eps_knn", self.eps_knn as f64, 1.0, 1_000.0)?;
        if !(self.eps_percentile > 0.0 && self.eps_percentile <= 1.0) {
            return Err(invalid(
                "dbscan.eps_percentile",
                format!("{} must be in (0, 1]", self.eps_percentile),
            ));
        }
        positive("dbscan.eps_max_m", self.eps_max_m as f64)?;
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
    fn validate(&self) -> Result<(), ConfigError> {
        positive("normals.radius_m", self.radius_m as f64)?;
        in_range("normals.max_nn", self.max_nn as f64, 3.0, 1_000.0)?;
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
    fn validate(&self) -> Result<(), ConfigError> {
        in_range(
            "outlier.nb_neighbors",
            self.nb_neighbors as f64,
            1.0,
            1_000.0,
        )?;
        positive("outlier.std_ratio", self.std_ratio as f64)?;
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
    fn validate(&self) -> Result<(), ConfigError> {
        positive(
            "plane.distance_threshold_m",
            self.distance_threshold_m as f64,
        )?;
        in_range("plane.iterations", self.iterations as f64, 1.0, 1e7)?;
        Ok(())
    }
}

/// Synthetic homes (`sim`): generator, renderer and noise models. Rates are probabilities in
/// [0, 1]; a noise kind is applied only when selected (`dovsg synth --noise depth,labels,pose`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Shortest side a generated room may have, metres.
    pub room_min_m: f32,
    /// Longest side a generated room may have, metres.
    pub room_max_m: f32,
    /// Small objects the generator tries to place (some inside cabinets); objects the scan
    /// would not see are dropped, so a home holds somewhat fewer.
    pub small_objects: u32,
    /// Frames of the scan loop.
    pub scan_frames: u32,
    /// Frame rate of scan and observation frames, Hz (stamps are 1/rate apart).
    pub frame_rate_hz: f32,
    /// Image width, pixels.
    pub image_width: u32,
    /// Image height, pixels.
    pub image_height: u32,
    /// Horizontal focal length, pixels (D455 colour at 640x480: about 385).
    pub fx_px: f32,
    /// Vertical focal length, pixels.
    pub fy_px: f32,
    /// Classes never emitted as detections (structure such as `wall` or `ceiling`).
    pub exclude_classes: Vec<String>,
    /// Smallest mask emitted as a detection, pixels (DovSG's detector keeps >= 25).
    pub min_mask_px: u32,
    /// Depth noise: sigma = k z^2 with z in metres; unit 1/m (D455-like: 0.0012).
    pub depth_noise_k_per_m: f32,
    /// Fraction of depth pixels dropped to 0.
    pub depth_dropout_rate: f32,
    /// Fraction of depth-edge pixels that get a "flying" depth between the two sides.
    pub flying_pixel_rate: f32,
    /// Probability that an object's detection is missed in a frame.
    pub label_miss_rate: f32,
    /// Probability that a detection carries a similar wrong class (mug/cup, phone/remote...).
    pub label_confusion_rate: f32,
    /// Probability that an object's mask is split into two detections.
    pub label_over_segment_rate: f32,
    /// Probability that two small objects whose masks touch come out as one detection.
    pub label_under_segment_rate: f32,
    /// Standard deviation of the reported camera position per axis, metres.
    pub pose_noise_trans_m: f32,
    /// Standard deviation of the reported camera rotation per axis, radians.
    pub pose_noise_rot_rad: f32,
    /// Horizontal distance of wrist observations from the observed region, metres.
    pub wrist_distance_m: f32,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            room_min_m: 3.0,
            room_max_m: 8.0,
            small_objects: 24,
            scan_frames: 300,
            frame_rate_hz: 15.0,
            image_width: 640,
            image_height: 480,
            fx_px: 385.0,
            fy_px: 385.0,
            exclude_classes: vec!["ceiling".to_string()],
            min_mask_px: 25,
            depth_noise_k_per_m: 0.0012,
            depth_dropout_rate: 0.01,
            flying_pixel_rate: 0.3,
            label_miss_rate: 0.05,
            label_confusion_rate: 0.05,
            label_over_segment_rate: 0.03,
            label_under_segment_rate: 0.3,
            pose_noise_trans_m: 0.005,
            pose_noise_rot_rad: 0.003,
            wrist_distance_m: 1.35,
        }
    }
}

impl SimConfig {
    /// Range checks of the `[sim]` section (public: `sim` checks a config it is handed).
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range("sim.room_min_m", self.room_min_m as f64, 3.0, 20.0)?;
        in_range("sim.room_max_m", self.room_max_m as f64, 3.0, 20.0)?;
        if self.room_max_m < self.room_min_m {
            return Err(invalid(
                "sim.room_max_m",
                format!(
                    "{} must be >= sim.room_min_m = {}",
                    self.room_max_m, self.room_min_m
                ),
            ));
        }
        in_range("sim.small_objects", self.small_objects as f64, 0.0, 200.0)?;
        in_range("sim.scan_frames", self.scan_frames as f64, 3.0, 100_000.0)?;
        in_range("sim.frame_rate_hz", self.frame_rate_hz as f64, 0.1, 1000.0)?;
        in_range("sim.image_width", self.image_width as f64, 16.0, 8192.0)?;
        in_range("sim.image_height", self.image_height as f64, 16.0, 8192.0)?;
        positive("sim.fx_px", self.fx_px as f64)?;
        positive("sim.fy_px", self.fy_px as f64)?;
        in_range("sim.min_mask_px", self.min_mask_px as f64, 1.0, 1e7)?;
        in_range(
            "sim.depth_noise_k_per_m",
            self.depth_noise_k_per_m as f64,
            0.0,
            1.0,
        )?;
        for (key, rate) in [
            ("sim.depth_dropout_rate", self.depth_dropout_rate),
            ("sim.flying_pixel_rate", self.flying_pixel_rate),
            ("sim.label_miss_rate", self.label_miss_rate),
            ("sim.label_confusion_rate", self.label_confusion_rate),
            ("sim.label_over_segment_rate", self.label_over_segment_rate),
            (
                "sim.label_under_segment_rate",
                self.label_under_segment_rate,
            ),
        ] {
            in_range(key, rate as f64, 0.0, 1.0)?;
        }
        in_range(
            "sim.pose_noise_trans_m",
            self.pose_noise_trans_m as f64,
            0.0,
            1.0,
        )?;
        in_range(
            "sim.pose_noise_rot_rad",
            self.pose_noise_rot_rad as f64,
            0.0,
            1.0,
        )?;
        in_range(
            "sim.wrist_distance_m",
            self.wrist_distance_m as f64,
            0.5,
            3.0,
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_matches_default_toml() -> Result<(), ConfigError> {
        let from_file = Config::from_toml_str(DEFAULT_TOML)?;
        assert_eq!(from_file, Config::default());
        // Every key of the defaults file is spelled out: parse it without serde defaults by
        // checking the dump has the same tables and keys.
        let file: toml::Table = toml::from_str(DEFAULT_TOML).map_err(|e| ConfigError::Parse {
            key: String::new(),
            message: e.to_string(),
        })?;
        let dump: toml::Table =
            toml::from_str(&Config::default().to_toml()).map_err(|e| ConfigError::Parse {
                key: String::new(),
                message: e.to_string(),
            })?;
        assert_eq!(
            file, dump,
            "config/default.toml must list every key with its default"
        );
        Config::default().validate()
    }

    #[test]
    fn partial_file_keeps_other_defaults() -> Result<(), ConfigError> {
        let c = Config::from_toml_str("[dbscan]\nmin_points = 4\n")?;
        assert_eq!(c.dbscan.min_points, 4);
        assert_eq!(c.map, MapConfig::default());
        Ok(())
    }

    #[test]
    fn unknown_key_is_named() {
        let e = Config::from_toml_str("[dbscan]\nmin_pointz = 4\n").expect_err("typo");
        assert_eq!(e.key(), "dbscan.min_pointz");
        assert!(e.to_string().contains("min_pointz"), "{e}");
    }

    #[test]
    fn wrong_type_is_named() {
        let e = Config::from_toml_str("[map]\nvoxel_size_m = \"big\"\n").expect_err("type");
        assert_eq!(e.key(), "map.voxel_size_m");
    }

    #[test]
    fn cross_field_rule_is_named() {
        let mut c = Config::default();
        c.camera.depth_max_m = 0.05;
        let e = c.validate().expect_err("max < min");
        assert_eq!(e.key(), "camera.depth_max_m");
    }
}
