//! The CLIP text tower (`embedding.text_backend = "clip"`) against open_clip: for every phrase
//! of `models/tiny/clip_text_reference.json` (made by `models/tiny/make_clip_text.py` with
//! open_clip's own SimpleTokenizer and onnxruntime) the token ids must be equal and the
//! embeddings of the tiny text tower agree to cosine >= 0.99999; an entry of the wrong signature
//! is refused naming the file and the tensor.

use crate::common::onnx::{crate_root, ensure_onnx};
use dovsg::config::{Config, TextBackend};
use dovsg::perception::onnx::{ClipTextEmbedder, ModelsFile};
use dovsg::perception::{PerceptionError, TextEmbedder, cosine, text_embedder_from_config};
use std::path::PathBuf;

#[derive(serde::Deserialize)]
struct Reference {
    producer: String,
    context_length: usize,
    phrases: Vec<String>,
    token_ids: Vec<Vec<i64>>,
    embeddings: Vec<Vec<f32>>,
}

fn reference() -> Reference {
    let path = crate_root().join("models/tiny/clip_text_reference.json");
    let text = std::fs::read_to_string(path).expect("reference JSON");
    serde_json::from_str(&text).expect("reference layout")
}

fn tiny_config() -> Config {
    ensure_onnx();
    let mut config = Config::default();
    config.perception.models = PathBuf::from("models/tiny/models.toml");
    config.embedding.text_backend = TextBackend::Clip;
    config
}

fn open(config: &Config, batch_size: usize) -> Result<ClipTextEmbedder, PerceptionError> {
    let file = ModelsFile::load(&crate_root().join(&config.perception.models))?;
    let entry = file.clip_text.as_ref().expect("tiny [clip_text]");
    ClipTextEmbedder::open(entry, &config.perception.onnx, batch_size)
}

#[test]
fn token_ids_and_embeddings_match_open_clip() -> Result<(), PerceptionError> {
    let reference = reference();
    assert!(reference.producer.starts_with("open_clip"));
    let model = open(&tiny_config(), 8)?;
    assert_eq!(model.context_length(), reference.context_length);
    assert_eq!(model.dim(), 32);
    for (i, (p, want)) in reference
        .phrases
        .iter()
        .zip(&reference.token_ids)
        .enumerate()
    {
        assert_eq!(&model.tokenize(i, p)?, want, "token ids of {p:?}");
    }
    let phrases: Vec<&str> = reference.phrases.iter().map(String::as_str).collect();
    let ours = model.embed(&phrases)?;
    assert_eq!(ours.len(), reference.embeddings.len());
    for ((p, a), b) in phrases.iter().zip(&ours).zip(&reference.embeddings) {
        let c = cosine(a, b);
        assert!(c >= 0.99999, "{p:?}: cosine {c}");
        let norm = a.iter().map(|x| x * x).sum::<f32>().sqrt();
        assert!((norm - 1.0).abs() < 1e-5, "{p:?}: norm {norm}");
    }
    Ok(())
}

#[test]
fn the_long_phrase_is_cut_and_the_empty_one_is_two_tokens() -> Result<(), PerceptionError> {
    let reference = reference();
    let model = open(&tiny_config(), 8)?;
    let long = reference
        .phrases
        .iter()
        .max_by_key(|p| p.len())
        .expect("phrases");
    let ids = model.tokenize(0, long)?;
    assert_eq!(ids.len(), 77);
    assert_eq!(
        (ids[0], ids[76]),
        (49406, 49407),
        "bos first, eos forced last"
    );
    assert!(ids.iter().all(|&i| i != 0), "a cut phrase has no padding");
    let empty = model.tokenize(0, "")?;
    assert_eq!(&empty[..3], &[49406, 49407, 0]);
    assert!(empty[2..].iter().all(|&i| i == 0));
    Ok(())
}

#[test]
fn batches_give_the_features_of_single_texts() -> Result<(), PerceptionError> {
    let reference = reference();
    let phrases: Vec<&str> = reference.phrases.iter().map(String::as_str).collect();
    let batched = open(&tiny_config(), 5)?.embed(&phrases)?;
    let model = open(&tiny_config(), 1)?;
    for (p, b) in phrases.iter().zip(&batched) {
        let single = model.embed(&[p])?;
        assert!(cosine(&single[0], b) > 0.99999, "{p:?}");
    }
    assert!(model.embed(&[])?.is_empty());
    Ok(())
}

#[test]
fn config_selects_the_cached_clip_text_tower() -> Result<(), PerceptionError> {
    let config = tiny_config();
    let text = text_embedder_from_config(&config.embedding, &config.perception, false)?;
    assert_eq!(text.name(), "clip-onnx-clip_text");
    assert_eq!(text.dim(), 32);
    let a = text.embed(&["apple", "orange", "apple"])?;
    assert_eq!(a[0], a[2]);
    assert!(
        cosine(&a[0], &a[1]) < 0.999,
        "different names, different features"
    );
    let (hits, misses) = text.stats();
    let b = text.embed(&["orange"])?;
    assert_eq!(a[1], b[0]);
    assert_eq!(
        text.stats(),
        (hits + 1, misses),
        "the second \"orange\" is cached"
    );
    let offline = text_embedder_from_config(&config.embedding, &config.perception, true)?;
    assert_eq!(offline.name(), "hashed-v1");
    Ok(())
}

/// The tiny models file with every path made absolute and `edit` applied to its text.
fn edited_models_file(edit: impl Fn(&str) -> String) -> (tempfile::TempDir, Config) {
    let mut config = tiny_config();
    let tiny = crate_root().join("models/tiny");
    let text = std::fs::read_to_string(tiny.join("models.toml")).expect("tiny models file");
    let mut out = String::new();
    for line in text.lines() {
        let line = match line.split_once(" = \"") {
            Some((key, rest)) if ["file", "tokenizer", "tags", "thresholds"].contains(&key) => {
                let name = rest.trim_end_matches('"');
                format!("{key} = \"{}\"", tiny.join(name).display())
            }
            _ => line.to_string(),
        };
        out += &line;
        out += "\n";
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("models.toml");
    std::fs::write(&path, edit(&out)).expect("write models file");
    config.perception.models = path;
    (dir, config)
}

#[test]
fn an_entry_of_the_wrong_dtype_is_refused_naming_file_and_tensor() {
    let (_dir, config) = edited_models_file(|t| {
        t.replace(
            r#"inputs.text = { name = "text", dtype = "int64""#,
            r#"inputs.text = { name = "text", dtype = "float32""#,
        )
    });
    let e = match open(&config, 8) {
        Ok(_) => panic!("a float32 text input was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("clip_text.onnx") && e.contains("`text`"), "{e}");
    assert!(e.contains("dtype i64, expected f32"), "{e}");
}

#[test]
fn a_missing_entry_or_tokenizer_is_named() {
    let (_dir, config) = edited_models_file(|t| {
        t.split("[clip_text]")
            .next()
            .expect("text before")
            .to_string()
    });
    let e = match text_embedder_from_config(&config.embedding, &config.perception, false) {
        Ok(_) => panic!("a models file without [clip_text] was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("[clip_text]") && e.contains("models.toml"),
        "{e}"
    );

    let (_dir, config) =
        edited_models_file(|t| t.replace("clip_tokenizer.json", "no_such_tokenizer.json"));
    let e = match open(&config, 8) {
        Ok(_) => panic!("a missing tokenizer was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("no_such_tokenizer.json"), "{e}");
}

#[test]
fn a_tokenizer_without_the_start_token_is_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let tiny = crate_root().join("models/tiny");
    let json = std::fs::read_to_string(tiny.join("clip_tokenizer.json")).expect("tokenizer");
    let renamed = dir.path().join("renamed_tokenizer.json");
    std::fs::write(&renamed, json.replace("<start_of_text>", "<sot>")).expect("write tokenizer");
    let (_models_dir, config) = edited_models_file(|t| {
        t.replace(
            &tiny.join("clip_tokenizer.json").display().to_string(),
            &renamed.display().to_string(),
        )
    });
    let e = match open(&config, 8) {
        Ok(_) => panic!("a tokenizer without <start_of_text> was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("renamed_tokenizer.json") && e.contains("<start_of_text>"),
        "{e}"
    );
}
