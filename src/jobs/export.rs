//! `dovsg export --foxglove OUT.mcap`: a memory version as an MCAP that Foxglove opens:
//! `/dovsg/scene` (`foxglove.SceneUpdate`, JSON with the JSON Schema it follows: a box and a
//! label per object, relation lines) and `/dovsg/voxels` (`sensor_msgs/msg/PointCloud2`, CDR).

use super::{JobError, Report};
use crate::bag::{BagWriter, ChannelInfo, Compression};
use crate::report::foxglove::{SCENE_SCHEMA_NAME, scene_update, scene_update_schema, voxel_cloud};
use crate::store::Store;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

/// The topics of the export.
pub const SCENE_TOPIC: &str = "/dovsg/scene";
pub const VOXELS_TOPIC: &str = "/dovsg/voxels";
/// Ids of the JSON channel and its schema, clear of the ones the CDR channels get (from 1).
const SCENE_CHANNEL_ID: u16 = 100;

/// What `export` is asked to write.
#[derive(Clone, Debug)]
pub struct ExportOptions {
    pub memory: PathBuf,
    pub foxglove: PathBuf,
    /// The version to export (default: the current one).
    pub version: Option<u32>,
}

/// What `export` wrote.
#[derive(Clone, Debug, Serialize)]
pub struct ExportSummary {
    pub file: PathBuf,
    pub version: u32,
    pub objects: usize,
    pub edges: usize,
    pub points: u32,
}

impl Report for ExportSummary {
    fn text(&self) -> String {
        format!(
            "wrote {}: version {}, {} objects, {} edges, {} points\n",
            self.file.display(),
            self.version,
            self.objects,
            self.edges,
            self.points
        )
    }
}

/// Runs `export`.
pub fn export(opts: &ExportOptions) -> Result<ExportSummary, JobError> {
    let store = Store::open(&opts.memory)?;
    let (doc, map) = super::memory_folder::version_document(&store, opts.version)?;
    let (version, stamp_ns) = (doc.version, doc.stamp_ns);
    let cloud = voxel_cloud(&map, stamp_ns);
    let scene = serde_json::to_vec(&scene_update(&doc)).map_err(|source| JobError::Json {
        path: opts.foxglove.clone(),
        source,
    })?;
    let schema = serde_json::to_vec(&scene_update_schema()).map_err(|source| JobError::Json {
        path: opts.foxglove.clone(),
        source,
    })?;
    let mut writer = BagWriter::create_atomic(&opts.foxglove, Compression::Zstd)?;
    writer.write(VOXELS_TOPIC, &cloud, stamp_ns)?;
    writer.copy_channel(&ChannelInfo {
        id: SCENE_CHANNEL_ID,
        topic: SCENE_TOPIC.to_string(),
        message_encoding: "json".to_string(),
        schema_name: SCENE_SCHEMA_NAME.to_string(),
        schema_encoding: "jsonschema".to_string(),
        schema_id: SCENE_CHANNEL_ID,
        schema_data: Arc::from(schema),
        metadata: BTreeMap::new(),
    })?;
    writer.write_raw(SCENE_CHANNEL_ID, 0, stamp_ns, stamp_ns, &scene)?;
    writer.finish()?;
    Ok(ExportSummary {
        file: opts.foxglove.clone(),
        version,
        objects: doc.objects.len(),
        edges: doc.edges.len(),
        points: cloud.width,
    })
}
