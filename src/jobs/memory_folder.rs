//! What every writer of a memory folder does around its work: take the folder's writer lock,
//! check that the config agrees with what the stored map was made with, say (and record) when
//! a bag was recovered from a cut-off file, stage a build so a failed one leaves nothing, and
//! keep the derived `scene_graph.json` in step with the store.
//!
//! The store is the truth; `scene_graph.json` is derived from it. It is written after the
//! commit, atomically, and re-derived whenever a writer or a reader finds it missing or naming
//! another version, so a failure to write it costs a warning, never a half-done command.

use super::JobError;
use crate::bag::{BagReader, Recovery};
use crate::config::Config;
use crate::memory::graph_json::SceneGraphJson;
use crate::memory::map::ObjectMap;
use crate::store::lock::WriterLock;
use crate::store::{Store, StoreError};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// File name of the scene graph written beside the store.
pub const SCENE_GRAPH_FILE: &str = "scene_graph.json";
/// Prefix of the folder a build writes into before it moves its files into place.
const STAGING_PREFIX: &str = ".build-";

/// Prints a warning for the person at the terminal (stderr), in the CLI's `warning:` form.
pub fn warn(text: &str) {
    eprintln!("warning: {text}");
}

/// Takes the writer lock of an existing memory folder, saying so when another writer holds it.
pub fn lock_for_writing(dir: &Path) -> Result<WriterLock, JobError> {
    Ok(WriterLock::acquire(dir, || {
        warn(&format!(
            "another writer holds memory {}; waiting for it to finish",
            dir.display()
        ))
    })?)
}

/// Writes `scene_graph.json` atomically: a temporary file named after this process, then a
/// rename, so a reader never sees half a document and two processes never share a temp file.
pub fn write_scene_graph(dir: &Path, json: &SceneGraphJson) -> Result<(), JobError> {
    let path = dir.join(SCENE_GRAPH_FILE);
    let tmp = dir.join(format!(".{SCENE_GRAPH_FILE}.{}.tmp", std::process::id()));
    let result =
        std::fs::write(&tmp, json.to_json_pretty()).and_then(|_| std::fs::rename(&tmp, &path));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(super::write_error(&path))
}

/// After a commit: writes the new version's `scene_graph.json`; a failure is a warning (the
/// version is committed and the next command re-derives the file).
pub fn publish_scene_graph(dir: &Path, json: &SceneGraphJson) {
    if let Err(e) = write_scene_graph(dir, json) {
        warn(&format!(
            "{e}; version {} is committed, the file is re-derived from the store by the next command",
            json.version
        ));
    }
}

/// The version `scene_graph.json` in `dir` names, when it is there and readable.
fn scene_graph_file_version(dir: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(dir.join(SCENE_GRAPH_FILE)).ok()?;
    let doc: serde_json::Value = serde_json::from_str(&text).ok()?;
    doc.get("version")?.as_u64()
}

/// Re-derives `scene_graph.json` from the store when it is missing, unreadable or names
/// another version than the head. Readers call it without the writer lock: it then only
/// writes when it can take the lock at once (never racing a writer that is about to publish a
/// newer version), and a failure is a warning.
pub fn refresh_scene_graph(dir: &Path, store: &Store, locked: bool) {
    let Ok(Some(head)) = store.head() else {
        return;
    };
    if scene_graph_file_version(dir) == Some(u64::from(head)) {
        return;
    }
    let _lock = if locked {
        None
    } else {
        match WriterLock::try_acquire(dir) {
            Ok(Some(lock)) => Some(lock),
            _ => return,
        }
    };
    let derived = version_document(store, Some(head)).map(|(doc, _)| doc);
    match derived.and_then(|json| write_scene_graph(dir, &json)) {
        Ok(()) => warn(&format!(
            "{} was missing or stale; re-derived it from version {head} of the store",
            dir.join(SCENE_GRAPH_FILE).display()
        )),
        Err(e) => warn(&format!("{SCENE_GRAPH_FILE} could not be re-derived: {e}")),
    }
}

/// The document of `version` (default: the head) and the map it was made from, stamped with
/// the version's last bag time: what `graph`, `report`, `export` and the scene-graph refresh
/// all show of a stored version.
pub fn version_document(
    store: &Store,
    version: Option<u32>,
) -> Result<(SceneGraphJson, ObjectMap), JobError> {
    let version = match version {
        Some(v) => v,
        None => store.head()?.ok_or_else(|| StoreError::Empty {
            path: store.path().to_path_buf(),
        })?,
    };
    let (map, graph) = store.load(Some(version))?;
    let stamp = store
        .versions()?
        .iter()
        .find(|v| v.version == version)
        .map_or(0, |v| v.stamp_ns);
    Ok((SceneGraphJson::new(version, stamp, &map, &graph), map))
}

/// A config key whose value disagrees with the stored map's.
#[derive(Debug, thiserror::Error)]
#[error(
    "config {key} = {configured} disagrees with the stored map's {stored}: the stored map's parameters win; use a config with {key} = {stored}, or build a new memory with the new value (`map build` into another folder)"
)]
pub struct ParamMismatch {
    pub key: &'static str,
    pub configured: String,
    pub stored: String,
}

/// Checks that `config` maps new frames the way the stored map was made: the voxel size and
/// the world frame (the stored floor alignment is always the stored one: no config key can
/// disagree with it). Stores written before the world frame was recorded skip that check.
pub fn check_stored_params(
    config: &Config,
    map: &ObjectMap,
    store: &Store,
) -> Result<(), JobError> {
    let configured = config.map.voxel_size_m;
    // The same f32 written and read back: exact equality is the right test.
    if configured.to_bits() != map.voxel_size.to_bits() {
        return Err(JobError::StoredParams(ParamMismatch {
            key: "map.voxel_size_m",
            configured: format!("{configured}"),
            stored: format!("{}", map.voxel_size),
        }));
    }
    if let Some(stored) = store.meta("world_frame")?
        && stored != config.map.world_frame
    {
        return Err(JobError::StoredParams(ParamMismatch {
            key: "map.world_frame",
            configured: format!("{:?}", config.map.world_frame),
            stored: format!("{stored:?}"),
        }));
    }
    Ok(())
}

/// What a recovered bag gave, recorded in the version's summary.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct RecoveredInput {
    /// Why the bag's summary could not be used.
    pub reason: String,
    /// Messages found intact.
    pub messages_recovered: u64,
    /// Byte at which the scan stopped, and why.
    pub stopped_at_byte: u64,
    pub stop_reason: String,
    /// The data section ended properly: only the summary was lost, no message.
    pub reached_data_end: bool,
    /// Chunks skipped because their content was damaged.
    pub bad_chunks: usize,
}

impl RecoveredInput {
    fn new(r: &Recovery) -> Self {
        Self {
            reason: r.reason.clone(),
            messages_recovered: r.messages_recovered,
            stopped_at_byte: r.stopped_at_byte,
            stop_reason: r.stop_reason.clone(),
            reached_data_end: r.reached_data_end,
            bad_chunks: r.bad_chunks.len(),
        }
    }

    /// True when frames may have been lost (the data stopped early or chunks were skipped).
    pub fn lost_data(&self) -> bool {
        !self.reached_data_end || self.bad_chunks > 0
    }
}

/// Refuses a recovered bag under `--strict`; otherwise returns what was recovered, for the
/// warning printed once the frames are counted and for the version's summary.
pub fn check_recovery(
    reader: &BagReader,
    bag: &Path,
    strict: bool,
) -> Result<Option<RecoveredInput>, JobError> {
    let Some(r) = reader.recovery() else {
        return Ok(None);
    };
    let recovered = RecoveredInput::new(r);
    if strict {
        return Err(JobError::RecoveredBag {
            bag: bag.to_path_buf(),
            reason: recovered.reason.clone(),
        });
    }
    Ok(Some(recovered))
}

/// Frames lost to a recovery: 0 when only the summary was lost, unknown (`None`) when the
/// data stopped early (a cut-off file does not say how much followed).
pub fn frames_lost(recovered: Option<&RecoveredInput>) -> Option<u64> {
    match recovered {
        None => Some(0),
        Some(r) if !r.lost_data() => Some(0),
        Some(_) => None,
    }
}

/// The warning for a recovered bag, with the frames kept and lost.
pub fn warn_recovered(bag: &Path, recovered: &RecoveredInput, frames_kept: usize) {
    let lost = if recovered.lost_data() {
        format!(
            "frames after byte {} are lost ({}{}; how many a cut-off file does not say)",
            recovered.stopped_at_byte,
            recovered.stop_reason,
            if recovered.bad_chunks > 0 {
                format!(", {} damaged chunks skipped", recovered.bad_chunks)
            } else {
                String::new()
            }
        )
    } else {
        "no frame lost (only the summary was missing)".to_string()
    };
    warn(&format!(
        "recovered a cut-off bag: {}: {}; {frames_kept} frames kept, {lost}; --strict refuses such a bag",
        bag.display(),
        recovered.reason
    ));
}

/// A build in progress: the store and keyframes are written into a staging folder inside the
/// memory folder and moved into place only when the build succeeds. Dropped without
/// [`BuildStaging::finish`], it removes the staging folder, and the memory folder too when the
/// build created it, so a failed build leaves the folder as it was.
pub struct BuildStaging {
    memory: PathBuf,
    staging: PathBuf,
    created_memory: bool,
    done: bool,
    // Declared last: dropped after the clean-up in `Drop::drop` has run.
    lock: Option<WriterLock>,
}

impl BuildStaging {
    /// Creates the memory folder when missing, locks it, refuses a folder that already holds a
    /// map, removes what killed builds left, and creates the staging folder.
    pub fn begin(memory: &Path) -> Result<Self, JobError> {
        let created_memory = !memory.exists();
        std::fs::create_dir_all(memory).map_err(|source| StoreError::Folder {
            path: memory.to_path_buf(),
            source,
        })?;
        let mut staging = Self {
            memory: memory.to_path_buf(),
            staging: memory.join(format!("{STAGING_PREFIX}{}", std::process::id())),
            created_memory,
            done: false,
            lock: None,
        };
        staging.lock = Some(lock_for_writing(memory)?);
        if Store::file_in(memory).exists() {
            let store = Store::open(memory)?;
            if store.head()?.is_some() {
                return Err(StoreError::AlreadyBuilt {
                    path: Store::file_in(memory),
                }
                .into());
            }
        }
        // Holding the lock, no other build is running: any staging folder is a killed one's.
        if let Ok(entries) = std::fs::read_dir(memory) {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(STAGING_PREFIX) {
                    let _ = std::fs::remove_dir_all(e.path());
                }
            }
        }
        std::fs::create_dir_all(&staging.staging).map_err(super::write_error(&staging.staging))?;
        Ok(staging)
    }

    /// The folder the build writes its store and keyframes into.
    pub fn dir(&self) -> &Path {
        &self.staging
    }

    /// Moves the staged files into the memory folder (keyframes first: the store's presence is
    /// what says a memory is built) and removes the staging folder. The store must be closed.
    pub fn finish(mut self) -> Result<(), JobError> {
        for name in [
            crate::store::keyframes::KEYFRAMES_FILE,
            crate::store::STORE_FILE,
        ] {
            let from = self.staging.join(name);
            let to = self.memory.join(name);
            std::fs::rename(&from, &to).map_err(super::write_error(&to))?;
        }
        self.done = true;
        let _ = std::fs::remove_dir_all(&self.staging);
        Ok(())
    }
}

impl Drop for BuildStaging {
    fn drop(&mut self) {
        if self.done {
            return;
        }
        let _ = std::fs::remove_dir_all(&self.staging);
        if self.created_memory {
            // Only when empty: anything else in it is not ours to delete.
            let _ = std::fs::remove_dir(&self.memory);
        }
    }
}
