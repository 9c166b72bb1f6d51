//! `dovsg map update`: new observations applied to the memory as a new version (one store
//! transaction).

use super::build::{FilterTotals, perceive};
use super::memory_folder::{self, RecoveredInput};
use super::models::Models;
use super::{JobError, NothingToBuild, StageTimes, progress_bar};
use crate::bag::{BagFrames, BagReader};
use crate::config::Config;
use crate::geometry::math::Iso3;
use crate::input::RgbdFrame;
use crate::memory::graph_json::SceneGraphJson;
use crate::memory::map::ObjectMap;
use crate::memory::mapping::KeyframeInput;
use crate::memory::update::{UpdateReport, update_map};
use crate::perception::Detection;
use crate::perception::labels::LabelCounts;
use crate::store::{Store, StoreError, VersionKind};
use serde::Serialize;
use std::path::PathBuf;

/// What `map update` is asked to do.
#[derive(Clone, Debug)]
pub struct UpdateOptions {
    pub bag: PathBuf,
    pub memory: PathBuf,
    pub offline: bool,
    pub quiet: bool,
    /// Apply even when a guard refuses (a wrong pose or another home would pass too).
    pub force: bool,
    /// Refuse a bag recovered from a cut-off file.
    pub strict: bool,
}

/// The summary `map update` prints.
#[derive(Clone, Debug, Serialize)]
pub struct UpdateSummary {
    pub memory: String,
    pub from_version: u32,
    pub version: u32,
    pub update: UpdateReport,
    pub labels: LabelCounts,
    pub filters: FilterTotals,
    pub stage_seconds: StageTimes,
    /// Set when the bag was recovered from a cut-off file (also in the version's summary).
    pub recovered: Option<RecoveredInput>,
}

impl super::Report for UpdateSummary {
    fn text(&self) -> String {
        let u = &self.update;
        let mut out = format!(
            "memory {}: version {} -> {}\n",
            self.memory, self.from_version, self.version
        );
        if let Some(r) = &self.recovered {
            out += &format!(
                "bag recovered from a cut-off file: {} ({} intact messages)\n",
                r.reason, r.messages_recovered
            );
        }
        out += &format!(
            "frames: {}, stored voxels seen: {}, obsolete: {} ({:.1} % of those seen)\n",
            u.frames,
            u.visible_voxels,
            u.obsolete_voxels,
            100.0 * u.contradicted_fraction
        );
        out += &format!(
            "objects: removed {}, trimmed {}, moved (re-identified) {}, added {}\n",
            super::id_list(&u.removed),
            super::id_list(&u.trimmed),
            super::id_list(&u.reidentified),
            super::id_list(&u.added)
        );
        out += &format!(
            "edges recomputed for {} objects, changed for {}\n",
            u.affected.len(),
            super::id_list(&u.changed_edges)
        );
        if let Some(f) = &u.forced {
            out += &format!("forced past: {f}\n");
        }
        out += &self.stage_seconds.text();
        out
    }
}

/// A frame with its detections and its pose in the map.
pub struct PosedFrame {
    pub frame: RgbdFrame,
    pub detections: Vec<Detection>,
    pub map_from_camera: Iso3,
}

/// Where the camera of each new frame was in the map: today the bag's tf pose carried through
/// the floor alignment of the build; relocalisation replaces this one function.
pub fn pose_in_map(map: &ObjectMap, frame: &RgbdFrame) -> Iso3 {
    map.floor_alignment * frame.map_from_camera
}

/// Runs `map update`.
pub fn update_memory(config: &Config, opts: &UpdateOptions) -> Result<UpdateSummary, JobError> {
    let mut times = StageTimes::default();
    // One writer at a time for the whole load-update-commit: a second update waits and then
    // starts from the version this one commits, instead of both starting from the same one.
    let _lock = memory_folder::lock_for_writing(&opts.memory)?;
    let mut store = Store::open(&opts.memory)?;
    let from_version = store.head()?.ok_or_else(|| StoreError::Empty {
        path: Store::file_in(&opts.memory),
    })?;
    memory_folder::refresh_scene_graph(&opts.memory, &store, true);
    let (map, graph) = times.time("load memory", || store.load(Some(from_version)))?;
    memory_folder::check_stored_params(config, &map, &store)?;
    let reader = BagReader::open(&opts.bag)?;
    let recovered = memory_folder::check_recovery(&reader, &opts.bag, opts.strict)?;
    let models = times.time("load models", || Models::load(config, opts.offline))?;
    let count = reader.info().topic_count(&config.topics.color);
    let bar = progress_bar(count, "observing", opts.quiet);
    let (mut labels, mut filters) = (LabelCounts::default(), FilterTotals::default());
    let mut posed = Vec::new();
    let mut frames = BagFrames::new(&reader, config)?;
    for frame in frames.by_ref() {
        let frame = frame?;
        bar.inc(1);
        let detections = times.time("perception", || {
            perceive(&frame, &models, config, &mut labels, &mut filters)
        })?;
        let map_from_camera = pose_in_map(&map, &frame);
        posed.push(PosedFrame {
            frame,
            detections,
            map_from_camera,
        });
    }
    bar.finish_and_clear();
    let skipped = frames.stats().skipped;
    if posed.is_empty() {
        return Err(JobError::NothingToBuild {
            bag: opts.bag.clone(),
            reason: NothingToBuild::NoFrames { skipped },
        });
    }
    let extra = serde_json::json!({
        "bag": opts.bag.display().to_string(),
        "labels": &labels,
        "filters": &filters,
        "frames_lost": memory_folder::frames_lost(recovered.as_ref()),
        "recovered": &recovered,
    });
    let committed = commit_frames(
        config,
        &mut store,
        &opts.memory,
        (from_version, &map, &graph),
        &posed,
        &opts.bag.display().to_string(),
        extra,
        opts.force,
        &mut times,
    )?;
    let (version, report) = (committed.version, committed.report);
    if let Some(r) = &recovered {
        memory_folder::warn_recovered(&opts.bag, r, posed.len());
    }
    Ok(UpdateSummary {
        memory: opts.memory.display().to_string(),
        from_version,
        version,
        update: report,
        labels,
        filters,
        stage_seconds: times,
        recovered,
    })
}

/// What one committed update made.
pub struct Committed {
    pub version: u32,
    pub report: UpdateReport,
    pub map: ObjectMap,
    pub graph: crate::memory::scene_graph::SceneGraph,
}

/// Applies posed frames to the memory version `from` (its map and graph) and commits the
/// result as a new version in one transaction; publishes the new scene graph beside the store.
/// `source` names where the frames came from (a bag, or the robot's wrist views), `extra` goes
/// into the version's summary. Shared by `map update` and the daemon's observations.
#[allow(clippy::too_many_arguments)]
pub fn commit_frames(
    config: &Config,
    store: &mut Store,
    memory: &std::path::Path,
    from: (u32, &ObjectMap, &crate::memory::scene_graph::SceneGraph),
    posed: &[PosedFrame],
    source: &str,
    extra: serde_json::Value,
    force: bool,
    times: &mut StageTimes,
) -> Result<Committed, JobError> {
    let (from_version, map, graph) = from;
    let inputs: Vec<KeyframeInput<'_>> = posed
        .iter()
        .map(|p| KeyframeInput {
            stamp_ns: p.frame.stamp_ns,
            camera: &p.frame.camera,
            map_from_camera: p.map_from_camera,
            rgb: &p.frame.rgb,
            depth: &p.frame.depth_m,
            detections: &p.detections,
        })
        .collect();
    let last_stamp = posed.iter().map(|p| p.frame.stamp_ns).max().unwrap_or(0);
    let (next, next_graph, report) =
        times.time("update", || update_map(map, graph, &inputs, config, force))?;
    let mut summary = serde_json::json!({
        "from_version": from_version,
        "update": &report,
        "frames": posed.len(),
        "forced": report.forced.is_some(),
    });
    if let (Some(s), serde_json::Value::Object(e)) = (summary.as_object_mut(), extra) {
        s.extend(e);
    }
    let version = times.time("store", || {
        store.commit(
            VersionKind::Update,
            Some(from_version),
            &next,
            &next_graph,
            source,
            last_stamp,
            &summary.to_string(),
        )
    })?;
    memory_folder::publish_scene_graph(
        memory,
        &SceneGraphJson::new(version, last_stamp, &next, &next_graph),
    );
    Ok(Committed {
        version,
        report,
        map: next,
        graph: next_graph,
    })
}
