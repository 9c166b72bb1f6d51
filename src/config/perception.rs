//! Sections of perception: detection filters and embeddings.

use super::{ConfigError, in_range, invalid};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Per-frame detection filters (DovSG `filter_gsam2_obs` and `mask_subtract_contained`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectionConfig {
    /// Smallest mask kept, pixels (DovSG: 25).
    pub min_mask_area_px: u32,
    /// Largest mask kept on its 2D area alone, as a fraction of the image area (DovSG: 0.3).
    pub max_mask_area_fraction: f32,
    /// A mask larger than `max_mask_area_fraction` is still kept when its depth points span at
    /// most this many metres on every camera axis (5-95 % of the points), metres; 0 drops every
    /// large mask as DovSG does. DovSG's 0.3 x image was tuned for its own camera distance: a
    /// shelf or cabinet seen from 0.6 m fills the image and is still furniture-sized, while a
    /// mislabelled wall or floor spans the room.
    pub large_mask_max_extent_m: f32,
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
            large_mask_max_extent_m: 2.5,
            min_confidence: 0.25,
            contained_min_inside_ratio: 0.8,
            contained_max_container_ratio: 0.7,
        }
    }
}

impl DetectionConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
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
            "detection.large_mask_max_extent_m",
            self.large_mask_max_extent_m as f64,
            0.0,
            100.0,
        )?;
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
    /// CLIP text of the bare class name, DovSG's text feature: the text tower of the models
    /// file (`clip_text` of `perception.models`, ONNX Runtime), in CLIP's space.
    Clip,
}

/// Which image embedder gives the visual features of Eq. 6.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImageBackend {
    /// Masked colour + gradient histogram, a stand-in for CLIP (not CLIP).
    Histogram,
    /// The CLIP image tower of the models file (`clip_image`, ONNX Runtime).
    Clip,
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
    pub fn validate(&self) -> Result<(), ConfigError> {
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

/// Where detections come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PerceptionBackend {
    /// Detections and masks read from `/dovsg/detections` + `/dovsg/detection_masks` (a bag,
    /// a live topic, or `dovsg perceive`'s output).
    Labels,
    /// DovSG's chain (tagger -> detector -> segmenter) on ONNX Runtime, in the process.
    Onnx,
}

/// Which tagger names the classes of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TaggerKind {
    /// RAM / RAM++ (the `tagger` entry of the models file).
    Ram,
    /// No tagger: `fixed_classes` is the vocabulary of every frame.
    None,
}

/// Execution provider of ONNX Runtime.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OnnxProvider {
    Cpu,
    Cuda,
    Tensorrt,
}

/// ONNX Runtime: the shared library and how sessions run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnnxConfig {
    /// `libonnxruntime.so` to load. Empty: `ORT_DYLIB_PATH`, else
    /// `onnxruntime/libonnxruntime.so.1.32.0` beside the models file (models/fetch_onnxruntime.sh
    /// puts it there). A relative path is taken from the crate root.
    pub library: PathBuf,
    /// Execution provider; `cuda` and `tensorrt` need a library built with them.
    pub provider: OnnxProvider,
    /// Threads of one session's operators (1 keeps one session per worker on one core).
    pub intra_threads: usize,
}

impl Default for OnnxConfig {
    fn default() -> Self {
        Self {
            library: PathBuf::new(),
            provider: OnnxProvider::Cpu,
            intra_threads: 1,
        }
    }
}

/// The perception chain of DovSG (RAM -> Grounding DINO -> SAM 2, CLIP for image features).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionConfig {
    /// `labels` (detections given with the frames) or `onnx` (the model chain).
    pub backend: PerceptionBackend,
    /// The models file (`models/models.toml`): one entry per network. Relative paths are taken
    /// from the crate root; paths inside it from its own folder.
    pub models: PathBuf,
    /// `ram` or `none` (then `fixed_classes` is the vocabulary).
    pub tagger: TaggerKind,
    /// The vocabulary when `tagger = "none"`.
    pub fixed_classes: Vec<String>,
    /// Tags containing any of these substrings are dropped (DovSG/ConceptGraphs).
    pub remove_substrings: Vec<String>,
    /// Classes added to every frame's tag list (DovSG/ConceptGraphs).
    pub add_classes: Vec<String>,
    /// A query is kept when its best token score exceeds this (Grounding DINO box threshold).
    pub box_threshold: f32,
    /// Tokens scoring above this form the query's phrase (Grounding DINO text threshold).
    pub text_threshold: f32,
    /// Class-agnostic NMS drops a box overlapping a better one by more than this IoU.
    pub nms_iou: f32,
    pub onnx: OnnxConfig,
}

/// DovSG's tag filter (its RAM class-list code): tags containing these are dropped.
pub const DOVSG_REMOVE_SUBSTRINGS: [&str; 49] = [
    "room",
    "kitchen",
    "office",
    "house",
    "home",
    "building",
    "corner",
    "shadow",
    "carpet",
    "photo",
    "shade",
    "stall",
    "space",
    "aquarium",
    "apartment",
    "image",
    "city",
    "blue",
    "skylight",
    "hallway",
    "bureau",
    "modern",
    "salon",
    "doorway",
    "wall lamp",
    "wood floor",
    "floor",
    "ladder",
    "sink",
    "counter top",
    "door",
    "screen door",
    "hardwood",
    "shower curtain",
    "curtain",
    "slide",
    "peak",
    "closet",
    "man",
    "woman",
    "child",
    "boy",
    "girl",
    "person",
    "human",
    "drawer",
    "food",
    "vegetable",
    "fruit",
];

/// DovSG's classes added to every frame's tags (the objects of its experiments).
pub const DOVSG_ADD_CLASSES: [&str; 23] = [
    "handle",
    "Bottled Coke",
    "Canned Beer",
    "apple",
    "potato",
    "green toy",
    "blue bottle",
    "green container",
    "blue and grey umbrella",
    "blue toy",
    "pen",
    "orange",
    "eggplant",
    "yellow bottle",
    "corn",
    "chili pepper",
    "small scissors",
    "keys",
    "green container",
    "cabinet",
    "long table",
    "big table",
    "plate",
];

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            backend: PerceptionBackend::Labels,
            models: PathBuf::from("models/models.toml"),
            tagger: TaggerKind::Ram,
            fixed_classes: Vec::new(),
            remove_substrings: strings(&DOVSG_REMOVE_SUBSTRINGS),
            add_classes: strings(&DOVSG_ADD_CLASSES),
            box_threshold: 0.2,
            text_threshold: 0.2,
            nms_iou: 0.5,
            onnx: OnnxConfig::default(),
        }
    }
}

impl PerceptionConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.models.as_os_str().is_empty() {
            return Err(invalid("perception.models", "must not be empty"));
        }
        if self.tagger == TaggerKind::None && self.fixed_classes.is_empty() {
            return Err(invalid(
                "perception.fixed_classes",
                "must name at least one class when perception.tagger = \"none\"",
            ));
        }
        for (key, list) in [
            ("perception.fixed_classes", &self.fixed_classes),
            ("perception.remove_substrings", &self.remove_substrings),
            ("perception.add_classes", &self.add_classes),
        ] {
            if list.iter().any(|s| s.trim().is_empty()) {
                return Err(invalid(key, "must not hold an empty string"));
            }
        }
        in_range(
            "perception.box_threshold",
            self.box_threshold as f64,
            0.0,
            1.0,
        )?;
        in_range(
            "perception.text_threshold",
            self.text_threshold as f64,
            0.0,
            1.0,
        )?;
        in_range("perception.nms_iou", self.nms_iou as f64, 0.0, 1.0)?;
        in_range(
            "perception.onnx.intra_threads",
            self.onnx.intra_threads as f64,
            1.0,
            256.0,
        )?;
        Ok(())
    }
}
