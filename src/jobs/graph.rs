//! `dovsg graph`: the scene graph of a memory version (DESIGN §4 JSON, or a table for people),
//! or what changed between two versions.

use super::{JobError, Report, memory_folder};
use crate::memory::graph_json::{GraphDiff, MovedRule, SceneGraphJson, vanished_shares};
use crate::store::Store;
use serde::Serialize;
use std::path::PathBuf;

/// What `graph` is asked to show.
#[derive(Clone, Debug)]
pub struct GraphOptions {
    pub memory: PathBuf,
    /// The version to show (default: the current one).
    pub version: Option<u32>,
    /// Show the difference from this version to `version`.
    pub diff_from: Option<u32>,
    /// When the difference calls an object moved (config `update.report_moved_*`).
    pub moved: MovedRule,
}

/// A version's graph, or the difference between two.
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum GraphOutput {
    Graph(SceneGraphJson),
    Diff(GraphDiff),
}

impl Report for GraphOutput {
    fn text(&self) -> String {
        match self {
            GraphOutput::Diff(diff) => diff.to_text(),
            GraphOutput::Graph(g) => graph_table(g),
        }
    }
}

/// One line per object: id, class, centroid, size and its relation.
fn graph_table(g: &SceneGraphJson) -> String {
    let mut out = format!(
        "version {} ({} objects, {} edges)\n",
        g.version,
        g.objects.len(),
        g.edges.len()
    );
    let class_of = |id: u32| {
        g.objects
            .iter()
            .find(|o| o.id == id)
            .map(|o| o.class.as_str())
            .unwrap_or("?")
    };
    for o in &g.objects {
        let rel = match g.edges.iter().find(|e| e.child == o.id) {
            None => "(no relation)".to_string(),
            Some(e) => match e.parent {
                None => format!("{} the floor", e.relation.name()),
                Some(p) => format!("{} {} #{p}", e.relation.name(), class_of(p)),
            },
        };
        out += &format!(
            "  #{:<4} {:<10} at ({:6.2}, {:6.2}, {:5.2})  {} voxels  {}\n",
            o.id, o.class, o.centroid[0], o.centroid[1], o.centroid[2], o.n_voxels, rel
        );
    }
    out
}

/// The scene-graph document of `version` (default: the current one).
pub fn graph_document(store: &Store, version: Option<u32>) -> Result<SceneGraphJson, JobError> {
    Ok(memory_folder::version_document(store, version)?.0)
}

/// Runs `graph`.
pub fn graph(opts: &GraphOptions) -> Result<GraphOutput, JobError> {
    let store = Store::open(&opts.memory)?;
    memory_folder::refresh_scene_graph(&opts.memory, &store, false);
    let (after, after_map) = memory_folder::version_document(&store, opts.version)?;
    Ok(match opts.diff_from {
        Some(from) => {
            let (before, before_map) = memory_folder::version_document(&store, Some(from))?;
            let vanished = vanished_shares(&before_map, &after_map);
            GraphOutput::Diff(GraphDiff::between(&before, &after, &opts.moved, &vanished))
        }
        None => GraphOutput::Graph(after),
    })
}
