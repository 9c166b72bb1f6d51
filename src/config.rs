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

/// A numeric config value, checked in `f64` but printed as written.
trait ConfigNumber: Copy + std::fmt::Display {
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
fn in_range<T: ConfigNumber>(key: &str, v: T, lo: f64, hi: f64) -> Result<(), ConfigError> {
    let x = v.as_f64();
    if x.is_finite() && x >= lo && x <= hi {
        Ok(())
    } else {
        Err(invalid(key, format!("{v} is outside [{lo}, {hi}]")))
    }
}

/// Checks `v > 0` (and finiteness).
fn positive<T: ConfigNumber>(key: &str, v: T) -> Result<(), ConfigError> {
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
    pub topics: TopicsConfig,
    pub sync: SyncConfig,
    pub detection: DetectionConfig,
    pub embedding: EmbeddingConfig,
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
        self.topics.validate()?;
        self.sync.validate()?;
        self.detection.validate()?;
        self.embedding.validate()?;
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
    fn validate(&self) -> Result<(), ConfigError> {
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
        }
    }
}

impl DbscanConfig {
    fn validate(&self) -> Result<(), ConfigError> {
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
    fn validate(&self) -> Result<(), ConfigError> {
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
    fn validate(&self) -> Result<(), ConfigError> {
        positive("plane.distance_threshold_m", self.distance_threshold_m)?;
        in_range("plane.iterations", self.iterations, 1.0, 1e7)?;
        Ok(())
    }
}

/// Association of detections with objects and fusion (paper III-B, Eq. 3-7).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AssociationConfig {
    /// ω_g of Eq. 6 (geometric similarity weight).
    pub w_geo: f32,
    /// ω_v of Eq. 6 (visual similarity weight).
    pub w_vis: f32,
    /// ω_t of Eq. 6 (text similarity weight).
    pub w_text: f32,
    /// δ_sim: a detection joins its best object when Eq. 6 reaches this, else it starts one.
    pub delta_sim: f32,
    /// δ_nn of Eq. 3: a detection voxel overlaps an object with a voxel this close, metres.
    pub delta_nn_m: f32,
    /// The merge pass fuses two objects whose Eq. 6 similarity exceeds this.
    pub merge_similarity: f32,
    /// Run the merge pass every this many keyframes (and once at the end of the scan).
    pub merge_every_keyframes: u32,
    /// Re-run DBSCAN denoising on every object every this many keyframes.
    pub denoise_every_keyframes: u32,
    /// Objects with fewer voxels are dropped at the end of a build.
    pub min_voxels: u32,
    /// Objects with fewer fused detections are dropped at the end of a scan.
    pub min_detections: u32,
}

impl Default for AssociationConfig {
    fn default() -> Self {
        Self {
            w_geo: 0.5,
            w_vis: 0.4,
            w_text: 0.1,
            delta_sim: 0.75,
            delta_nn_m: 0.01,
            merge_similarity: 0.8,
            merge_every_keyframes: 20,
            denoise_every_keyframes: 20,
            min_voxels: 10,
            min_detections: 3,
        }
    }
}

impl AssociationConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        in_range("association.w_geo", self.w_geo, 0.0, 1.0)?;
        in_range("association.w_vis", self.w_vis, 0.0, 1.0)?;
        in_range("association.w_text", self.w_text, 0.0, 1.0)?;
        let sum = self.w_geo + self.w_vis + self.w_text;
        if (sum - 1.0).abs() > 1e-4 {
            return Err(invalid(
                "association.w_text",
                format!(
                    "association weights w_geo + w_vis + w_text must sum to 1 (they sum to {sum})"
                ),
            ));
        }
        in_range("association.delta_sim", self.delta_sim, 0.0, 1.0)?;
        positive("association.delta_nn_m", self.delta_nn_m)?;
        in_range(
            "association.merge_similarity",
            self.merge_similarity,
            0.0,
            1.0,
        )?;
        in_range(
            "association.merge_every_keyframes",
            self.merge_every_keyframes,
            1.0,
            1e6,
        )?;
        in_range(
            "association.denoise_every_keyframes",
            self.denoise_every_keyframes,
            1.0,
            1e6,
        )?;
        in_range("association.min_detections", self.min_detections, 1.0, 1e6)?;
        Ok(())
    }
}

/// Scene-graph relations (paper III-C; DESIGN §5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneGraphConfig {
    /// An object whose lowest point is below this height (metres) is on the floor.
    pub on_floor_max_z_m: f32,
    /// "A on B" needs area(A ∩ B) / area(A) above this (footprints in xy).
    pub on_min_overlap: f32,
    /// Support surfaces are cut from B's voxels from this far below A's lowest point (metres).
    pub support_band_below_m: f32,
    /// ... up to this far above it (tolerates noisy contact), metres.
    pub support_band_above_m: f32,
    /// Classes that are parts of another object ("belong").
    pub part_classes: Vec<String>,
    /// A part belongs to the object with most voxels within this radius, metres.
    pub belong_radius_m: f32,
    /// "A inside C" needs more than this fraction of A's voxels inside C's convex hull.
    pub inside_min_fraction: f32,
    /// Classes that are containers even without a part child.
    pub container_classes: Vec<String>,
}

impl Default for SceneGraphConfig {
    fn default() -> Self {
        Self {
            on_floor_max_z_m: 0.15,
            on_min_overlap: 0.6,
            support_band_below_m: 0.05,
            support_band_above_m: 0.02,
            part_classes: vec!["handle".to_string()],
            belong_radius_m: 0.1,
            inside_min_fraction: 0.95,
            container_classes: Vec::new(),
        }
    }
}

impl SceneGraphConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        in_range(
            "scene_graph.on_floor_max_z_m",
            self.on_floor_max_z_m,
            0.0,
            2.0,
        )?;
        in_range("scene_graph.on_min_overlap", self.on_min_overlap, 0.0, 1.0)?;
        in_range(
            "scene_graph.support_band_below_m",
            self.support_band_below_m,
            0.0,
            1.0,
        )?;
        in_range(
            "scene_graph.support_band_above_m",
            self.support_band_above_m,
            0.0,
            1.0,
        )?;
        positive("scene_graph.belong_radius_m", self.belong_radius_m)?;
        in_range(
            "scene_graph.inside_min_fraction",
            self.inside_min_fraction,
            0.0,
            1.0,
        )?;
        if let Some(c) = self.part_classes.iter().find(|c| c.trim().is_empty()) {
            return Err(invalid(
                "scene_graph.part_classes",
                format!("empty class name {c:?}"),
            ));
        }
        if let Some(c) = self
            .container_classes
            .iter()
            .find(|c| self.part_classes.contains(c))
        {
            return Err(invalid(
                "scene_graph.container_classes",
                format!("{c:?} is also a part class"),
            ));
        }
        Ok(())
    }
}

/// Dynamic update: obsolete-voxel removal (Eq. 8-12) and the guards that keep a wrong bag or
/// pose from wiping the memory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UpdateConfig {
    /// δ_z: a voxel is obsolete when the observed surface lies this far behind it, metres.
    pub delta_z_m: f32,
    /// δ'_z: ... or this far behind it with a colour difference above `delta_c`, metres.
    pub delta_z_color_m: f32,
    /// δ_c: colour difference (Euclidean, RGB in [0, 1]) for the second rule.
    pub delta_c: f32,
    /// An object losing more than this fraction of its voxels is removed.
    pub remove_object_fraction: f32,
    /// New objects found by an update need this many detections (the scan needs
    /// `association.min_detections`).
    pub min_detections: u32,
    /// Refuse an update whose depth contradicts more than this fraction of the mapped voxels
    /// it sees (a wrong pose or another home; a real change contradicts only the moved parts).
    pub max_contradicted_fraction: f32,
    /// Refuse an update that would remove more than this fraction of the map's voxels.
    pub max_removed_fraction: f32,
    /// Pixels of margin around a voxel's projected footprint searched for the observed depth
    /// (the visibility test: a voxel is contradicted only if every nearby pixel sees behind it).
    pub window_margin_px: u32,
    /// A new object of the same class as a removed one takes back its id (it moved) when their
    /// visual + text similarity (Eq. 6 without geometry, in [0, 1]) reaches this.
    pub reidentify_similarity: f32,
}

impl Default for UpdateConfig {
    fn default() -> Self {
        Self {
            delta_z_m: 0.02,
            delta_z_color_m: 0.01,
            delta_c: 0.1,
            remove_object_fraction: 0.5,
            min_detections: 2,
            max_contradicted_fraction: 0.5,
            max_removed_fraction: 0.3,
            window_margin_px: 1,
            reidentify_similarity: 0.9,
        }
    }
}

impl UpdateConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        positive("update.delta_z_m", self.delta_z_m)?;
        positive("update.delta_z_color_m", self.delta_z_color_m)?;
        if self.delta_z_color_m > self.delta_z_m {
            return Err(invalid(
                "update.delta_z_color_m",
                format!(
                    "{} must not exceed update.delta_z_m = {} (the colour rule is the finer one)",
                    self.delta_z_color_m, self.delta_z_m
                ),
            ));
        }
        in_range("update.delta_c", self.delta_c, 0.0, 1.8)?;
        in_range(
            "update.remove_object_fraction",
            self.remove_object_fraction,
            0.0,
            1.0,
        )?;
        in_range("update.min_detections", self.min_detections, 1.0, 1000.0)?;
        in_range(
            "update.max_contradicted_fraction",
            self.max_contradicted_fraction,
            0.0,
            1.0,
        )?;
        in_range(
            "update.max_removed_fraction",
            self.max_removed_fraction,
            0.0,
            1.0,
        )?;
        in_range("update.window_margin_px", self.window_margin_px, 0.0, 20.0)?;
        in_range(
            "update.reidentify_similarity",
            self.reidentify_similarity,
            0.0,
            1.0,
        )?;
        Ok(())
    }
}

/// ROS topic names (DESIGN §4; defaults match realsense-ros 4.55+ with
/// `align_depth.enable:=true`, ranger_ros2 and xarm_ros2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TopicsConfig {
    /// Colour image (sensor_msgs/Image, rgb8 or bgr8).
    pub color: String,
    /// Depth aligned to colour (sensor_msgs/Image, 16UC1 mm or 32FC1 m).
    pub depth: String,
    /// Calibration of the colour camera (sensor_msgs/CameraInfo).
    pub camera_info: String,
    /// Dynamic transforms (tf2_msgs/TFMessage).
    pub tf: String,
    /// Static transforms (tf2_msgs/TFMessage, transient local).
    pub tf_static: String,
    /// Base odometry (nav_msgs/Odometry).
    pub odom: String,
    /// Arm joint states (sensor_msgs/JointState).
    pub joint_states: String,
    /// Detections from an external detector or a labelled bag (vision_msgs/Detection2DArray).
    pub detections: String,
    /// Instance masks of the detections (sensor_msgs/Image 16UC1 or mono16, pixel = id).
    pub detection_masks: String,
    /// Natural-language tasks in (std_msgs/String).
    pub task: String,
    /// Base velocity commands out (geometry_msgs/Twist).
    pub cmd_vel: String,
    /// Status events out (std_msgs/String, JSON).
    pub status: String,
    /// Scene graph out (std_msgs/String, JSON).
    pub scene_graph: String,
    /// Occupancy grid out (nav_msgs/OccupancyGrid).
    pub map: String,
    /// Planned path out (nav_msgs/Path).
    pub path: String,
    /// RViz markers out (visualization_msgs/MarkerArray).
    pub markers: String,
}

impl Default for TopicsConfig {
    fn default() -> Self {
        Self {
            color: "/camera/camera/color/image_raw".to_string(),
            depth: "/camera/camera/aligned_depth_to_color/image_raw".to_string(),
            camera_info: "/camera/camera/color/camera_info".to_string(),
            tf: "/tf".to_string(),
            tf_static: "/tf_static".to_string(),
            odom: "/odom".to_string(),
            joint_states: "/xarm/joint_states".to_string(),
            detections: "/dovsg/detections".to_string(),
            detection_masks: "/dovsg/detection_masks".to_string(),
            task: "/dovsg/task".to_string(),
            cmd_vel: "/cmd_vel".to_string(),
            status: "/dovsg/status".to_string(),
            scene_graph: "/dovsg/scene_graph".to_string(),
            map: "/map".to_string(),
            path: "/dovsg/path".to_string(),
            markers: "/dovsg/markers".to_string(),
        }
    }
}

impl TopicsConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        let all = [
            ("color", &self.color),
            ("depth", &self.depth),
            ("camera_info", &self.camera_info),
            ("tf", &self.tf),
            ("tf_static", &self.tf_static),
            ("odom", &self.odom),
            ("joint_states", &self.joint_states),
            ("detections", &self.detections),
            ("detection_masks", &self.detection_masks),
            ("task", &self.task),
            ("cmd_vel", &self.cmd_vel),
            ("status", &self.status),
            ("scene_graph", &self.scene_graph),
            ("map", &self.map),
            ("path", &self.path),
            ("markers", &self.markers),
        ];
        for (name, topic) in all {
            let ok = topic.starts_with('/')
                && topic.len() > 1
                && !topic.ends_with('/')
                && !topic.contains("//")
                && topic
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/' || c == '~');
            if !ok {
                return Err(invalid(
                    &format!("topics.{name}"),
                    format!("`{topic}` is not an absolute ROS topic name"),
                ));
            }
        }
        Ok(())
    }
}

/// Pairing of colour, depth, detections and tf into frames (`bag::FrameSync`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SyncConfig {
    /// Largest stamp difference between a colour image and its depth partner, milliseconds
    /// (aligned depth carries the colour stamp; a 30 Hz stream is 33 ms apart).
    pub depth_tolerance_ms: f64,
    /// Largest stamp difference between a colour image and its detections and mask,
    /// milliseconds (they carry the image's stamp).
    pub detection_tolerance_ms: f64,
    /// How long (bag time after its stamp) a colour image waits for its depth, detections and
    /// tf samples before it is resolved, milliseconds.
    pub max_delay_ms: f64,
    /// Dynamic tf history kept, milliseconds (tf2's default buffer is 10 s).
    pub tf_cache_ms: f64,
    /// Attach `/dovsg/detections` + masks to frames when the bag has them.
    pub use_detections: bool,
}

impl Default for SyncConfig {
    fn default() -> Self {
        Self {
            depth_tolerance_ms: 15.0,
            detection_tolerance_ms: 1.0,
            max_delay_ms: 500.0,
            tf_cache_ms: 10_000.0,
            use_detections: true,
        }
    }
}

impl SyncConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        in_range(
            "sync.depth_tolerance_ms",
            self.depth_tolerance_ms,
            0.0,
            10_000.0,
        )?;
        in_range(
            "sync.detection_tolerance_ms",
            self.detection_tolerance_ms,
            0.0,
            10_000.0,
        )?;
        in_range("sync.max_delay_ms", self.max_delay_ms, 0.0, 60_000.0)?;
        in_range("sync.tf_cache_ms", self.tf_cache_ms, 1.0, 3_600_000.0)?;
        if self.max_delay_ms < self.depth_tolerance_ms {
            return Err(invalid(
                "sync.max_delay_ms",
                format!(
                    "{} must be at least sync.depth_tolerance_ms = {}",
                    self.max_delay_ms, self.depth_tolerance_ms
                ),
            ));
        }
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
