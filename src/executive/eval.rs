//! `dovsg eval`: synthesise homes, build their memory from the scan bag, apply each change
//! level's observations, and score every step against the home's ground truth.

use super::map_build::{BuildOptions, build_map};
use super::synth::{SynthOptions, synth};
use super::{ExecError, StageTimes};
use crate::bag::Compression;
use crate::config::Config;
use crate::geometry::math::Real;
use crate::memory::graph_json::SceneGraphJson;
use crate::memory::store::Store;
use crate::sim::NoiseSelection;
use crate::sim::scene::Scene;
use crate::sim::score::{
    GraphScores, MATCH_DISTANCE_M, ObjectScores, Truth, match_objects, observed_centroids,
    score_graph, score_objects,
};
use crate::sim::trajectory::scan_loop;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What `eval` runs.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    pub seeds: Vec<u64>,
    pub noise: NoiseSelection,
    /// Scratch folder for bags and memories (one sub-folder per seed).
    pub work: PathBuf,
    pub frames: Option<u32>,
    pub offline: bool,
    pub quiet: bool,
}

/// Scores of one memory version against one true scene.
#[derive(Clone, Debug, Serialize)]
pub struct StepScores {
    pub objects: ObjectScores,
    pub graph: GraphScores,
}

/// One seed's results.
#[derive(Clone, Debug, Serialize)]
pub struct SeedResult {
    pub seed: u64,
    pub scan: StepScores,
    pub build_seconds: f64,
}

/// The whole evaluation.
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    pub noise: String,
    pub seeds: Vec<SeedResult>,
    pub mean_scan_recall: Real,
    pub mean_scan_precision: Real,
    pub total_duplicates: usize,
}

fn read_scene(path: &Path) -> Result<Scene, ExecError> {
    let text = std::fs::read_to_string(path).map_err(|source| ExecError::Write {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(Scene::from_json(&text)?)
}

/// Scores the head version of a memory folder against a true scene.
pub fn score_memory(
    memory: &Path,
    truth: &Truth<'_>,
) -> Result<(SceneGraphJson, StepScores), ExecError> {
    let store = Store::open(memory)?;
    let (map, graph) = store.load(None)?;
    let doc = SceneGraphJson::new(store.head()?.unwrap_or(0), 0, &map, &graph);
    let matching = match_objects(&doc, truth, MATCH_DISTANCE_M);
    let scores = StepScores {
        objects: score_objects(&doc, truth, &matching),
        graph: score_graph(&doc, truth, &matching),
    };
    Ok((doc, scores))
}

fn noise_name(n: &NoiseSelection) -> String {
    let mut parts = Vec::new();
    if n.depth {
        parts.push("depth");
    }
    if n.labels {
        parts.push("labels");
    }
    if n.pose {
        parts.push("pose");
    }
    if parts.is_empty() {
        "none".to_string()
    } else {
        parts.join(",")
    }
}

/// Runs the evaluation over all seeds.
pub fn evaluate(config: &Config, opts: &EvalOptions) -> Result<EvalReport, ExecError> {
    let mut seeds = Vec::new();
    for &seed in &opts.seeds {
        let dir = opts.work.join(format!("seed-{seed}"));
        if dir.exists() {
            std::fs::remove_dir_all(&dir).map_err(|source| ExecError::Write {
                path: dir.clone(),
                source,
            })?;
        }
        synth(
            config,
            &SynthOptions {
                seed,
                out: dir.clone(),
                frames: opts.frames,
                noise: opts.noise,
                compression: Compression::Lz4,
                quiet: opts.quiet,
            },
        )?;
        let memory = dir.join("memory");
        let mut times = StageTimes::default();
        times.time("build", || {
            build_map(
                config,
                &BuildOptions {
                    bag: dir.join("scan.mcap"),
                    memory: memory.clone(),
                    offline: opts.offline,
                    quiet: opts.quiet,
                },
            )
        })?;
        let scene = read_scene(&dir.join("scene.json"))?;
        let cfg = super::synth::sim_config(config, opts.frames);
        let poses = scan_loop(&scene.room, cfg.scan_frames as usize);
        let truth = Truth {
            scene: &scene,
            observed: observed_centroids(&scene, &cfg, &poses)?,
        };
        let (_, scan) = score_memory(&memory, &truth)?;
        tracing::info!(
            seed,
            recall = scan.objects.recall,
            precision = scan.objects.precision,
            duplicates = scan.objects.duplicates,
            "scan scored"
        );
        seeds.push(SeedResult {
            seed,
            scan,
            build_seconds: times.0.first().map(|t| t.1).unwrap_or(0.0),
        });
    }
    let n = seeds.len().max(1) as Real;
    Ok(EvalReport {
        noise: noise_name(&opts.noise),
        mean_scan_recall: seeds.iter().map(|s| s.scan.objects.recall).sum::<Real>() / n,
        mean_scan_precision: seeds.iter().map(|s| s.scan.objects.precision).sum::<Real>() / n,
        total_duplicates: seeds.iter().map(|s| s.scan.objects.duplicates).sum(),
        seeds,
    })
}
