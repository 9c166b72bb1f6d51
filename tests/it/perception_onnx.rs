//! The ONNX chain (RAM -> Grounding DINO -> SAM 2, CLIP image features) on the tiny models of
//! `models/tiny/` against `models/tiny/reference.json`, which `models/tiny/reference.py` wrote
//! from its own numpy + Pillow implementation of the upstream pre- and post-processing and
//! Python onnxruntime: the tags and class list, the prompt tokens, every box (1e-4 px), score,
//! class and mask (SHA-256 of the whole mask) and every fused CLIP feature (cosine >= 0.99999)
//! must agree. And models of the wrong signature are refused naming the file and the tensor.

use crate::common::onnx::{crate_root, tiny_config};
use dovsg::config::TaggerKind;
use dovsg::geometry::image::RgbImage;
use dovsg::perception::onnx::{ClipImageEmbedder, ModelsFile, OnnxChain};
use dovsg::perception::{
    FramePerception, HashedTextEmbedder, PerceptionError, cosine, embed_detections,
};
use sha2::{Digest, Sha256};

#[derive(serde::Deserialize)]
struct Reference {
    lists: Lists,
    fixtures: Vec<Fixture>,
}

#[derive(serde::Deserialize)]
struct Lists {
    remove_substrings: Vec<String>,
    add_classes: Vec<String>,
}

#[derive(serde::Deserialize)]
struct Fixture {
    file: String,
    width: u32,
    height: u32,
    tags: Vec<String>,
    classes: Vec<String>,
    caption: String,
    input_ids: Vec<i64>,
    position_ids: Vec<i64>,
    detections: Vec<RefDetection>,
}

#[derive(serde::Deserialize)]
struct RefDetection {
    #[serde(rename = "box")]
    bbox: [f32; 4],
    score: f32,
    class: String,
    mask_area: u64,
    mask_sha256: String,
    feature: Vec<f32>,
}

fn reference() -> Reference {
    let path = crate_root().join("models/tiny/reference.json");
    let text = std::fs::read_to_string(&path).expect("models/tiny/reference.json is committed");
    serde_json::from_str(&text).expect("reference layout")
}

fn load_png(path: &std::path::Path) -> RgbImage {
    let file = std::fs::File::open(path).expect("fixture PNG is committed");
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .expect("PNG header");
    let mut buf = vec![0; reader.output_buffer_size().expect("PNG size")];
    let info = reader.next_frame(&mut buf).expect("PNG data");
    assert_eq!(info.color_type, png::ColorType::Rgb, "fixtures are RGB");
    buf.truncate(info.buffer_size());
    RgbImage {
        width: info.width,
        height: info.height,
        data: buf,
    }
}

fn mask_digest(d: &dovsg::perception::Detection, w: u32, h: u32) -> String {
    let mut bytes = vec![0u8; (w * h) as usize];
    for (u, v) in d.mask.pixels() {
        bytes[(v * w + u) as usize] = 1;
    }
    format!("{:x}", Sha256::digest(&bytes))
}

#[test]
fn the_chain_matches_the_python_reference_on_every_fixture() -> Result<(), PerceptionError> {
    let config = tiny_config();
    let r = reference();
    // The reference used DovSG's class-list rules, which are the config defaults.
    assert_eq!(
        config.perception.remove_substrings,
        r.lists.remove_substrings
    );
    assert_eq!(config.perception.add_classes, r.lists.add_classes);
    let mut chain = OnnxChain::load(&config.perception)?;
    let file = ModelsFile::load(&crate_root().join("models/tiny/models.toml"))?;
    let clip_entry = file
        .clip_image
        .as_ref()
        .expect("tiny models file has clip_image");
    let clip = ClipImageEmbedder::open(clip_entry, &config.perception.onnx)?;
    let text = HashedTextEmbedder::new();
    let mut total = 0;
    for fx in &r.fixtures {
        let image = load_png(&crate_root().join("models/tiny").join(&fx.file));
        assert_eq!((image.width, image.height), (fx.width, fx.height));
        let classes = chain.classes(&image)?;
        assert_eq!(
            classes, fx.classes,
            "{}: class list (tags {:?})",
            fx.file, fx.tags
        );
        let prompt = chain.detector().prompt(&classes)?;
        assert_eq!(prompt.caption, fx.caption, "{}", fx.file);
        assert_eq!(prompt.input_ids, fx.input_ids, "{}: token ids", fx.file);
        assert_eq!(
            prompt.position_ids, fx.position_ids,
            "{}: position ids",
            fx.file
        );

        let mut dets = chain.perceive(&image)?;
        assert_eq!(dets.len(), fx.detections.len(), "{}: detections", fx.file);
        embed_detections(&image, &mut dets, &clip, &text, &config.embedding)?;
        for (k, (got, want)) in dets.iter().zip(&fx.detections).enumerate() {
            let b = [
                got.bbox.x_min,
                got.bbox.y_min,
                got.bbox.x_max,
                got.bbox.y_max,
            ];
            for (g, w) in b.iter().zip(&want.bbox) {
                assert!(
                    (g - w).abs() <= 1e-4,
                    "{} #{k}: box {b:?} vs {:?}",
                    fx.file,
                    want.bbox
                );
            }
            assert!(
                (got.score - want.score).abs() <= 1e-6,
                "{} #{k}: score",
                fx.file
            );
            assert_eq!(got.class_name, want.class, "{} #{k}: class", fx.file);
            assert_eq!(
                got.mask.area(),
                want.mask_area,
                "{} #{k}: mask area",
                fx.file
            );
            assert_eq!(
                mask_digest(got, fx.width, fx.height),
                want.mask_sha256,
                "{} #{k}: mask pixels",
                fx.file
            );
            let f = got
                .image_feature
                .as_ref()
                .expect("every reference detection has pixels");
            let c = cosine(f, &want.feature);
            assert!(c >= 0.99999, "{} #{k}: CLIP feature cosine {c}", fx.file);
        }
        total += dets.len();
    }
    assert!(
        total >= 15,
        "the fixtures exercise the chain: {total} detections"
    );
    let times = chain.stage_times();
    let stages: Vec<&str> = times.iter().map(|t| t.stage.as_str()).collect();
    assert_eq!(stages, ["tagger", "detector", "segmenter"]);
    Ok(())
}

#[test]
fn a_fixed_vocabulary_replaces_the_tagger() -> Result<(), PerceptionError> {
    let mut config = tiny_config();
    config.perception.tagger = TaggerKind::None;
    config.perception.fixed_classes = vec!["chair".into(), "television".into()];
    let mut chain = OnnxChain::load(&config.perception)?;
    let r = reference();
    let image = load_png(&crate_root().join("models/tiny").join(&r.fixtures[0].file));
    let dets = chain.perceive(&image)?;
    assert_eq!(chain.last_classes(), ["chair", "television"]);
    assert!(
        dets.iter()
            .all(|d| d.class_name == "chair" || d.class_name == "television")
    );
    let stages: Vec<String> = chain.stage_times().into_iter().map(|t| t.stage).collect();
    assert!(!stages.contains(&"tagger".to_string()), "{stages:?}");
    Ok(())
}

/// A models file for the tiny models with one entry's file swapped for `bad`.
fn with_bad(section: &str, bad: &str) -> (tempfile::TempDir, dovsg::config::Config) {
    let mut config = tiny_config();
    let dir = tempfile::tempdir().expect("temp dir");
    let tiny = crate_root().join("models/tiny");
    let text = std::fs::read_to_string(tiny.join("models.toml")).expect("tiny models file");
    let mut out = String::new();
    let mut current = String::new();
    for line in text.lines() {
        if line.starts_with('[') {
            current = line.trim_matches(['[', ']']).to_string();
        }
        let line = if let Some(rest) = line.strip_prefix("file = ") {
            let name = rest.trim_matches('"');
            let path = if current == section {
                tiny.join("bad").join(bad)
            } else {
                tiny.join(name)
            };
            format!("file = \"{}\"", path.display())
        } else if let Some(rest) = line.strip_prefix("tokenizer = ") {
            format!(
                "tokenizer = \"{}\"",
                tiny.join(rest.trim_matches('"')).display()
            )
        } else if let Some((key, rest)) = line.split_once(" = \"")
            && (key == "tags" || key == "thresholds")
        {
            format!(
                "{key} = \"{}\"",
                tiny.join(rest.trim_end_matches('"')).display()
            )
        } else {
            line.to_string()
        };
        out += &line;
        out += "\n";
    }
    let path = dir.path().join("models.toml");
    std::fs::write(&path, out).expect("write models file");
    config.perception.models = path;
    (dir, config)
}

#[test]
fn models_of_the_wrong_signature_are_refused_naming_file_and_tensor() {
    let cases = [
        ("detector", "detector_renamed_input_ids.onnx", "input_ids"),
        ("tagger", "tagger_float64_input.onnx", "image"),
        ("tagger", "not_onnx.onnx", "not_onnx.onnx"),
    ];
    for (section, bad, tensor) in cases {
        let (_dir, config) = with_bad(section, bad);
        let e = match OnnxChain::load(&config.perception) {
            Ok(_) => panic!("{bad} was accepted"),
            Err(e) => e.to_string(),
        };
        assert!(e.contains(bad), "{bad}: {e}");
        assert!(e.contains(tensor), "{bad}: {e}");
    }
    let (_dir, config) = with_bad("clip_image", "clip_image_rank3_input.onnx");
    let file = ModelsFile::load(&config.perception.models).expect("models file");
    let entry = file.clip_image.as_ref().expect("clip entry");
    let e = match ClipImageEmbedder::open(entry, &config.perception.onnx) {
        Ok(_) => panic!("the rank-3 CLIP input was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("clip_image_rank3_input.onnx") && e.contains("`image`"),
        "{e}"
    );
    assert!(e.contains("rank 3"), "{e}");
}

#[test]
fn a_missing_runtime_library_is_an_error_not_a_panic() {
    let mut config = tiny_config();
    config.perception.onnx.library = "/nonexistent/libonnxruntime.so.1.32.0".into();
    // The process may hold the real library already (one per process): then the message says
    // so; otherwise it says the file is missing. Either names the path and never panics.
    let e = match OnnxChain::load(&config.perception) {
        Ok(_) => panic!("a missing library was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("/nonexistent/libonnxruntime.so.1.32.0"), "{e}");
}

fn synth_home(dir: &std::path::Path) -> std::path::PathBuf {
    use dovsg::bag::Compression;
    use dovsg::jobs::synth::{SynthOptions, synth};
    use dovsg::sim::NoiseSelection;
    let out = dir.join("home");
    synth(
        &dovsg::config::Config::default(),
        &SynthOptions {
            seed: 5,
            out: out.clone(),
            frames: Some(12),
            noise: NoiseSelection::none(),
            compression: Compression::Lz4,
            quiet: true,
            png_frames: Vec::new(),
        },
    )
    .expect("synth");
    out
}

fn config_file(dir: &std::path::Path, models: &std::path::Path, extra: &str) -> std::path::PathBuf {
    let path = dir.join("onnx.toml");
    let text = format!(
        "[perception]\nbackend = \"onnx\"\nmodels = \"{}\"\n{extra}\n[embedding]\nimage_backend = \"clip\"\n",
        models.display()
    );
    std::fs::write(&path, text).expect("write config");
    path
}

fn dovsg(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_dovsg"))
        .args(["--log", "warn"])
        .args(args)
        .output()
        .expect("run dovsg")
}

/// `perception.backend = "onnx"`: `map build` runs the chain on the colour frames of a bag that
/// carries no detections, and CLIP gives the image features; a model of the wrong signature
/// exits 2 naming the file and the tensor, before any frame is read.
#[test]
fn map_build_runs_the_chain_itself_and_refuses_a_bad_model() {
    let _ = tiny_config();
    let dir = tempfile::tempdir().expect("tempdir");
    let home = synth_home(dir.path());
    let bag = home.join("scan.mcap");
    let tiny = crate_root().join("models/tiny/models.toml");
    let config = config_file(dir.path(), &tiny, "");
    let memory = dir.path().join("memory");
    let args = |config: &std::path::Path, memory: &std::path::Path| -> Vec<String> {
        [
            "map",
            "build",
            "--bag",
            &bag.display().to_string(),
            "--memory",
            &memory.display().to_string(),
            "--config",
            &config.display().to_string(),
            "--offline",
            "--quiet",
            "--json",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let a = args(&config, &memory);
    let out = dovsg(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "map build failed: {stderr}");
    let summary: serde_json::Value =
        serde_json::from_slice(&out.stdout).expect("map build prints JSON");
    let input = summary["filters"]["input"].as_u64().unwrap_or(0);
    let kept = summary["filters"]["kept"].as_u64().unwrap_or(0);
    assert!(input > 0 && kept > 0, "the chain's detections: {summary}");
    assert!(summary["keyframes"].as_u64().unwrap_or(0) > 0, "{summary}");

    // The same chain as a service: `perceive` writes the detections into a copy of the bag
    // (replacing the synthetic labels), and `map build` maps them with the `labels` backend.
    let perceived = dir.path().join("perceived.mcap");
    let out = dovsg(&[
        "--config",
        &config.display().to_string(),
        "perceive",
        "--bag",
        &bag.display().to_string(),
        "--out",
        &perceived.display().to_string(),
        "--replace",
        "--quiet",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "perceive failed: {stderr}");
    for stage in ["tagger", "detector", "segmenter"] {
        assert!(
            stderr.contains(stage),
            "per-stage times on stderr: {stderr}"
        );
    }
    let labels_config = dir.path().join("labels.toml");
    std::fs::write(&labels_config, "[perception]\nbackend = \"labels\"\n").expect("config");
    let mut a = args(&labels_config, &dir.path().join("memory-labels"));
    a[3] = perceived.display().to_string();
    let out = dovsg(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "map build on the perceived bag: {stderr}"
    );
    let from_bag: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    // The service and the in-process chain saw the same frames and detected the same things.
    assert_eq!(
        from_bag["filters"]["input"], summary["filters"]["input"],
        "{from_bag}"
    );

    // A missing runtime library: exit 2 naming it and how to fetch it.
    let config = config_file(
        dir.path(),
        &tiny,
        "[perception.onnx]\nlibrary = \"/nonexistent/libonnxruntime.so.1.32.0\"\n",
    );
    let a = args(&config, &dir.path().join("memory-nolib"));
    let out = dovsg(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("/nonexistent/libonnxruntime.so.1.32.0")
            && stderr.contains("fetch_onnxruntime.sh"),
        "{stderr}"
    );

    let (_bad_dir, bad) = with_bad("detector", "detector_renamed_input_ids.onnx");
    let config = config_file(dir.path(), &bad.perception.models, "");
    let a = args(&config, &dir.path().join("memory-bad"));
    let out = dovsg(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("detector_renamed_input_ids.onnx") && stderr.contains("input_ids"),
        "{stderr}"
    );
}
