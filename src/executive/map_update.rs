//! `dovsg map update` and `dovsg map rollback`: new observations applied to the memory as a
//! new version (one store transaction), or an earlier version made current again.

use super::map_build::{FilterTotals, Models, perceive, write_scene_graph};
use super::{ExecError, StageTimes, progress_bar};
use crate::bag::{BagReader, FrameSync, RgbdFrame};
use crate::config::Config;
use crate::geometry::math::Iso3;
use crate::memory::graph_json::SceneGraphJson;
use crate::memory::map::ObjectMap;
use crate::memory::mapping::KeyframeInput;
use crate::memory::store::{Store, VersionKind};
use crate::memory::update::{UpdateReport, update_map};
use crate::perception::Detection;
use crate::perception::labels::LabelCounts;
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
    map.floor_alignment * frame.world_from_camera
}

/// Runs `map update`.
pub fn update_memory(config: &Config, opts: &UpdateOptions) -> Result<UpdateSummary, ExecError> {
    let mut times = StageTimes::default();
    let mut store = Store::open(&opts.memory)?;
    let from_version = store
        .head()?
        .ok_or_else(|| crate::memory::store::StoreError::Empty {
            path: Store::file_in(&opts.memory),
        })?;
    let (map, graph) = times.time("load memory", || store.load(Some(from_version)))?;
    let reader = BagReader::open(&opts.bag)?;
    let models = times.time("load models", || Models::load(config, opts.offline))?;
    let count = reader.info().topic_count(&config.topics.color);
    let bar = progress_bar(count, "observing", opts.quiet);
    let (mut labels, mut filters) = (LabelCounts::default(), FilterTotals::default());
    let mut posed = Vec::new();
    let mut last_stamp = 0;
    for frame in FrameSync::new(&reader, config)? {
        let frame = frame?;
        bar.inc(1);
        let detections = times.time("perception", || {
            perceive(&frame, &models, config, &mut labels, &mut filters)
        })?;
        last_stamp = frame.stamp_ns;
        let map_from_camera = pose_in_map(&map, &frame);
        posed.push(PosedFrame {
            frame,
            detections,
            map_from_camera,
        });
    }
    bar.finish_and_clear();
    if posed.is_empty() {
        return Err(ExecError::NothingToBuild {
            bag: opts.bag.clone(),
            reason: "no synchronised RGB-D frame with a pose".to_string(),
        });
    }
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
    let (next, next_graph, report) = times.time("update", || {
        update_map(&map, &graph, &inputs, config, opts.force)
    })?;
    let summary = serde_json::json!({
        "bag": opts.bag.display().to_string(),
        "from_version": from_version,
        "update": &report,
        "labels": &labels,
        "filters": &filters,
    })
    .to_string();
    let version = times.time("store", || {
        store.commit(
            VersionKind::Update,
            &next,
            &next_graph,
            &opts.bag.display().to_string(),
            last_stamp,
            &summary,
        )
    })?;
    write_scene_graph(
        &opts.memory,
        &SceneGraphJson::new(version, last_stamp, &next, &next_graph),
    )?;
    Ok(UpdateSummary {
        memory: opts.memory.display().to_string(),
        from_version,
        version,
        update: report,
        labels,
        filters,
        stage_seconds: times,
    })
}

/// Runs `map rollback`: version `to` becomes current again as a new version.
pub fn rollback_memory(memory: &std::path::Path, to: u32) -> Result<u32, ExecError> {
    let mut store = Store::open(memory)?;
    let version = store.rollback(to)?;
    let (map, graph) = store.load(Some(version))?;
    write_scene_graph(memory, &SceneGraphJson::new(version, 0, &map, &graph))?;
    Ok(version)
}
