//! Perception: the model kinds of DovSG as small traits (tagger, detector, segmenter, image and
//! text embedders), the per-frame `Detection` type, the detection filters and the step that
//! gives each detection its image and text features.
//!
//! Backends (DESIGN §6):
//! - text: [`MiniLmEmbedder`] (all-MiniLM-L6-v2 run by candle, the default) and
//!   [`HashedTextEmbedder`] (offline, exact class-name identity, no semantics) and
//!   [`onnx::ClipTextEmbedder`] (CLIP text of the bare class name, DovSG's, on ONNX Runtime);
//!   [`CachedTextEmbedder`] wraps either, since class names are embedded over and over.
//! - image: [`HistogramEmbedder`], a documented colour/texture stand-in (no CLIP weights can be
//!   had here); [`embed_detections`] fuses masked and padded crops so CLIP can slot in.
//! - detection and segmentation come from the `labels` backend (detections + masks read from
//!   `/dovsg/detections` in a bag or live; lives in `labels.rs` beside these files) which yields
//!   `Vec<Detection>` per frame directly; model backends (`onnx`) implement [`Tagger`],
//!   [`Detector`] and [`Segmenter`] and are composed by [`detect_frame`].

mod detection;
mod embed;
mod filter;
mod histogram;
pub mod labels;
mod minilm;
pub mod onnx;
pub mod resample;
mod text;

pub use detection::{BoxDetection, BoxPx, Detection, Mask};
pub use embed::{EmbedReport, ImageCrop, crop_box, detect_frame, embed_detections, fuse_features};
pub use filter::{
    DepthView, FilterReport, filter_by_confidence, filter_by_mask_area, filter_frame,
    mask_extent_m, subtract_contained_masks,
};
pub use histogram::HistogramEmbedder;
pub use minilm::{MiniLmEmbedder, resolve_model_dir};
pub use text::{CachedTextEmbedder, HashedTextEmbedder, cosine, l2_normalize};

use crate::config::{EmbeddingConfig, ImageBackend, PerceptionConfig, TextBackend};
use crate::geometry::image::RgbImage;
use std::path::PathBuf;

/// Why a model could not be loaded or run. Loading errors name the file (and tensor).
#[derive(Debug, thiserror::Error)]
pub enum PerceptionError {
    #[error("model directory {path} does not exist (see models/README.md for how to fetch it)")]
    ModelDirMissing { path: PathBuf },
    #[error("model file {path} is missing (see models/README.md for how to fetch it)")]
    ModelFileMissing { path: PathBuf },
    #[error("cannot read model file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("model config {path}: {fault}")]
    ModelConfig {
        path: PathBuf,
        fault: ModelConfigFault,
    },
    #[error("{path}: not a valid safetensors file: {fault}")]
    Safetensors {
        path: PathBuf,
        fault: SafetensorsFault,
    },
    #[error("{path}: tensor `{tensor}` is missing")]
    TensorMissing { path: PathBuf, tensor: String },
    #[error("{path}: tensor `{tensor}` has shape {found:?}, expected {expected:?}")]
    TensorShape {
        path: PathBuf,
        tensor: String,
        expected: Vec<usize>,
        found: Vec<usize>,
    },
    #[error("{path}: tensor `{tensor}` has dtype {found}, expected F32, F16 or BF16")]
    TensorDtype {
        path: PathBuf,
        tensor: String,
        found: String,
    },
    #[error("tokenizer {path}: {fault}")]
    Tokenizer {
        path: PathBuf,
        fault: TokenizerFault,
    },
    #[error("cannot tokenize text #{index}: {source}")]
    Tokenize {
        index: usize,
        source: tokenizers::Error,
    },
    #[error("{model}: {source}")]
    Inference {
        model: String,
        source: candle_core::Error,
    },
    #[error("{what}: {found} values, expected {expected}")]
    Dimension {
        what: String,
        expected: usize,
        found: usize,
    },
    #[error("image crop #{index} has no pixels")]
    EmptyCrop { index: usize },
    #[error(
        "ONNX Runtime library {path}: {message} (fetch it with models/fetch_onnxruntime.sh, or \
         name it in perception.onnx.library or ORT_DYLIB_PATH)"
    )]
    OnnxLibrary { path: PathBuf, message: String },
    #[error("models file {path}: {message}")]
    ModelsFile { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    OnnxModel { path: PathBuf, message: String },
    #[error("{path}: tensor `{tensor}`: {fault}")]
    OnnxSignature {
        path: PathBuf,
        tensor: String,
        fault: String,
    },
    #[error("{path}: run failed: {message}")]
    OnnxRun { path: PathBuf, message: String },
    #[error("{path}: {fault}")]
    ModelData { path: PathBuf, fault: String },
    #[error("image resampling: {0}")]
    Resample(#[from] resample::ResampleError),
    #[error("{stage} returned {found} results for {expected} inputs")]
    Count {
        stage: String,
        expected: usize,
        found: usize,
    },
}

/// What is wrong with a model's JSON config.
#[derive(Debug, thiserror::Error)]
pub enum ModelConfigFault {
    #[error("{0}")]
    Json(serde_json::Error),
    #[error("`{key}` must be > 0")]
    NotPositive { key: &'static str },
    #[error("`hidden_size` {hidden_size} is not a multiple of `num_attention_heads` {heads}")]
    HeadSplit { hidden_size: usize, heads: usize },
    #[error("`layer_norm_eps` must be a finite number > 0")]
    LayerNormEps,
    #[error("only `pooling_mode_mean_tokens` pooling is implemented")]
    Pooling,
    #[error("`max_seq_length` must be an integer >= 2")]
    MaxSeqLength,
}

/// Why a weights file could not be read as safetensors.
#[derive(Debug, thiserror::Error)]
pub enum SafetensorsFault {
    #[error("{0}")]
    Header(safetensors::SafeTensorError),
    #[error("{0}")]
    Load(candle_core::Error),
}

/// Why a tokenizer file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum TokenizerFault {
    #[error("{0}")]
    Load(tokenizers::Error),
    #[error("{tokens} tokens, more than the model's vocab_size {vocab_size}")]
    Vocab { tokens: usize, vocab_size: usize },
    #[error("the vocabulary has neither {token} nor {alias}")]
    MissingToken {
        token: &'static str,
        alias: &'static str,
    },
}

/// The whole detection chain of one frame (tagger -> detector -> segmenter, DovSG's order): what
/// `dovsg perceive` and the `onnx` backend run. Detections come out unfiltered: the filters of
/// DESIGN §5 apply where the frame is mapped, as they do for the `labels` backend.
pub trait FramePerception: Send {
    fn perceive(&mut self, image: &RgbImage) -> Result<Vec<Detection>, PerceptionError>;
    /// Wall time spent per stage so far, in chain order.
    fn stage_times(&self) -> Vec<StageTime>;
}

/// Time spent in one stage of a chain (pre-processing, network and post-processing together).
#[derive(Clone, Debug, PartialEq)]
pub struct StageTime {
    pub stage: String,
    pub seconds: f64,
    pub calls: u64,
}

/// Open-vocabulary tagging (RAM in DovSG): the class names present in an image.
pub trait Tagger: Send + Sync {
    fn tag(&self, image: &RgbImage) -> Result<Vec<String>, PerceptionError>;
}

/// Text-prompted box detection (Grounding DINO in DovSG).
pub trait Detector: Send + Sync {
    fn detect(
        &self,
        image: &RgbImage,
        classes: &[String],
    ) -> Result<Vec<BoxDetection>, PerceptionError>;
}

/// Box-prompted segmentation (SAM 2 in DovSG): one mask per box, in order.
pub trait Segmenter: Send + Sync {
    fn segment(&self, image: &RgbImage, boxes: &[BoxPx]) -> Result<Vec<Mask>, PerceptionError>;
}

/// Image features of crops (CLIP in DovSG): one unit vector of `dim()` values per crop.
pub trait ImageEmbedder: Send + Sync {
    /// A short name for logs and stored features (`histogram-v1`, ...).
    fn name(&self) -> &str;
    fn dim(&self) -> usize;
    fn embed_crops(&self, crops: &[ImageCrop]) -> Result<Vec<Vec<f32>>, PerceptionError>;
}

/// Text features (CLIP text or a sentence model): one unit vector of `dim()` values per text.
pub trait TextEmbedder: Send + Sync {
    /// A short name for logs and stored features (`all-minilm-l6-v2`, `hashed-v1`).
    fn name(&self) -> &str;
    fn dim(&self) -> usize;
    fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, PerceptionError>;
}

/// The text embedder the config asks for, wrapped in the cache (`clip`: the `clip_text` entry
/// of the models file). `offline` forces the hashed fallback (`--offline`: exact class-name text
/// features).
pub fn text_embedder_from_config(
    config: &EmbeddingConfig,
    perception: &PerceptionConfig,
    offline: bool,
) -> Result<CachedTextEmbedder<Box<dyn TextEmbedder>>, PerceptionError> {
    let inner: Box<dyn TextEmbedder> = match (offline, config.text_backend) {
        (true, _) | (false, TextBackend::Hashed) => Box::new(HashedTextEmbedder::new()),
        (false, TextBackend::Minilm) => Box::new(MiniLmEmbedder::load(
            &resolve_model_dir(&config.text_model_dir),
            config.text_batch_size,
        )?),
        (false, TextBackend::Clip) => {
            let file = onnx::ModelsFile::load(&onnx::models_path(perception))?;
            let entry = file
                .clip_text
                .as_ref()
                .ok_or_else(|| PerceptionError::ModelsFile {
                    path: file.path.clone(),
                    message: "`[clip_text]` is missing (embedding.text_backend = \"clip\")".into(),
                })?;
            Box::new(onnx::ClipTextEmbedder::open(
                entry,
                &perception.onnx,
                config.text_batch_size,
            )?)
        }
    };
    Ok(CachedTextEmbedder::new(inner, config.text_cache_capacity))
}

/// The image embedder the config asks for (`clip`: the `clip_image` entry of the models file).
pub fn image_embedder_from_config(
    config: &EmbeddingConfig,
    perception: &PerceptionConfig,
) -> Result<Box<dyn ImageEmbedder>, PerceptionError> {
    Ok(match config.image_backend {
        ImageBackend::Histogram => Box::new(HistogramEmbedder::new()),
        ImageBackend::Clip => {
            let file = onnx::ModelsFile::load(&onnx::models_path(perception))?;
            let entry = file
                .clip_image
                .as_ref()
                .ok_or_else(|| PerceptionError::ModelsFile {
                    path: file.path.clone(),
                    message: "`[clip_image]` is missing (embedding.image_backend = \"clip\")"
                        .into(),
                })?;
            Box::new(onnx::ClipImageEmbedder::open(entry, &perception.onnx)?)
        }
    })
}

impl<T: TextEmbedder + ?Sized> TextEmbedder for Box<T> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, PerceptionError> {
        (**self).embed(texts)
    }
}

impl<T: ImageEmbedder + ?Sized> ImageEmbedder for Box<T> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn embed_crops(&self, crops: &[ImageCrop]) -> Result<Vec<Vec<f32>>, PerceptionError> {
        (**self).embed_crops(crops)
    }
}
