//! `models/models.toml`: one entry per network of the chain (file, tensors, pre-processing
//! numbers, tokenizer or tag files, and the upstream export it expects). Paths inside are taken
//! from the file's own folder, so a models file and its networks move together.

use crate::perception::PerceptionError;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The whole file. The tagger and the CLIP towers are optional: `perception.tagger = "none"`
/// needs no tagger, the histogram image features need no CLIP image tower, and only
/// `embedding.text_backend = "clip"` needs the text tower.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelsFile {
    pub tagger: Option<ModelEntry>,
    pub detector: ModelEntry,
    pub sam2_encoder: ModelEntry,
    pub sam2_decoder: ModelEntry,
    pub clip_image: Option<ModelEntry>,
    pub clip_text: Option<ModelEntry>,
    #[serde(skip)]
    pub path: PathBuf,
}

/// One network.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelEntry {
    /// The `.onnx` file.
    pub file: PathBuf,
    /// Where the export comes from (upstream repository and exporter), for people.
    pub source: String,
    /// `tokenizer.json` of the text encoder (Grounding DINO: BERT uncased WordPiece; CLIP text:
    /// CLIP's byte-level BPE).
    pub tokenizer: Option<PathBuf>,
    /// The tagger's tag list (one per line, output order) and per-tag thresholds.
    pub tags: Option<PathBuf>,
    pub thresholds: Option<PathBuf>,
    /// Input side, pixels: the square side (tagger, SAM 2, CLIP) or the shorter side
    /// (Grounding DINO).
    pub size: Option<u32>,
    /// Grounding DINO: the longer side is kept at most this.
    pub max_size: Option<u32>,
    /// Grounding DINO: the text encoder's token limit.
    pub max_text_len: Option<usize>,
    /// Per-channel normalisation of `x / 255` (RGB order).
    pub mean: Option<[f32; 3]>,
    pub std: Option<[f32; 3]>,
    /// Tensors by role (the code's name for it) -> name, dtype and shape in the model.
    pub inputs: BTreeMap<String, TensorSpec>,
    pub outputs: BTreeMap<String, TensorSpec>,
    #[serde(skip)]
    pub models_file: PathBuf,
    #[serde(skip)]
    pub dir: PathBuf,
    #[serde(skip)]
    pub section: String,
}

/// A tensor as the model declares it; `-1` marks a dynamic dimension.
#[derive(Debug, Deserialize, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TensorSpec {
    pub name: String,
    pub dtype: DType,
    pub shape: Vec<i64>,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum DType {
    Float32,
    Int64,
    Bool,
}

impl ModelsFile {
    /// Reads and parses the file; errors name the file and the key.
    pub fn load(path: &Path) -> Result<Self, PerceptionError> {
        let fail = |message: String| PerceptionError::ModelsFile {
            path: path.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))?;
        let de = toml::Deserializer::parse(&text).map_err(|e| fail(e.to_string()))?;
        let mut file: ModelsFile = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            fail(format!("`{key}`: {}", e.into_inner().message()))
        })?;
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        file.path = path.to_path_buf();
        for (section, entry) in [
            ("tagger", file.tagger.as_mut()),
            ("detector", Some(&mut file.detector)),
            ("sam2_encoder", Some(&mut file.sam2_encoder)),
            ("sam2_decoder", Some(&mut file.sam2_decoder)),
            ("clip_image", file.clip_image.as_mut()),
            ("clip_text", file.clip_text.as_mut()),
        ] {
            if let Some(e) = entry {
                e.models_file = path.to_path_buf();
                e.dir = dir.clone();
                e.section = section.to_string();
            }
        }
        Ok(file)
    }
}

impl ModelEntry {
    /// A path of the entry, from the models file's folder unless absolute.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.dir.join(p)
        }
    }

    pub fn file_path(&self) -> PathBuf {
        self.resolve(&self.file)
    }

    fn missing(&self, key: &str) -> PerceptionError {
        PerceptionError::ModelsFile {
            path: self.models_file.clone(),
            message: format!("`{}.{key}` is required", self.section),
        }
    }

    fn bad(&self, key: &str, why: &str) -> PerceptionError {
        PerceptionError::ModelsFile {
            path: self.models_file.clone(),
            message: format!("`{}.{key}` {why}", self.section),
        }
    }

    pub fn size(&self) -> Result<u32, PerceptionError> {
        match self.size {
            None => Err(self.missing("size")),
            Some(0) => Err(self.bad("size", "must be > 0")),
            Some(s) => Ok(s),
        }
    }

    pub fn max_size(&self) -> Result<u32, PerceptionError> {
        match self.max_size {
            None => Err(self.missing("max_size")),
            Some(0) => Err(self.bad("max_size", "must be > 0")),
            Some(s) => Ok(s),
        }
    }

    pub fn max_text_len(&self) -> Result<usize, PerceptionError> {
        match self.max_text_len {
            None => Err(self.missing("max_text_len")),
            Some(n) if n < 3 => Err(self.bad("max_text_len", "must be >= 3")),
            Some(n) => Ok(n),
        }
    }

    /// Mean and std; every std must be a positive finite number.
    pub fn normalisation(&self) -> Result<([f32; 3], [f32; 3]), PerceptionError> {
        let mean = self.mean.ok_or_else(|| self.missing("mean"))?;
        let std = self.std.ok_or_else(|| self.missing("std"))?;
        if mean.iter().any(|m| !m.is_finite()) {
            return Err(self.bad("mean", "must be finite"));
        }
        if std.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(self.bad("std", "must be finite and > 0"));
        }
        Ok((mean, std))
    }

    pub fn path_of(&self, key: &str, value: &Option<PathBuf>) -> Result<PathBuf, PerceptionError> {
        value
            .as_ref()
            .map(|p| self.resolve(p))
            .ok_or_else(|| self.missing(key))
    }

    /// The name of the tensor of a role (checked to exist by `OnnxModel::open`).
    pub fn input(&self, role: &str) -> String {
        self.inputs
            .get(role)
            .map(|s| s.name.clone())
            .unwrap_or_else(|| role.to_string())
    }

    pub fn output(&self, role: &str) -> String {
        self.outputs
            .get(role)
            .map(|s| s.name.clone())
            .unwrap_or_else(|| role.to_string())
    }
}
