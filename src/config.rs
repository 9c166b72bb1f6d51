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
    pub detection: DetectionConfig,
    pub embedding: EmbeddingConfig,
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
        self.detection.validate()?;
        self.embedding.validate()?;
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

/// Per-frame detection filters (DovSG `filter_gsam2_obs` and `mask_subtract_contained`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectionConfig {
    /// Smallest mask kept, pixels (DovSG: 25).
    pub min_mask_area_px: u32,
    /// Largest mask kept, as a fraction of the image area (DovSG: 0.3).
    pub max_mask_area_fraction: f32,
    /// Lowest detector score kept (DovSG: 0.25).
    pub min_confidence: f32,
    /// Box j counts as inside box i when area(i ∩ j) / area(j) exceeds this (DovSG th1: 0.8).
    pub contained_min_inside_ratio: f32,
    /// ... and box i is clearly bigger: area(i ∩ j) / area(i) below this (DovSG th2: 0.7).
    pub contained_max_container_ratio: f32,
}

impl Default for DetectionConfig {
    fn default() -> Self {
        Self {
            min_mask_area_px: 25,
            max_mask_area_fraction: 0.3,
            min_confidence: 0.25,
            contained_min_inside_ratio: 0.8,
            contained_max_container_ratio: 0.7,
        }
    }
}

impl DetectionConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        in_range(
            "detection.min_mask_area_px",
            self.min_mask_area_px as f64,
            1.0,
            1e8,
        )?;
        if !(self.max_mask_area_fraction > 0.0 && self.max_mask_area_fraction <= 1.0) {
            return Err(invalid(
                "detection.max_mask_area_fraction",
                format!("{} must be in (0, 1]", self.max_mask_area_fraction),
            ));
        }
        in_range(
            "detection.min_confidence",
            self.min_confidence as f64,
            0.0,
            1.0,
        )?;
        in_range(
            "detection.contained_min_inside_ratio",
            self.contained_min_inside_ratio as f64,
            0.0,
            1.0,
        )?;
        in_range(
            "detection.contained_max_container_ratio",
            self.contained_max_container_ratio as f64,
            0.0,
            1.0,
        )?;
        Ok(())
    }
}

/// Which text embedder gives the class-name features of Eq. 6.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TextBackend {
    /// all-MiniLM-L6-v2 run by candle (needs the weights in `text_model_dir`).
    Minilm,
    /// Offline hashed vectors: exact class-name identity, no semantics.
    Hashed,
}

/// Which image embedder gives the visual features of Eq. 6.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImageBackend {
    /// Masked colour + gradient histogram, a stand-in for CLIP (not CLIP).
    Histogram,
}

/// Features of detections (DovSG `compute_clip_features`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EmbeddingConfig {
    /// Text embedder of class names.
    pub text_backend: TextBackend,
    /// Directory of the text model (config.json, tokenizer.json, model.safetensors). A
    /// relative path is taken from the crate root; `.ci/run` fetches the default one.
    pub text_model_dir: PathBuf,
    /// Texts per forward pass of the text model.
    pub text_batch_size: usize,
    /// Most class names kept in the text-feature cache (entries; no eviction).
    pub text_cache_capacity: usize,
    /// Image embedder of crops.
    pub image_backend: ImageBackend,
    /// Weight of the masked crop in the fused image feature; the padded crop gets the rest
    /// (DovSG: 0.75).
    pub masked_crop_weight: f32,
    /// Padding around the detection box for both crops, pixels (DovSG: 20).
    pub crop_padding_px: u32,
}

impl Default for EmbeddingConfig {
    fn default() -> Self {
        Self {
            text_backend: TextBackend::Minilm,
            text_model_dir: PathBuf::from("models/all-minilm-l6-v2"),
            text_batch_size: 32,
            text_cache_capacity: 4096,
            image_backend: ImageBackend::Histogram,
            masked_crop_weight: 0.75,
            crop_padding_px: 20,
        }
    }
}

impl EmbeddingConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        if self.text_model_dir.as_os_str().is_empty() {
            return Err(invalid("embedding.text_model_dir", "must not be empty"));
        }
        in_range(
            "embedding.text_batch_size",
            self.text_batch_size as f64,
            1.0,
            4096.0,
        )?;
        in_range(
            "embedding.text_cache_capacity",
            self.text_cache_capacity as f64,
            0.0,
            1e7,
        )?;
        in_range(
            "embedding.masked_crop_weight",
            self.masked_crop_weight as f64,
            0.0,
            1.0,
        )?;
        in_range(
            "embedding.crop_padding_px",
            self.crop_padding_px as f64,
            0.0,
            10_000.0,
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
    fn perception_sections_are_validated_by_key() {
        let mut c = Config::default();
        c.detection.max_mask_area_fraction = 0.0;
        assert_eq!(
            c.validate().expect_err("zero").key(),
            "detection.max_mask_area_fraction"
        );
        let mut c = Config::default();
        c.detection.min_confidence = 1.5;
        assert_eq!(
            c.validate().expect_err("> 1").key(),
            "detection.min_confidence"
        );
        let mut c = Config::default();
        c.embedding.masked_crop_weight = -0.1;
        assert_eq!(
            c.validate().expect_err("< 0").key(),
            "embedding.masked_crop_weight"
        );
        let mut c = Config::default();
        c.embedding.text_batch_size = 0;
        assert_eq!(
            c.validate().expect_err("0").key(),
            "embedding.text_batch_size"
        );
        let e = Config::from_toml_str("[embedding]\ntext_backend = \"clip\"\n").expect_err("enum");
        assert_eq!(e.key(), "embedding.text_backend");
    }

    #[test]
    fn cross_field_rule_is_named() {
        let mut c = Config::default();
        c.camera.depth_max_m = 0.05;
        let e = c.validate().expect_err("max < min");
        assert_eq!(e.key(), "camera.depth_max_m");
    }
}
