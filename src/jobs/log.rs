//! `dovsg map log`: the version history of a memory, from the store alone.

use super::{JobError, Report};
use crate::store::{Corruption, Store, StoreError, VersionInfo, VersionKind};
use serde::Serialize;
use std::path::Path;

/// One version as `map log` shows it.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct LogEntry {
    pub version: u32,
    pub parent: Option<u32>,
    /// `build`, `update` or `rollback`.
    pub kind: &'static str,
    /// The bag the step read (for a rollback: the version it copies, `version N`).
    pub bag: String,
    /// Bag time of the step's last frame, ns (0 for a rollback).
    pub stamp_ns: u64,
    /// Frames the step used (keyframes of a build, frames of an update); `None` for a
    /// rollback and for versions written before frames were recorded.
    pub frames: Option<u64>,
    /// Frames lost to a cut-off bag: 0, or `None` when unknown (the data stopped early, or the
    /// version predates the record).
    pub frames_lost: Option<u64>,
    /// The bag was recovered from a cut-off file.
    pub recovered: bool,
    /// An update applied with `--force` past a guard.
    pub forced: bool,
}

/// What `map log` prints.
#[derive(Clone, Debug, Serialize)]
pub struct MemoryLog {
    pub current: Option<u32>,
    pub versions: Vec<LogEntry>,
}

impl LogEntry {
    /// Reads what the version's summary recorded; older summaries lack some fields.
    fn new(v: &VersionInfo, store: &Store) -> Result<Self, StoreError> {
        let summary: serde_json::Value =
            serde_json::from_str(&v.summary).map_err(|source| StoreError::Corrupt {
                path: store.path().to_path_buf(),
                reason: Corruption::Summary {
                    version: v.version,
                    source,
                },
            })?;
        let frames = summary
            .get("frames")
            .and_then(|f| f.as_u64())
            .or_else(|| match v.kind {
                // Builds recorded their keyframe count before `frames` existed.
                VersionKind::Build => summary.get("keyframes").and_then(|k| k.as_u64()),
                VersionKind::Update => summary
                    .get("update")
                    .and_then(|u| u.get("frames"))
                    .and_then(|f| f.as_u64()),
                VersionKind::Rollback => None,
            });
        let recovered = summary.get("recovered").is_some_and(|r| !r.is_null());
        let frames_lost = match summary.get("frames_lost") {
            Some(n) => n.as_u64(),
            // Before the record existed, no recovery was recorded either.
            None if v.kind == VersionKind::Rollback => Some(0),
            None => None,
        };
        let forced = summary
            .get("forced")
            .and_then(|f| f.as_bool())
            .or_else(|| {
                summary
                    .get("update")
                    .and_then(|u| u.get("forced"))
                    .map(|f| !f.is_null())
            })
            .unwrap_or(false);
        Ok(Self {
            version: v.version,
            parent: v.parent,
            kind: v.kind.as_str(),
            bag: v.source.clone(),
            stamp_ns: v.stamp_ns,
            frames,
            frames_lost,
            recovered,
            forced,
        })
    }
}

impl Report for MemoryLog {
    fn text(&self) -> String {
        let opt = |v: Option<u64>| v.map_or_else(|| "-".to_string(), |v| v.to_string());
        let mut out = format!(
            "{:>7} {:>6} {:<8} {:>6} {:>6} {:<9} {:<6} source\n",
            "version", "parent", "kind", "frames", "lost", "recovered", "forced"
        );
        for e in &self.versions {
            let mark = if Some(e.version) == self.current {
                "*"
            } else {
                " "
            };
            out += &format!(
                "{mark}{:>6} {:>6} {:<8} {:>6} {:>6} {:<9} {:<6} {}\n",
                e.version,
                e.parent.map_or_else(|| "-".to_string(), |p| p.to_string()),
                e.kind,
                opt(e.frames),
                opt(e.frames_lost),
                if e.recovered { "yes" } else { "no" },
                if e.forced { "yes" } else { "no" },
                e.bag
            );
        }
        out += "(* current; lost \"-\": unknown)\n";
        out
    }
}

/// Runs `map log`: a reader, it never waits for a writer.
pub fn memory_log(memory: &Path) -> Result<MemoryLog, JobError> {
    if !memory.is_dir() {
        return Err(StoreError::NoFolder {
            path: memory.to_path_buf(),
        }
        .into());
    }
    let store = Store::open(memory)?;
    let versions = store
        .versions()?
        .iter()
        .map(|v| LogEntry::new(v, &store))
        .collect::<Result<_, _>>()?;
    Ok(MemoryLog {
        current: store.head()?,
        versions,
    })
}
