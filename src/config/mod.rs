//! Typed configuration: one serde struct per component, defaults equal to
//! `config/default.toml`, and validation that names the offending key.
//!
//! A user file may set any subset of keys; everything else keeps its default. Unknown keys are
//! rejected (a typo must not silently fall back to a default on a robot).

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

mod executive;
mod geometry;
mod io;
mod manipulation;
mod memory;
mod navigation;
mod perception;
mod planning;
mod sim;

pub use executive::*;
pub use geometry::*;
pub use io::*;
pub use manipulation::*;
pub use memory::*;
pub use navigation::*;
pub use perception::*;
pub use planning::*;
pub use sim::*;

/// The defaults file shipped with the crate; `Config::default()` must equal it (tested).
pub const DEFAULT_TOML: &str = include_str!("../../config/default.toml");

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

pub(super) fn invalid(key: &str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        key: key.to_string(),
        reason: reason.into(),
    }
}

/// A numeric config value, checked in `f64` but printed as written.
pub(crate) trait ConfigNumber: Copy + std::fmt::Display {
    fn as_f64(self) -> f64;
}

macro_rules! config_number {
    ($($t:ty),*) => {$(
        impl ConfigNumber for $t {
            fn as_f64(self) -> f64 {
                self as f64
            }
        }
    )*};
}
config_number!(f32, f64, u32, u64, usize);

/// Checks `lo <= v <= hi` (and finiteness) for the key `section.name`.
pub(super) fn in_range<T: ConfigNumber>(
    key: &str,
    v: T,
    lo: f64,
    hi: f64,
) -> Result<(), ConfigError> {
    let x = v.as_f64();
    if x.is_finite() && x >= lo && x <= hi {
        Ok(())
    } else {
        Err(invalid(key, format!("{v} is outside [{lo}, {hi}]")))
    }
}

/// Checks `v > 0` (and finiteness).
pub(super) fn positive<T: ConfigNumber>(key: &str, v: T) -> Result<(), ConfigError> {
    let x = v.as_f64();
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, format!("{v} must be a finite number > 0")))
    }
}

/// A TOML syntax error, with the dotted key recovered from the offending line (the table header
/// above it and the text before `=`) so even a syntax error names its key.
fn syntax_error(text: &str, e: &toml::de::Error) -> ConfigError {
    let offset = e.span().map(|s| s.start).unwrap_or(0).min(text.len());
    let line_no = text[..offset].matches('\n').count();
    let lines: Vec<&str> = text.lines().collect();
    let mut table = String::new();
    for l in lines.iter().take(line_no + 1) {
        let t = l.trim();
        if t.starts_with('[') && t.ends_with(']') {
            table = t.trim_matches(|c| c == '[' || c == ']').trim().to_string();
        }
    }
    let name = lines
        .get(line_no)
        .and_then(|l| l.split_once('='))
        .map(|(k, _)| k.trim().to_string())
        .filter(|k| !k.is_empty() && !k.starts_with('['));
    let key = match (table.is_empty(), name) {
        (_, None) => table,
        (true, Some(n)) => n,
        (false, Some(n)) => format!("{table}.{n}"),
    };
    ConfigError::Parse {
        key,
        message: format!("line {}: {}", line_no + 1, e.message()),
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
    pub association: AssociationConfig,
    pub scene_graph: SceneGraphConfig,
    pub update: UpdateConfig,
    pub ros: RosConfig,
    pub topics: TopicsConfig,
    pub sync: SyncConfig,
    pub detection: DetectionConfig,
    pub embedding: EmbeddingConfig,
    pub perception: PerceptionConfig,
    pub sim: SimConfig,
    pub planning: PlanningConfig,
    pub navigation: NavigationConfig,
    pub manipulation: ManipulationConfig,
    pub executive: ExecutiveConfig,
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
        let de = toml::Deserializer::parse(text).map_err(|e| syntax_error(text, &e))?;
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
        self.association.validate()?;
        self.scene_graph.validate()?;
        self.update.validate()?;
        self.ros.validate()?;
        self.topics.validate()?;
        self.sync.validate()?;
        self.detection.validate()?;
        self.embedding.validate()?;
        self.perception.validate()?;
        self.sim.validate()?;
        self.planning.validate()?;
        self.navigation.validate()?;
        self.manipulation.validate()?;
        self.executive.validate()?;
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
    fn bad_topic_and_sync_keys_are_named() -> Result<(), ConfigError> {
        let e = Config::from_toml_str("[topics]\ncolor = \"camera/rgb\"\n")?
            .validate()
            .expect_err("relative topic");
        assert_eq!(e.key(), "topics.color");
        let e = Config::from_toml_str("[sync]\ndepth_tolerance_ms = -1.0\n")?
            .validate()
            .expect_err("negative");
        assert_eq!(e.key(), "sync.depth_tolerance_ms");
        let e = Config::from_toml_str("[sync]\nmax_delay_ms = 5.0\n")?
            .validate()
            .expect_err("delay below tolerance");
        assert_eq!(e.key(), "sync.max_delay_ms");
        Ok(())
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
        let e = Config::from_toml_str("[embedding]\ntext_backend = \"bert\"\n").expect_err("enum");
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
