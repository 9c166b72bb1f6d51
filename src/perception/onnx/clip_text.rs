//! The open_clip ViT-H-14 text tower on bare class names (DovSG embeds each class name as it is,
//! with no prompt template), as a [`TextEmbedder`].
//!
//! Tokenisation follows `open_clip.tokenize`: CLIP's byte-level BPE with `</w>` word ends (the
//! `tokenizer.json` of the models file, used with no padding, truncation or special tokens of its
//! own), then `[<start_of_text>] + tokens + [<end_of_text>]`, cut to the context length with the
//! last kept token set back to `<end_of_text>`, and zero-padded. The file's normalizer (NFC,
//! whitespace, lower case) stands in for `ftfy.fix_text` + `html.unescape`, which change nothing
//! in plain text such as class names. Features are L2-normalised (`encode_text(normalize=True)`).

use super::models_file::ModelEntry;
use super::runtime::{OnnxModel, embed_rows};
use crate::config::OnnxConfig;
use crate::perception::{PerceptionError, TextEmbedder, TokenizerFault};
use std::sync::Mutex;
use tokenizers::Tokenizer;

/// Spellings of CLIP's two special tokens: open_clip's vocabulary, then Hugging Face's.
const START_NAMES: [&str; 2] = ["<start_of_text>", "<|startoftext|>"];
const END_NAMES: [&str; 2] = ["<end_of_text>", "<|endoftext|>"];

pub struct ClipTextEmbedder {
    model: Mutex<OnnxModel>,
    tokenizer: Tokenizer,
    text_name: String,
    embedding_name: String,
    start_id: i64,
    end_id: i64,
    context_length: usize,
    batch_size: usize,
    dim: usize,
    name: String,
}

impl std::fmt::Debug for ClipTextEmbedder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClipTextEmbedder")
            .field("name", &self.name)
            .field("context_length", &self.context_length)
            .field("dim", &self.dim)
            .finish_non_exhaustive()
    }
}

impl ClipTextEmbedder {
    /// Loads the tokenizer and the text tower of the `clip_text` entry; `batch_size` texts go
    /// through the network per run. The context length and feature size are the entry's fixed
    /// last dimensions of `inputs.text` and `outputs.embedding`.
    pub fn open(
        entry: &ModelEntry,
        onnx: &OnnxConfig,
        batch_size: usize,
    ) -> Result<Self, PerceptionError> {
        let last_dim = |spec: Option<&super::TensorSpec>, min: i64, key: &str| {
            spec.and_then(|s| s.shape.last().copied())
                .filter(|&d| d >= min)
                .map(|d| d as usize)
                .ok_or_else(|| PerceptionError::ModelsFile {
                    path: entry.models_file.clone(),
                    message: format!("`clip_text.{key}.shape` must end in a fixed size >= {min}"),
                })
        };
        let context_length = last_dim(entry.inputs.get("text"), 2, "inputs.text")?;
        let dim = last_dim(entry.outputs.get("embedding"), 1, "outputs.embedding")?;
        let tokenizer_path = entry.path_of("tokenizer", &entry.tokenizer)?;
        let load_fault = |e| PerceptionError::Tokenizer {
            path: tokenizer_path.clone(),
            fault: TokenizerFault::Load(e),
        };
        let mut tokenizer = Tokenizer::from_file(&tokenizer_path).map_err(load_fault)?;
        tokenizer.with_padding(None);
        tokenizer.with_truncation(None).map_err(load_fault)?;
        let special = |names: [&'static str; 2]| {
            names
                .iter()
                .find_map(|n| tokenizer.token_to_id(n))
                .map(i64::from)
                .ok_or_else(|| PerceptionError::Tokenizer {
                    path: tokenizer_path.clone(),
                    fault: TokenizerFault::MissingToken {
                        token: names[0],
                        alias: names[1],
                    },
                })
        };
        let start_id = special(START_NAMES)?;
        let end_id = special(END_NAMES)?;
        let model = OnnxModel::open(
            "clip_text",
            entry,
            &entry.file_path(),
            &["text"],
            &["embedding"],
            onnx,
        )?;
        let name = entry
            .file
            .file_stem()
            .map(|s| format!("clip-onnx-{}", s.to_string_lossy()))
            .unwrap_or_else(|| "clip-onnx-text".into());
        Ok(Self {
            model: Mutex::new(model),
            tokenizer,
            text_name: entry.input("text"),
            embedding_name: entry.output("embedding"),
            start_id,
            end_id,
            context_length,
            batch_size: batch_size.max(1),
            dim,
            name,
        })
    }

    /// The network input of one text (`open_clip.tokenize`): `context_length` ids.
    pub fn tokenize(&self, index: usize, text: &str) -> Result<Vec<i64>, PerceptionError> {
        let enc = self
            .tokenizer
            .encode(text, false)
            .map_err(|source| PerceptionError::Tokenize { index, source })?;
        Ok(open_clip_ids(
            enc.get_ids(),
            self.start_id,
            self.end_id,
            self.context_length,
        ))
    }

    pub fn context_length(&self) -> usize {
        self.context_length
    }
}

/// `[start] + body + [end]`, cut to `context_length` with the last kept id set to `end`,
/// zero-padded to `context_length` (open_clip `SimpleTokenizer.__call__`).
pub fn open_clip_ids(body: &[u32], start: i64, end: i64, context_length: usize) -> Vec<i64> {
    let mut ids = Vec::with_capacity(context_length.max(body.len() + 2));
    ids.push(start);
    ids.extend(body.iter().map(|&i| i64::from(i)));
    ids.push(end);
    if ids.len() > context_length {
        ids.truncate(context_length);
        if let Some(last) = ids.last_mut() {
            *last = end;
        }
    }
    ids.resize(context_length, 0);
    ids
}

impl TextEmbedder for ClipTextEmbedder {
    fn name(&self) -> &str {
        &self.name
    }

    fn dim(&self) -> usize {
        self.dim
    }

    fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, PerceptionError> {
        let mut features = Vec::with_capacity(texts.len());
        for (b, batch) in texts.chunks(self.batch_size).enumerate() {
            let n = batch.len();
            let mut ids = Vec::with_capacity(n * self.context_length);
            for (i, t) in batch.iter().enumerate() {
                ids.extend(self.tokenize(b * self.batch_size + i, t)?);
            }
            features.extend(embed_rows(
                &self.name,
                &self.model,
                &self.text_name,
                vec![n as i64, self.context_length as i64],
                ids,
                &self.embedding_name,
                self.dim,
            )?);
        }
        Ok(features)
    }
}

#[cfg(test)]
mod tests {
    use super::open_clip_ids;

    #[test]
    fn short_text_is_wrapped_and_zero_padded() {
        assert_eq!(
            open_clip_ids(&[7, 8], 1, 2, 6),
            vec![1, 7, 8, 2, 0, 0],
            "bos + body + eos + zeros"
        );
        assert_eq!(open_clip_ids(&[], 1, 2, 4), vec![1, 2, 0, 0]);
    }

    #[test]
    fn long_text_is_cut_with_eos_last() {
        assert_eq!(open_clip_ids(&[7, 8, 9, 10], 1, 2, 4), vec![1, 7, 8, 2]);
        // Exactly full: nothing cut, nothing padded.
        assert_eq!(open_clip_ids(&[7, 8], 1, 2, 4), vec![1, 7, 8, 2]);
    }
}
