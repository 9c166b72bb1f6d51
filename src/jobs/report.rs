//! `dovsg report`: pictures of a memory version for people: `map.png` (top-down, objects
//! outlined and labelled, the navigation grid behind, changes since `--diff` drawn),
//! `graph.svg` + `graph.png` (the scene graph as a tree) and `report.html` holding both.

use super::{JobError, Report, memory_folder};
use crate::config::Config;
use crate::memory::graph_json::{GraphDiff, MovedRule, vanished_shares};
use crate::memory::map::ObjectMap;
use crate::navigation::NavGrid;
use crate::report::map::DEFAULT_PX_PER_M;
use crate::report::{
    ColourBy, HtmlPage, MapDiff, MapInput, encode_png, layout_graph, render_map, svg_to_pixmap,
};
use crate::store::Store;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What `report` is asked to draw.
#[derive(Clone, Debug)]
pub struct ReportOptions {
    pub memory: PathBuf,
    pub out: PathBuf,
    /// The version to draw (default: the current one).
    pub version: Option<u32>,
    /// Draw what changed from this version to `version`.
    pub diff_from: Option<u32>,
    pub colour: ColourBy,
    /// When the difference calls an object moved (config `update.report_moved_*`).
    pub moved: MovedRule,
    /// Extra summary lines (the demo's scores against the truth).
    pub notes: Vec<String>,
    /// No progress bar (the demo draws its own).
    pub quiet: bool,
}

/// What `report` wrote.
#[derive(Clone, Debug, Serialize)]
pub struct ReportSummary {
    pub version: u32,
    pub diff_from: Option<u32>,
    pub objects: usize,
    pub edges: usize,
    pub added: usize,
    pub removed: usize,
    pub moved: usize,
    pub files: Vec<PathBuf>,
}

impl Report for ReportSummary {
    fn text(&self) -> String {
        let mut out = format!(
            "version {}: {} objects, {} edges",
            self.version, self.objects, self.edges
        );
        if let Some(from) = self.diff_from {
            out += &format!(
                "; since version {from}: {} added, {} removed, {} moved",
                self.added, self.removed, self.moved
            );
        }
        out.push('\n');
        for f in &self.files {
            out += &format!("wrote {}\n", f.display());
        }
        out
    }
}

/// The navigation grid of a map, or none (the map is still drawn) when it cannot be made.
fn grid_of(config: &Config, store: &Store, map: &ObjectMap) -> Option<NavGrid> {
    let view = match super::navigate::memory_view(config, store, map) {
        Ok((view, _)) => view,
        Err(e) => {
            tracing::warn!(error = %e, "no navigation grid behind the map");
            return None;
        }
    };
    match NavGrid::build(&view.input(), &config.navigation) {
        Ok(g) => Some(g),
        Err(e) => {
            tracing::warn!(error = %e, "no navigation grid behind the map");
            None
        }
    }
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), JobError> {
    std::fs::write(path, bytes).map_err(super::write_error(path))
}

/// Runs `report`.
pub fn report(config: &Config, opts: &ReportOptions) -> Result<ReportSummary, JobError> {
    let bar = super::progress_bar(5, "report", opts.quiet);
    let store = Store::open(&opts.memory)?;
    let (doc, map) = memory_folder::version_document(&store, opts.version)?;
    let version = doc.version;
    let before = opts
        .diff_from
        .map(|from| memory_folder::version_document(&store, Some(from)))
        .transpose()?;
    let diff = before.as_ref().map(|(before_doc, before_map)| {
        GraphDiff::between(
            before_doc,
            &doc,
            &opts.moved,
            &vanished_shares(before_map, &map),
        )
    });
    bar.inc(1);
    bar.set_message("grid");
    let grid = grid_of(config, &store, &map);
    bar.inc(1);
    bar.set_message("map");
    let picture = render_map(&MapInput {
        map: &map,
        grid: grid.as_ref(),
        diff: match (&before, &diff) {
            (Some((_, before)), Some(diff)) => Some(MapDiff { before, diff }),
            _ => None,
        },
        colour: opts.colour,
        px_per_m: DEFAULT_PX_PER_M,
    })
    .map_err(JobError::Report)?;
    let map_png = encode_png(&picture.pixmap, "map").map_err(JobError::Report)?;
    bar.inc(1);
    bar.set_message("graph");
    let layout = layout_graph(&doc, diff.as_ref());
    let graph_png = encode_png(
        &svg_to_pixmap(&layout.svg, 1.0, "graph").map_err(JobError::Report)?,
        "graph",
    )
    .map_err(JobError::Report)?;
    bar.inc(1);
    let page = HtmlPage {
        title: format!("dovsg memory, version {version}"),
        graph: &doc,
        diff: opts.diff_from.zip(diff.as_ref()),
        map_png: &map_png,
        graph_png: &graph_png,
        notes: &opts.notes,
    }
    .render();
    std::fs::create_dir_all(&opts.out).map_err(super::write_error(&opts.out))?;
    let files = vec![
        opts.out.join("map.png"),
        opts.out.join("graph.svg"),
        opts.out.join("graph.png"),
        opts.out.join("report.html"),
    ];
    write(&files[0], &map_png)?;
    write(&files[1], layout.svg.as_bytes())?;
    write(&files[2], &graph_png)?;
    write(&files[3], page.as_bytes())?;
    bar.finish_and_clear();
    Ok(ReportSummary {
        version,
        diff_from: opts.diff_from,
        objects: doc.objects.len(),
        edges: doc.edges.len(),
        added: diff.as_ref().map_or(0, |d| d.added.len()),
        removed: diff.as_ref().map_or(0, |d| d.removed.len()),
        moved: diff.as_ref().map_or(0, |d| d.moved.len()),
        files,
    })
}
