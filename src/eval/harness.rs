//! `dovsg eval`: synthesise homes, build their memory from the scan bag, apply each change
//! level's observations, and score every step against the home's ground truth.

use crate::bag::Compression;
use crate::config::Config;
use crate::eval::score::{
    ChangeInput, ChangeRules, ChangeScores, ChangeTally, GraphScores, MATCH_DISTANCE_M, Matching,
    ObjectScores, Truth, local_sga, match_objects, observed_centroids, score_changes, score_graph,
    score_objects, seen_by_views,
};
use crate::geometry::math::{Iso3, Real};
use crate::jobs::build::{BuildOptions, build_map};
use crate::jobs::synth::{SynthOptions, synth};
use crate::jobs::update::{UpdateOptions, update_memory};
use crate::jobs::{JobError, StageTimes};
use crate::memory::graph_json::SceneGraphJson;
use crate::sim::ChangeLevel;
use crate::sim::NoiseSelection;
use crate::sim::change::ChangeWhat;
use crate::sim::scene::Scene;
use crate::sim::trajectory::scan_loop;
use crate::store::Store;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// What `eval` runs.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    pub seeds: Vec<u64>,
    pub noise: NoiseSelection,
    /// Levels scored; every level up to the last one given is applied (they build on each
    /// other), the others are applied without being scored.
    pub levels: Vec<ChangeLevel>,
    /// Scratch folder for bags and memories (one sub-folder per seed).
    pub work: PathBuf,
    pub frames: Option<u32>,
    pub offline: bool,
    pub quiet: bool,
    /// Also write the report as JSON to this file.
    pub json_out: Option<PathBuf>,
    /// Seeds evaluated at once (threads); 1 = one after the other.
    pub jobs: usize,
}

/// Scores of one memory version against one true scene.
#[derive(Clone, Debug, Serialize)]
pub struct StepScores {
    pub objects: ObjectScores,
    pub graph: GraphScores,
}

/// One level of one seed.
#[derive(Clone, Debug, Serialize)]
pub struct LevelResult {
    pub level: String,
    pub scores: StepScores,
    pub changes: ChangeScores,
    /// SGA over the changed part of the graph only (see `score::local_sga`).
    pub local_sga: bool,
    pub update_seconds: f64,
    /// The update was refused by a guard (and the memory kept).
    pub refused: Option<String>,
    pub removed: usize,
    pub added: usize,
    pub reidentified: usize,
}

/// One scored step of a seed (the scan, or a level after its update), as an observer sees it.
pub struct Step<'a> {
    pub name: &'a str,
    pub memory: &'a Path,
    pub doc: &'a SceneGraphJson,
    pub scores: &'a StepScores,
    pub changes: Option<&'a ChangeScores>,
    /// The truth the step was scored against, and the mapped-to-true matching.
    pub truth: &'a Truth<'a>,
    pub matching: &'a Matching,
}

/// One seed's results.
#[derive(Clone, Debug, Serialize)]
pub struct SeedResult {
    pub seed: u64,
    pub scan: StepScores,
    pub build_seconds: f64,
    pub levels: Vec<LevelResult>,
}

/// Per-level aggregate over seeds.
#[derive(Clone, Debug, Serialize)]
pub struct LevelSummary {
    pub level: String,
    pub seeds: usize,
    /// Pooled SCDA: correct changes / (all changes + invented objects), all seeds together.
    pub scda: Real,
    /// Per change kind, pooled over seeds.
    pub by_kind: BTreeMap<String, ChangeTally>,
    /// Objects the updates created that match no true object, all seeds.
    pub invented: usize,
    /// Moved or removed objects with a mapped copy left at the old place, all seeds.
    pub stale_copies: usize,
    /// Share of seeds whose updated graph is exactly right.
    pub sga: Real,
    /// Share of seeds whose changed part of the graph is exactly right.
    pub local_sga: Real,
    pub object_recall: Real,
    pub object_precision: Real,
    pub edge_precision: Real,
    pub edge_recall: Real,
    pub mean_update_seconds: f64,
}

/// The whole evaluation.
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    pub noise: String,
    pub seeds: Vec<SeedResult>,
    pub scan_recall: Real,
    pub scan_precision: Real,
    pub scan_duplicates: usize,
    pub scan_sga: Real,
    pub scan_edge_precision: Real,
    pub scan_edge_recall: Real,
    pub levels: Vec<LevelSummary>,
}

fn read_scene(path: &Path) -> Result<Scene, JobError> {
    let text = std::fs::read_to_string(path).map_err(crate::jobs::read_error(path))?;
    Ok(Scene::from_json(&text)?)
}

/// One home of a measurement: the memory built from its scan, and its truth.
pub struct ScannedHome {
    pub memory: PathBuf,
    pub scene: Scene,
}

/// Synthesises home `seed` into `dir` (removed first when it exists) and builds the memory of
/// its scan in `dir/memory`: where `eval --grasp` and `eval --tasks` start from.
pub fn scanned_home(
    config: &Config,
    dir: &Path,
    seed: u64,
    frames: Option<u32>,
    noise: NoiseSelection,
    offline: bool,
    quiet: bool,
) -> Result<ScannedHome, JobError> {
    if dir.exists() {
        std::fs::remove_dir_all(dir).map_err(crate::jobs::write_error(dir))?;
    }
    synth(
        config,
        &SynthOptions {
            seed,
            out: dir.to_path_buf(),
            frames,
            noise,
            compression: Compression::Lz4,
            quiet,
            png_frames: Vec::new(),
        },
    )?;
    let memory = dir.join("memory");
    build_map(
        config,
        &BuildOptions {
            bag: dir.join("scan.mcap"),
            memory: memory.clone(),
            offline,
            quiet,
            strict: false,
        },
    )?;
    Ok(ScannedHome {
        memory,
        scene: read_scene(&dir.join("scene.json"))?,
    })
}

/// Writes `report` as pretty JSON to `path` when given (`--json-out`).
pub fn write_json_out<T: Serialize>(path: Option<&Path>, report: &T) -> Result<(), JobError> {
    let Some(path) = path else {
        return Ok(());
    };
    let text = serde_json::to_string_pretty(report).map_err(|source| JobError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    std::fs::write(path, text).map_err(crate::jobs::write_error(path))
}

/// Scores the head version of a memory folder against a true scene.
pub fn score_memory(
    memory: &Path,
    truth: &Truth<'_>,
) -> Result<(SceneGraphJson, Matching, StepScores), JobError> {
    let store = Store::open(memory)?;
    let (map, graph) = store.load(None)?;
    let doc = SceneGraphJson::new(store.head()?.unwrap_or(0), 0, &map, &graph);
    let matching = match_objects(&doc, truth, MATCH_DISTANCE_M);
    let scores = StepScores {
        objects: score_objects(&doc, truth, &matching),
        graph: score_graph(&doc, truth, &matching),
    };
    // Why a true object went unmatched: where the scorer looked, and the nearest mapped object
    // of its class (`--log debug`).
    for t in truth
        .expected()
        .iter()
        .filter(|t| matching.missed.contains(&t.id))
    {
        let at = truth.centroid(t);
        let nearest = doc
            .objects
            .iter()
            .filter(|m| m.class == t.class)
            .map(|m| (crate::eval::score::dist(&m.centroid, &at), m.id, m.centroid))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        tracing::debug!(
            true_id = t.id,
            class = %t.class,
            observed_centroid = ?at,
            nearest = ?nearest,
            "missed"
        );
    }
    Ok((doc, matching, scores))
}

/// The object ids of a memory's head version (none for an empty store).
fn memory_object_ids(memory: &Path) -> Result<BTreeSet<u32>, JobError> {
    let store = Store::open(memory)?;
    let (map, _) = store.load(None)?;
    Ok(map.objects.keys().copied().collect())
}

pub fn noise_name(n: &NoiseSelection) -> String {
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

fn mean(values: impl Iterator<Item = Real>) -> Real {
    let v: Vec<Real> = values.collect();
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<Real>() / v.len() as Real
    }
}

/// The camera poses a perfect map has seen each object's current surface from.
#[derive(Clone, Debug, PartialEq)]
struct SurfaceViews {
    /// For every object no level changed: the scan and every level's views so far.
    untouched: Vec<Iso3>,
    /// For the objects a level changed (moved, added, revealed), grouped by that level: the
    /// views of that level and of the levels after it.
    since_change: Vec<(Vec<u32>, Vec<Iso3>)>,
}

/// Splits the views so far (`levels[i]` are level i's views, the last one the level scored)
/// by each object's last change (`changed_at`: object -> level index).
fn surface_views(
    scan: &[Iso3],
    levels: &[Vec<Iso3>],
    changed_at: &BTreeMap<u32, usize>,
) -> SurfaceViews {
    let mut untouched = scan.to_vec();
    untouched.extend(levels.iter().flatten().copied());
    let mut by_level: BTreeMap<usize, Vec<u32>> = BTreeMap::new();
    for (&id, &at) in changed_at {
        by_level.entry(at).or_default().push(id);
    }
    let since_change = by_level
        .into_iter()
        .map(|(at, ids)| (ids, levels.iter().skip(at).flatten().copied().collect()))
        .collect();
    SurfaceViews {
        untouched,
        since_change,
    }
}

/// One seed: synthesise, build, score the scan, then apply and score each level.
pub fn evaluate_seed(
    config: &Config,
    opts: &EvalOptions,
    seed: u64,
    observer: &mut dyn FnMut(&Step<'_>) -> Result<(), JobError>,
) -> Result<SeedResult, JobError> {
    let dir = opts.work.join(format!("seed-{seed}"));
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(|source| JobError::Write {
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
            png_frames: Vec::new(),
        },
    )?;
    let cfg = crate::jobs::synth::sim_config(config, opts.frames);
    let plan = crate::sim::record::plan(seed, &cfg)?;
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
                strict: false,
            },
        )
    })?;
    let scene = read_scene(&dir.join("scene.json"))?;
    let scan_poses = scan_loop(&scene.room, cfg.scan_frames as usize);
    let truth = Truth {
        scene: &scene,
        observed: observed_centroids(&scene, &cfg, &scan_poses)?,
    };
    let (doc, matching, scan) = score_memory(&memory, &truth)?;
    observer(&Step {
        name: "scan",
        memory: &memory,
        doc: &doc,
        scores: &scan,
        changes: None,
        truth: &truth,
        matching: &matching,
    })?;
    let last = opts
        .levels
        .iter()
        .filter_map(|l| ChangeLevel::ALL.iter().position(|x| x == l))
        .max();
    let mut levels = Vec::new();
    let mut level_views: Vec<Vec<Iso3>> = Vec::new();
    let mut changed_at: BTreeMap<u32, usize> = BTreeMap::new();
    let mut known: BTreeSet<u32> = scene
        .objects
        .iter()
        .filter(|o| o.visible)
        .map(|o| o.id)
        .collect();
    for lv in plan.levels.iter().take(last.map_or(0, |i| i + 1)) {
        let name = lv.level.name();
        let ids_before = memory_object_ids(&memory)?;
        let mut t = StageTimes::default();
        let outcome = t.time("update", || {
            update_memory(
                config,
                &UpdateOptions {
                    bag: dir.join(name).join("obs.mcap"),
                    memory: memory.clone(),
                    offline: opts.offline,
                    quiet: opts.quiet,
                    force: false,
                    strict: false,
                },
            )
        });
        let (refused, removed, added, reidentified) = match outcome {
            Ok(s) => (
                None,
                s.update.removed.len(),
                s.update.added.len(),
                s.update.reidentified.len(),
            ),
            Err(JobError::Update(e)) => (Some(e.to_string()), 0, 0, 0),
            Err(e) => return Err(e),
        };
        // A memory keeps what it has once been shown: an object the scan loop saw stays
        // expected after a change hides it from that loop (a handle on a door that swung
        // open), until it is really gone from the home.
        let mut level_scene = lv.scene.clone();
        for o in &mut level_scene.objects {
            if known.contains(&o.id) && !o.hidden {
                o.visible = true;
            }
        }
        // A perfect map holds each surface as seen by every view since the object last
        // changed: the scan and all levels so far for an object nobody touched (the legs of a
        // table seen in an earlier level stay in the map), only the views from its change on
        // for one moved, added or revealed.
        let level_index = level_views.len();
        level_views.push(lv.views.iter().map(|v| v.map_from_camera_link).collect());
        for c in &lv.changes {
            if c.what != ChangeWhat::Opened {
                changed_at.insert(c.object_id, level_index);
            }
        }
        let sets = surface_views(&scan_poses, &level_views, &changed_at);
        // What the level views have seen is expected from then on, by the scan's own rule
        // (a chair under a table that the scan loop never saw, found by a wrist view).
        let mut seen = seen_by_views(&level_scene, &cfg, &sets.untouched[scan_poses.len()..])?;
        for (objects, views) in &sets.since_change {
            let in_views = seen_by_views(&level_scene, &cfg, views)?;
            for id in objects {
                seen.remove(id);
                if in_views.contains(id) {
                    seen.insert(*id);
                }
            }
        }
        for o in &mut level_scene.objects {
            if seen.contains(&o.id) && !o.hidden {
                o.visible = true;
            }
        }
        known.extend(
            level_scene
                .objects
                .iter()
                .filter(|o| o.visible)
                .map(|o| o.id),
        );
        if !opts.levels.contains(&lv.level) {
            continue;
        }
        let mut observed = observed_centroids(&level_scene, &cfg, &sets.untouched)?;
        for (objects, views) in &sets.since_change {
            let after_change = observed_centroids(&level_scene, &cfg, views)?;
            for id in objects {
                if let Some(at) = after_change.get(id) {
                    observed.insert(*id, *at);
                }
            }
        }
        let truth = Truth {
            scene: &level_scene,
            observed,
        };
        let (doc, matching, scores) = score_memory(&memory, &truth)?;
        let changes = score_changes(
            &ChangeInput {
                map: &doc,
                truth: &truth,
                matching: &matching,
                changes: &lv.changes,
                ids_before: &ids_before,
                refused: refused.is_some(),
            },
            &ChangeRules::default(),
        );
        let local = local_sga(&doc, &truth, &matching, &lv.changes);
        observer(&Step {
            name,
            memory: &memory,
            doc: &doc,
            scores: &scores,
            changes: Some(&changes),
            truth: &truth,
            matching: &matching,
        })?;
        tracing::info!(
            seed,
            level = name,
            scda = changes.scda,
            sga = scores.graph.sga,
            "level scored"
        );
        levels.push(LevelResult {
            level: name.to_string(),
            scores,
            changes,
            local_sga: local,
            update_seconds: t.0.first().map(|x| x.1).unwrap_or(0.0),
            refused,
            removed,
            added,
            reidentified,
        });
    }
    tracing::info!(
        seed,
        recall = scan.objects.recall,
        precision = scan.objects.precision,
        "scan scored"
    );
    Ok(SeedResult {
        seed,
        scan,
        build_seconds: times.0.first().map(|t| t.1).unwrap_or(0.0),
        levels,
    })
}

/// `run(seed)` for every seed of `opts`, on up to `opts.jobs` threads (each seed has its own
/// work folder and shares nothing with the others). Results come back in seed order; the first
/// error in seed order wins, and a failed seed stops the threads from taking new ones.
pub fn run_seeds<T: Send>(
    opts: &EvalOptions,
    run: impl Fn(u64) -> Result<T, JobError> + Sync,
) -> Result<Vec<T>, JobError> {
    let jobs = opts.jobs.clamp(1, opts.seeds.len().max(1));
    if jobs == 1 {
        return opts.seeds.iter().map(|&s| run(s)).collect();
    }
    let next = std::sync::atomic::AtomicUsize::new(0);
    let failed = std::sync::atomic::AtomicBool::new(false);
    let slots: Vec<std::sync::Mutex<Option<Result<T, JobError>>>> = opts
        .seeds
        .iter()
        .map(|_| std::sync::Mutex::new(None))
        .collect();
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| {
                while !failed.load(std::sync::atomic::Ordering::Relaxed) {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(&seed) = opts.seeds.get(i) else {
                        break;
                    };
                    let result = run(seed);
                    if result.is_err() {
                        failed.store(true, std::sync::atomic::Ordering::Relaxed);
                    }
                    if let Ok(mut slot) = slots[i].lock() {
                        *slot = Some(result);
                    }
                }
            });
        }
    });
    let mut out = Vec::with_capacity(slots.len());
    for slot in slots {
        match slot.into_inner().ok().flatten() {
            Some(Ok(v)) => out.push(v),
            Some(Err(e)) => return Err(e),
            // A seed not taken after a failure: the failure's slot is returned when reached.
            None => continue,
        }
    }
    Ok(out)
}

/// Runs the evaluation over all seeds.
pub fn evaluate(config: &Config, opts: &EvalOptions) -> Result<EvalReport, JobError> {
    let report = evaluate_seeds(config, opts)?;
    write_json_out(opts.json_out.as_deref(), &report)?;
    Ok(report)
}

impl crate::jobs::Report for EvalReport {
    fn text(&self) -> String {
        self.to_text()
    }
}

fn evaluate_seeds(config: &Config, opts: &EvalOptions) -> Result<EvalReport, JobError> {
    let seeds = run_seeds(opts, |seed| {
        evaluate_seed(config, opts, seed, &mut |_| Ok(()))
    })?;
    let mut levels = Vec::new();
    for l in ChangeLevel::ALL.iter().filter(|l| opts.levels.contains(l)) {
        let rs: Vec<&LevelResult> = seeds
            .iter()
            .flat_map(|s| s.levels.iter())
            .filter(|r| r.level == l.name())
            .collect();
        let mut by_kind: BTreeMap<String, ChangeTally> = BTreeMap::new();
        for (k, t) in rs.iter().flat_map(|r| r.changes.by_kind.iter()) {
            let e = by_kind.entry(k.clone()).or_default();
            e.total += t.total;
            e.correct += t.correct;
        }
        let total: usize = by_kind.values().map(|t| t.total).sum();
        let correct: usize = by_kind.values().map(|t| t.correct).sum();
        let invented: usize = rs.iter().map(|r| r.changes.invented.len()).sum();
        levels.push(LevelSummary {
            level: l.name().to_string(),
            seeds: rs.len(),
            scda: crate::eval::score::ratio(correct, total + invented),
            by_kind,
            invented,
            stale_copies: rs.iter().map(|r| r.changes.stale_copies).sum(),
            sga: mean(
                rs.iter()
                    .map(|r| if r.scores.graph.sga { 1.0 } else { 0.0 }),
            ),
            local_sga: mean(rs.iter().map(|r| if r.local_sga { 1.0 } else { 0.0 })),
            object_recall: mean(rs.iter().map(|r| r.scores.objects.recall)),
            object_precision: mean(rs.iter().map(|r| r.scores.objects.precision)),
            edge_precision: mean(rs.iter().map(|r| r.scores.graph.edge_precision)),
            edge_recall: mean(rs.iter().map(|r| r.scores.graph.edge_recall)),
            mean_update_seconds: if rs.is_empty() {
                0.0
            } else {
                rs.iter().map(|r| r.update_seconds).sum::<f64>() / rs.len() as f64
            },
        });
    }
    Ok(EvalReport {
        noise: noise_name(&opts.noise),
        scan_recall: mean(seeds.iter().map(|s| s.scan.objects.recall)),
        scan_precision: mean(seeds.iter().map(|s| s.scan.objects.precision)),
        scan_duplicates: seeds.iter().map(|s| s.scan.objects.duplicates).sum(),
        scan_sga: mean(
            seeds
                .iter()
                .map(|s| if s.scan.graph.sga { 1.0 } else { 0.0 }),
        ),
        scan_edge_precision: mean(seeds.iter().map(|s| s.scan.graph.edge_precision)),
        scan_edge_recall: mean(seeds.iter().map(|s| s.scan.graph.edge_recall)),
        seeds,
        levels,
    })
}

/// The paper's Table I figures as the issue states them (ranges over the three levels).
pub const PAPER_SCDA: &str = "93-95 %";
pub const PAPER_SGA: &str = "84-89 %";

impl EvalReport {
    /// The per-seed scan table and the Table-I-shaped level table, as text.
    pub fn to_text(&self) -> String {
        let mut out = format!("noise: {}\n\nscan (object map + scene graph)\n", self.noise);
        out.push_str(&format!(
            "{:>5} {:>7} {:>7} {:>5} {:>5} {:>7} {:>5} {:>6} {:>6}  missed / extra\n",
            "seed", "recall", "prec", "dups", "objs", "err_cm", "SGA", "edgeP", "edgeR"
        ));
        for s in &self.seeds {
            let o = &s.scan.objects;
            out.push_str(&format!(
                "{:>5} {:>7.3} {:>7.3} {:>5} {:>5} {:>7.1} {:>5} {:>6.3} {:>6.3}  {:?} / {:?}\n",
                s.seed,
                o.recall,
                o.precision,
                o.duplicates,
                o.mapped,
                o.mean_centroid_error_m * 100.0,
                if s.scan.graph.sga { 1 } else { 0 },
                s.scan.graph.edge_precision,
                s.scan.graph.edge_recall,
                o.missed_classes,
                o.false_positive_classes
            ));
        }
        out.push_str(&format!(
            "mean: recall {:.3}, precision {:.3}, duplicates {}, SGA {:.3}, edge P {:.3} R {:.3}\n",
            self.scan_recall,
            self.scan_precision,
            self.scan_duplicates,
            self.scan_sga,
            self.scan_edge_precision,
            self.scan_edge_recall
        ));
        if !self.levels.is_empty() {
            out.push_str("\ndynamic update (shaped like the paper's Table I)\n");
            out.push_str(&format!(
                "{:<11} {:>5} {:>9} {:>11} {:>8} {:>10} {:>10} {:>7} {:>7} {:>7} {:>7} {:>9}\n",
                "level",
                "seeds",
                "SCDA",
                "paper SCDA",
                "SGA",
                "paper SGA",
                "SGA local",
                "objR",
                "objP",
                "edgeP",
                "edgeR",
                "update_s"
            ));
            for l in &self.levels {
                out.push_str(&format!(
                    "{:<11} {:>5} {:>8.1}% {:>11} {:>7.1}% {:>10} {:>9.1}% {:>7.3} {:>7.3} {:>7.3} {:>7.3} {:>9.2}\n",
                    l.level,
                    l.seeds,
                    100.0 * l.scda,
                    PAPER_SCDA,
                    100.0 * l.sga,
                    PAPER_SGA,
                    100.0 * l.local_sga,
                    l.object_recall,
                    l.object_precision,
                    l.edge_precision,
                    l.edge_recall,
                    l.mean_update_seconds
                ));
            }
            out.push_str(&format!(
                "\nper change kind (SCDA; invented objects count against the level)\n{:<11} {:>13} {:>13} {:>13} {:>13} {:>13} {:>9} {:>6}\n",
                "level", "moved", "added", "removed", "opened", "revealed", "invented", "stale"
            ));
            for l in &self.levels {
                let kind = |k: &str| {
                    l.by_kind.get(k).map_or("-".to_string(), |t| {
                        format!(
                            "{}/{} {:>3.0}%",
                            t.correct,
                            t.total,
                            100.0 * crate::eval::score::ratio(t.correct, t.total)
                        )
                    })
                };
                out.push_str(&format!(
                    "{:<11} {:>13} {:>13} {:>13} {:>13} {:>13} {:>9} {:>6}\n",
                    l.level,
                    kind("moved"),
                    kind("added"),
                    kind("removed"),
                    kind("opened"),
                    kind("revealed"),
                    l.invented,
                    l.stale_copies
                ));
            }
            for s in &self.seeds {
                for l in &s.levels {
                    let c = &l.changes;
                    if c.wrong.is_empty() && c.invented.is_empty() && l.scores.graph.sga {
                        continue;
                    }
                    out.push_str(&format!("  seed {} {}:\n", s.seed, l.level));
                    if let Some(r) = &l.refused {
                        out.push_str(&format!("    refused: {r}\n"));
                    }
                    for w in &c.wrong {
                        out.push_str(&format!("    wrong change: {w}\n"));
                    }
                    if !c.invented.is_empty() {
                        let ids: Vec<String> =
                            c.invented.iter().map(|i| format!("map #{i}")).collect();
                        out.push_str(&format!("    invented: {}\n", ids.join(", ")));
                    }
                    for e in &l.scores.graph.wrong_edges {
                        out.push_str(&format!("    wrong edge: {e}\n"));
                    }
                    for e in &l.scores.graph.missing_edges {
                        out.push_str(&format!("    missing edge: {e}\n"));
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(seeds: Vec<u64>, jobs: usize) -> EvalOptions {
        EvalOptions {
            seeds,
            noise: NoiseSelection::default(),
            levels: Vec::new(),
            work: PathBuf::from("unused"),
            frames: None,
            offline: true,
            quiet: true,
            json_out: None,
            jobs,
        }
    }

    /// Seeds finish out of order on threads; the results come back in seed order, and every
    /// seed ran exactly once.
    #[test]
    fn seeds_on_threads_come_back_in_seed_order() {
        let seeds: Vec<u64> = (1..=9).collect();
        let ran = std::sync::Mutex::new(Vec::new());
        let out = run_seeds(&opts(seeds.clone(), 4), |s| {
            // Early seeds take longest, so later ones finish first.
            std::thread::sleep(std::time::Duration::from_millis(30 / s));
            ran.lock()
                .map_err(|_| JobError::PngFrame {
                    frame: 0,
                    frames: 0,
                })?
                .push(s);
            Ok(s * 10)
        })
        .map_err(|e| e.to_string());
        assert_eq!(out, Ok(seeds.iter().map(|s| s * 10).collect::<Vec<_>>()));
        let mut ran = ran.into_inner().unwrap_or_default();
        ran.sort();
        assert_eq!(ran, seeds);
    }

    /// A failing seed fails the run with its own error, on one thread or several.
    #[test]
    fn a_failing_seed_fails_the_run_with_its_error() {
        for jobs in [1, 3] {
            let out = run_seeds(&opts((1..=6).collect(), jobs), |s| {
                if s == 4 {
                    Err(JobError::PngFrame {
                        frame: s as usize,
                        frames: 0,
                    })
                } else {
                    Ok(s)
                }
            });
            match out {
                Err(JobError::PngFrame { frame: 4, .. }) => {}
                other => panic!("jobs {jobs}: {other:?}"),
            }
        }
    }
    fn at(x: Real) -> Iso3 {
        Iso3::translation(x, 0.0, 0.0)
    }

    /// An untouched object keeps the surface every view so far saw; a changed one only what
    /// the views from its change on saw, however many levels ago that was.
    #[test]
    fn surfaces_are_seen_by_every_view_since_the_last_change() {
        let scan = vec![at(0.0), at(0.1)];
        let levels = vec![vec![at(1.0)], vec![at(2.0), at(2.1)], vec![at(3.0)]];
        let changed = BTreeMap::from([(7, 1), (9, 1), (4, 2), (5, 0)]);
        let sets = surface_views(&scan, &levels, &changed);
        let xs = |v: &[Iso3]| v.iter().map(|p| p.translation.x).collect::<Vec<_>>();
        assert_eq!(xs(&sets.untouched), vec![0.0, 0.1, 1.0, 2.0, 2.1, 3.0]);
        let groups: Vec<(Vec<u32>, Vec<Real>)> = sets
            .since_change
            .iter()
            .map(|(ids, v)| (ids.clone(), xs(v)))
            .collect();
        assert_eq!(
            groups,
            vec![
                (vec![5], vec![1.0, 2.0, 2.1, 3.0]),
                (vec![7, 9], vec![2.0, 2.1, 3.0]),
                (vec![4], vec![3.0]),
            ]
        );
        let none = surface_views(&scan, &[], &BTreeMap::new());
        assert_eq!(xs(&none.untouched), vec![0.0, 0.1]);
        assert!(none.since_change.is_empty());
    }
}
