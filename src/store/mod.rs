//! The memory folder's store: one SQLite file (`memory.sqlite`) holding every version of the object map
//! and its scene graph. Each build, update or rollback is one transaction that appends a
//! version; an interrupted write leaves the previous version intact.
//!
//! Objects are stored copy-on-write: a version lists (object id, revision) pairs, and an object
//! that an update did not change keeps its revision, so versions cost only what changed.

pub mod keyframes;
pub mod lock;

use crate::geometry::math::{Iso3, iso_from_xyz_quat, iso_to_xyz_quat};
use crate::memory::map::ObjectMap;
use crate::memory::object::{MapObject, Voxel, VoxelKey};
use crate::memory::scene_graph::{Edge, Relation, SceneGraph};
use rusqlite::{Connection, OptionalExtension, Transaction, params};
use std::collections::BTreeMap;
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};

/// The schema this code writes and reads. Older files are refused too: there is no
/// migration yet, and guessing would lose data.
pub const SCHEMA_VERSION: i64 = 1;
/// How long a connection waits for SQLite's file lock before it reports the store busy.
const BUSY_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(30);
/// File name of the store inside a memory folder.
pub const STORE_FILE: &str = "memory.sqlite";

/// Why the store could not be used.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("memory store {path}: {source}")]
    Sqlite {
        path: PathBuf,
        source: rusqlite::Error,
    },
    #[error(
        "memory store {path} has schema version {found}; this dovsg reads version {expected} (a newer dovsg wrote it?)"
    )]
    SchemaVersion {
        path: PathBuf,
        found: i64,
        expected: i64,
    },
    #[error("memory store {path} is not a dovsg store or is corrupt: {reason}")]
    Corrupt { path: PathBuf, reason: Corruption },
    #[error("memory store {path} already holds a map (use `map update`, or a new folder)")]
    AlreadyBuilt { path: PathBuf },
    #[error("memory store {path} has no version {version}")]
    NoSuchVersion { path: PathBuf, version: u32 },
    #[error("memory store {path} holds no map yet (run `map build` first)")]
    Empty { path: PathBuf },
    #[error(
        "memory store {path} changed since the update started (it started from version {}, the current version is now {}); nothing was written",
        version_text(*started_from),
        version_text(*found)
    )]
    HeadMoved {
        path: PathBuf,
        started_from: Option<u32>,
        found: Option<u32>,
    },
    #[error("no memory folder at {path}")]
    NoFolder { path: PathBuf },
    #[error("cannot lock memory folder {path} for writing: {source}")]
    Lock {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot create memory folder {path}: {source}")]
    Folder {
        path: PathBuf,
        source: std::io::Error,
    },
}

fn version_text(v: Option<u32>) -> String {
    v.map_or_else(|| "none".to_string(), |v| v.to_string())
}

/// What is wrong with a store that opened but cannot be a dovsg memory.
#[derive(Debug, thiserror::Error)]
pub enum Corruption {
    #[error("{0}")]
    Damaged(rusqlite::ffi::Error),
    #[error("no dovsg tables")]
    NoTables,
    #[error("no dovsg writer record")]
    NoWriterRecord,
    #[error("integrity check: {report}")]
    IntegrityCheck { report: String },
    #[error("version {version} has kind {kind:?}")]
    VersionKind { version: u32, kind: String },
    #[error("keyframe {index} pose")]
    KeyframePose { index: u32 },
    #[error("floor alignment")]
    FloorAlignment,
    #[error("version {version} summary: {source}")]
    Summary {
        version: u32,
        source: serde_json::Error,
    },
    #[error("edge relation {relation:?}")]
    EdgeRelation { relation: String },
    #[error("object {id} revision {revision} missing")]
    MissingRevision { id: u32, revision: i64 },
    #[error("object {id} votes: {source}")]
    Votes { id: u32, source: serde_json::Error },
    #[error("object {id} {kind} feature length")]
    FeatureLength { id: u32, kind: &'static str },
    #[error("object {id} revision {revision} lists {listed} voxels but {stored} are stored")]
    VoxelCount {
        id: u32,
        revision: i64,
        listed: i64,
        stored: usize,
    },
}

/// What kind of step made a version.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VersionKind {
    Build,
    Update,
    Rollback,
}

impl VersionKind {
    /// The name stored in the history and printed by `map log`.
    pub fn as_str(self) -> &'static str {
        match self {
            VersionKind::Build => "build",
            VersionKind::Update => "update",
            VersionKind::Rollback => "rollback",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        match s {
            "build" => Some(VersionKind::Build),
            "update" => Some(VersionKind::Update),
            "rollback" => Some(VersionKind::Rollback),
            _ => None,
        }
    }
}

/// One row of the version history.
#[derive(Clone, Debug, PartialEq)]
pub struct VersionInfo {
    pub version: u32,
    pub parent: Option<u32>,
    pub kind: VersionKind,
    /// The bag (or version) the step came from.
    pub source: String,
    /// Bag time of the step's last frame, ns.
    pub stamp_ns: u64,
    /// Step summary as JSON (counts; never wall-clock times, so builds are reproducible).
    pub summary: String,
}

/// A keyframe of the scan, indexing `keyframes.mcap`.
#[derive(Clone, Debug, PartialEq)]
pub struct KeyframeRecord {
    pub index: u32,
    pub stamp_ns: u64,
    /// Pose of the colour optical frame in the (floor-aligned) map.
    pub map_from_camera: Iso3,
}

/// An open memory store.
pub struct Store {
    conn: Connection,
    path: PathBuf,
}

const SCHEMA: &str = "
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL) WITHOUT ROWID;
CREATE TABLE versions (
    version INTEGER PRIMARY KEY, parent INTEGER, kind TEXT NOT NULL, source TEXT NOT NULL,
    stamp_ns INTEGER NOT NULL, voxel_size_m REAL NOT NULL, next_object_id INTEGER NOT NULL,
    floor_alignment TEXT NOT NULL, summary TEXT NOT NULL);
CREATE TABLE head (id INTEGER PRIMARY KEY CHECK (id = 1), version INTEGER NOT NULL);
CREATE TABLE object_revisions (
    rev INTEGER PRIMARY KEY, object_id INTEGER NOT NULL, class TEXT NOT NULL,
    class_votes TEXT NOT NULL, n_detections INTEGER NOT NULL, score_sum REAL NOT NULL,
    n_voxels INTEGER NOT NULL, digest INTEGER NOT NULL);
CREATE INDEX object_revisions_digest ON object_revisions (object_id, digest);
CREATE TABLE features (
    rev INTEGER NOT NULL, kind TEXT NOT NULL, data BLOB NOT NULL,
    PRIMARY KEY (rev, kind)) WITHOUT ROWID;
CREATE TABLE voxels (
    rev INTEGER NOT NULL, x INTEGER NOT NULL, y INTEGER NOT NULL, z INTEGER NOT NULL,
    rgb INTEGER NOT NULL, n INTEGER NOT NULL,
    PRIMARY KEY (rev, x, y, z)) WITHOUT ROWID;
CREATE TABLE version_objects (
    version INTEGER NOT NULL, object_id INTEGER NOT NULL, rev INTEGER NOT NULL,
    PRIMARY KEY (version, object_id)) WITHOUT ROWID;
CREATE TABLE edges (
    version INTEGER NOT NULL, child INTEGER NOT NULL, parent INTEGER, relation TEXT NOT NULL,
    confidence REAL NOT NULL, PRIMARY KEY (version, child)) WITHOUT ROWID;
CREATE TABLE keyframes (
    idx INTEGER PRIMARY KEY, stamp_ns INTEGER NOT NULL,
    tx REAL NOT NULL, ty REAL NOT NULL, tz REAL NOT NULL,
    qx REAL NOT NULL, qy REAL NOT NULL, qz REAL NOT NULL, qw REAL NOT NULL);
";

fn sql_err(path: &Path, source: rusqlite::Error) -> StoreError {
    match source {
        rusqlite::Error::SqliteFailure(f, _)
            if matches!(
                f.code,
                rusqlite::ErrorCode::NotADatabase | rusqlite::ErrorCode::DatabaseCorrupt
            ) =>
        {
            StoreError::Corrupt {
                path: path.to_path_buf(),
                reason: Corruption::Damaged(f),
            }
        }
        source => StoreError::Sqlite {
            path: path.to_path_buf(),
            source,
        },
    }
}

fn corrupt_at(path: &Path, reason: Corruption) -> StoreError {
    StoreError::Corrupt {
        path: path.to_path_buf(),
        reason,
    }
}

fn f32s_to_blob(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn blob_to_f32s(b: &[u8]) -> Option<Vec<f32>> {
    if !b.len().is_multiple_of(4) {
        return None;
    }
    Some(
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect(),
    )
}

fn pack_rgb(rgb: [u8; 3]) -> i64 {
    ((rgb[0] as i64) << 16) | ((rgb[1] as i64) << 8) | rgb[2] as i64
}

fn unpack_rgb(v: i64) -> [u8; 3] {
    [(v >> 16) as u8, (v >> 8) as u8, v as u8]
}

/// A content digest of an object, to find an unchanged revision (FxHasher is deterministic).
fn digest(o: &MapObject) -> i64 {
    let mut h = rustc_hash::FxHasher::default();
    o.id.hash(&mut h);
    o.class.hash(&mut h);
    o.class_votes.hash(&mut h);
    o.n_detections.hash(&mut h);
    o.score_sum.to_bits().hash(&mut h);
    for (k, v) in &o.voxels {
        k.hash(&mut h);
        v.rgb.hash(&mut h);
        v.count.hash(&mut h);
    }
    for x in o.image_feature.iter().chain(&o.text_feature) {
        x.to_bits().hash(&mut h);
    }
    o.image_feature.len().hash(&mut h);
    h.finish() as i64
}

fn iso_to_json(iso: &Iso3) -> String {
    let (t, q) = iso_to_xyz_quat(iso);
    serde_json::json!({"t": t, "q_xyzw": q}).to_string()
}

fn iso_from_json(s: &str) -> Option<Iso3> {
    let v: serde_json::Value = serde_json::from_str(s).ok()?;
    let t: [f64; 3] = serde_json::from_value(v.get("t")?.clone()).ok()?;
    let q: [f64; 4] = serde_json::from_value(v.get("q_xyzw")?.clone()).ok()?;
    iso_from_xyz_quat(t, q)
}

impl Store {
    /// The store file inside a memory folder.
    pub fn file_in(dir: &Path) -> PathBuf {
        dir.join(STORE_FILE)
    }

    /// Opens the store of a memory folder, creating folder and file when missing.
    pub fn open_or_create(dir: &Path) -> Result<Self, StoreError> {
        std::fs::create_dir_all(dir).map_err(|source| StoreError::Folder {
            path: dir.to_path_buf(),
            source,
        })?;
        let path = Self::file_in(dir);
        let fresh = !path.exists();
        let store = Self::connect(&path)?;
        if fresh {
            store.init()?;
        } else {
            store.check_schema()?;
        }
        Ok(store)
    }

    /// Opens an existing store; a missing file is `Empty`.
    pub fn open(dir: &Path) -> Result<Self, StoreError> {
        let path = Self::file_in(dir);
        if !path.exists() {
            return Err(StoreError::Empty { path });
        }
        let store = Self::connect(&path)?;
        store.check_schema()?;
        Ok(store)
    }

    fn connect(path: &Path) -> Result<Self, StoreError> {
        let conn = Connection::open(path).map_err(|source| StoreError::Sqlite {
            path: path.to_path_buf(),
            source,
        })?;
        // A reader that opens while a writer commits waits for the commit (milliseconds)
        // instead of failing with "database is locked"; writers are serialised by the folder
        // lock (`lock::WriterLock`) long before they reach SQLite's.
        conn.busy_timeout(BUSY_TIMEOUT)
            .map_err(|source| StoreError::Sqlite {
                path: path.to_path_buf(),
                source,
            })?;
        let store = Self {
            conn,
            path: path.to_path_buf(),
        };
        // Rollback journal (not WAL): one file, byte-identical for identical builds, and a hot
        // journal left by a crash is rolled back on the next open.
        store
            .conn
            .execute_batch("PRAGMA journal_mode = DELETE; PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON;")
            .map_err(|e| store.err(e))?;
        Ok(store)
    }

    fn err(&self, source: rusqlite::Error) -> StoreError {
        sql_err(&self.path, source)
    }

    fn corrupt(&self, reason: Corruption) -> StoreError {
        corrupt_at(&self.path, reason)
    }

    fn init(&self) -> Result<(), StoreError> {
        self.conn
            .execute_batch(&format!(
                "BEGIN; {SCHEMA} PRAGMA user_version = {SCHEMA_VERSION}; \
                 INSERT INTO meta VALUES ('schema_version', '{SCHEMA_VERSION}'); \
                 INSERT INTO meta VALUES ('writer', 'dovsg'); COMMIT;"
            ))
            .map_err(|e| self.err(e))
    }

    fn check_schema(&self) -> Result<(), StoreError> {
        let found: i64 = self
            .conn
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .map_err(|e| self.err(e))?;
        let writer: Option<String> = self
            .conn
            .query_row("SELECT value FROM meta WHERE key = 'writer'", [], |r| {
                r.get(0)
            })
            .optional()
            .map_err(|e| match e {
                rusqlite::Error::SqliteFailure(_, _) => self.corrupt(Corruption::NoTables),
                e => self.err(e),
            })?;
        if writer.as_deref() != Some("dovsg") {
            return Err(self.corrupt(Corruption::NoWriterRecord));
        }
        if found != SCHEMA_VERSION {
            return Err(StoreError::SchemaVersion {
                path: self.path.clone(),
                found,
                expected: SCHEMA_VERSION,
            });
        }
        Ok(())
    }

    /// SQLite's own consistency check of every page and index (`PRAGMA integrity_check`).
    pub fn check_integrity(&self) -> Result<(), StoreError> {
        let result: String = self
            .conn
            .query_row("PRAGMA integrity_check", [], |r| r.get(0))
            .map_err(|e| self.err(e))?;
        if result == "ok" {
            Ok(())
        } else {
            Err(self.corrupt(Corruption::IntegrityCheck { report: result }))
        }
    }

    /// The SQLite file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A parameter the store records about how its map was made (`world_frame`, ...);
    /// `None` when this store does not record it (written before it was recorded).
    pub fn meta(&self, key: &str) -> Result<Option<String>, StoreError> {
        self.conn
            .query_row("SELECT value FROM meta WHERE key = ?1", [key], |r| r.get(0))
            .optional()
            .map_err(|e| self.err(e))
    }

    /// Records a parameter of the map (see [`Store::meta`]); the store's own keys
    /// (`schema_version`, `writer`) cannot be replaced.
    pub fn set_meta(&mut self, key: &str, value: &str) -> Result<(), StoreError> {
        debug_assert!(!matches!(key, "schema_version" | "writer"));
        self.conn
            .execute(
                "INSERT INTO meta VALUES (?1, ?2) ON CONFLICT (key) DO UPDATE SET value = ?2",
                [key, value],
            )
            .map(|_| ())
            .map_err(|e| self.err(e))
    }

    /// The current version, `None` before the first build.
    pub fn head(&self) -> Result<Option<u32>, StoreError> {
        self.conn
            .query_row("SELECT version FROM head WHERE id = 1", [], |r| r.get(0))
            .optional()
            .map_err(|e| self.err(e))
    }

    /// The version history, oldest first.
    pub fn versions(&self) -> Result<Vec<VersionInfo>, StoreError> {
        let mut stmt = self
            .conn
            .prepare("SELECT version, parent, kind, source, stamp_ns, summary FROM versions ORDER BY version")
            .map_err(|e| self.err(e))?;
        let rows = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, u32>(0)?,
                    r.get::<_, Option<u32>>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, String>(3)?,
                    r.get::<_, i64>(4)?,
                    r.get::<_, String>(5)?,
                ))
            })
            .map_err(|e| self.err(e))?;
        let mut out = Vec::new();
        for row in rows {
            let (version, parent, kind, source, stamp, summary) = row.map_err(|e| self.err(e))?;
            let kind = VersionKind::parse(&kind)
                .ok_or_else(|| self.corrupt(Corruption::VersionKind { version, kind }))?;
            out.push(VersionInfo {
                version,
                parent,
                kind,
                source,
                stamp_ns: stamp as u64,
                summary,
            });
        }
        Ok(out)
    }

    /// Writes a map and its graph as a new version in one transaction and makes it the head.
    ///
    /// `base` is the version the caller derived the map from (`None` for a build). The head is
    /// read inside the same write transaction (SQLite's `BEGIN IMMEDIATE` takes the write lock
    /// first), so a writer that raced this one past the folder lock (another tool, an older
    /// dovsg) is caught here: the commit is refused and nothing is written, instead of a
    /// version that names one parent but was built from another.
    #[allow(clippy::too_many_arguments)]
    pub fn commit(
        &mut self,
        kind: VersionKind,
        base: Option<u32>,
        map: &ObjectMap,
        graph: &SceneGraph,
        source: &str,
        stamp_ns: u64,
        summary: &str,
    ) -> Result<u32, StoreError> {
        let path = self.path.clone();
        let map_err = |source| sql_err(&path, source);
        let tx = self
            .conn
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)
            .map_err(map_err)?;
        let parent: Option<u32> = tx
            .query_row("SELECT version FROM head WHERE id = 1", [], |r| r.get(0))
            .optional()
            .map_err(map_err)?;
        if kind == VersionKind::Build && parent.is_some() {
            return Err(StoreError::AlreadyBuilt { path });
        }
        if parent != base {
            return Err(StoreError::HeadMoved {
                path,
                started_from: base,
                found: parent,
            });
        }
        let version = write_version(
            &tx, kind, parent, map, graph, source, stamp_ns, summary, &path,
        )?;
        tx.commit().map_err(map_err)?;
        Ok(version)
    }

    /// Makes a new version with the content of version `to` (history is never rewritten).
    pub fn rollback(&mut self, to: u32) -> Result<u32, StoreError> {
        let head = self.head()?;
        let (map, graph) = self.load(Some(to))?;
        let summary = serde_json::json!({"rolled_back_to": to}).to_string();
        self.commit(
            VersionKind::Rollback,
            head,
            &map,
            &graph,
            &format!("version {to}"),
            0,
            &summary,
        )
    }

    /// Replaces the keyframe index (written once per build, in the build's transaction would be
    /// nicer, but keyframes are written before the map is final).
    pub fn write_keyframes(&mut self, keyframes: &[KeyframeRecord]) -> Result<(), StoreError> {
        let path = self.path.clone();
        let map_err = |source| StoreError::Sqlite {
            path: path.clone(),
            source,
        };
        let tx = self.conn.transaction().map_err(&map_err)?;
        tx.execute("DELETE FROM keyframes", []).map_err(&map_err)?;
        {
            let mut stmt = tx
                .prepare("INSERT INTO keyframes VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)")
                .map_err(&map_err)?;
            for k in keyframes {
                let (t, q) = iso_to_xyz_quat(&k.map_from_camera);
                stmt.execute(params![
                    k.index,
                    k.stamp_ns as i64,
                    t[0],
                    t[1],
                    t[2],
                    q[0],
                    q[1],
                    q[2],
                    q[3]
                ])
                .map_err(&map_err)?;
            }
        }
        tx.commit().map_err(&map_err)
    }

    /// The keyframe index, by index.
    pub fn keyframes(&self) -> Result<Vec<KeyframeRecord>, StoreError> {
        let mut stmt = self
            .conn
            .prepare("SELECT idx, stamp_ns, tx, ty, tz, qx, qy, qz, qw FROM keyframes ORDER BY idx")
            .map_err(|e| self.err(e))?;
        let rows = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, u32>(0)?,
                    r.get::<_, i64>(1)?,
                    [r.get::<_, f64>(2)?, r.get(3)?, r.get(4)?],
                    [r.get::<_, f64>(5)?, r.get(6)?, r.get(7)?, r.get(8)?],
                ))
            })
            .map_err(|e| self.err(e))?;
        let mut out = Vec::new();
        for row in rows {
            let (index, stamp, t, q) = row.map_err(|e| self.err(e))?;
            let pose = iso_from_xyz_quat(t, q)
                .ok_or_else(|| self.corrupt(Corruption::KeyframePose { index }))?;
            out.push(KeyframeRecord {
                index,
                stamp_ns: stamp as u64,
                map_from_camera: pose,
            });
        }
        Ok(out)
    }

    /// Loads a version (the head when `None`).
    pub fn load(&self, version: Option<u32>) -> Result<(ObjectMap, SceneGraph), StoreError> {
        let version = match version {
            Some(v) => v,
            None => self.head()?.ok_or_else(|| StoreError::Empty {
                path: self.path.clone(),
            })?,
        };
        let row: Option<(f64, u32, String)> = self
            .conn
            .query_row(
                "SELECT voxel_size_m, next_object_id, floor_alignment FROM versions WHERE version = ?1",
                [version],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
            .optional()
            .map_err(|e| self.err(e))?;
        let (voxel_size, next_id, floor) = row.ok_or(StoreError::NoSuchVersion {
            path: self.path.clone(),
            version,
        })?;
        let mut map = ObjectMap::new(voxel_size as f32);
        map.next_id = next_id;
        map.floor_alignment =
            iso_from_json(&floor).ok_or_else(|| self.corrupt(Corruption::FloorAlignment))?;
        let revs: Vec<(u32, i64)> = {
            let mut stmt = self
                .conn
                .prepare("SELECT object_id, rev FROM version_objects WHERE version = ?1 ORDER BY object_id")
                .map_err(|e| self.err(e))?;
            let rows = stmt
                .query_map([version], |r| Ok((r.get(0)?, r.get(1)?)))
                .map_err(|e| self.err(e))?;
            rows.collect::<Result<_, _>>().map_err(|e| self.err(e))?
        };
        for (id, rev) in revs {
            let object = self.load_revision(id, rev)?;
            map.objects.insert(id, object);
        }
        let graph = self.load_edges(version)?;
        Ok((map, graph))
    }

    fn load_revision(&self, id: u32, rev: i64) -> Result<MapObject, StoreError> {
        read_revision(&self.conn, &self.path, id, rev)
    }

    fn load_edges(&self, version: u32) -> Result<SceneGraph, StoreError> {
        let mut stmt = self
            .conn
            .prepare("SELECT child, parent, relation, confidence FROM edges WHERE version = ?1 ORDER BY child")
            .map_err(|e| self.err(e))?;
        let rows = stmt
            .query_map([version], |r| {
                Ok((
                    r.get::<_, u32>(0)?,
                    r.get::<_, Option<u32>>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, f64>(3)?,
                ))
            })
            .map_err(|e| self.err(e))?;
        let mut graph = SceneGraph::default();
        for row in rows {
            let (child, parent, relation, confidence) = row.map_err(|e| self.err(e))?;
            let relation = Relation::parse(&relation)
                .ok_or_else(|| self.corrupt(Corruption::EdgeRelation { relation }))?;
            graph.edges.insert(
                child,
                Edge {
                    child,
                    parent,
                    relation,
                    confidence: confidence as f32,
                },
            );
        }
        Ok(graph)
    }
}

fn read_revision(
    conn: &Connection,
    path: &Path,
    id: u32,
    rev: i64,
) -> Result<MapObject, StoreError> {
    let (class, votes, n_det, score_sum, n_voxels): (String, String, u32, f64, i64) = conn
        .query_row(
            "SELECT class, class_votes, n_detections, score_sum, n_voxels FROM object_revisions WHERE rev = ?1 AND object_id = ?2",
            params![rev, id],
            |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?)),
        )
        .map_err(|e| match e {
            rusqlite::Error::QueryReturnedNoRows => corrupt_at(
                path,
                Corruption::MissingRevision { id, revision: rev },
            ),
            e => sql_err(path, e),
        })?;
    let class_votes: BTreeMap<String, u32> = serde_json::from_str(&votes)
        .map_err(|source| corrupt_at(path, Corruption::Votes { id, source }))?;
    let feature = |kind: &'static str| -> Result<Vec<f32>, StoreError> {
        let blob: Option<Vec<u8>> = conn
            .query_row(
                "SELECT data FROM features WHERE rev = ?1 AND kind = ?2",
                params![rev, kind],
                |r| r.get(0),
            )
            .optional()
            .map_err(|e| sql_err(path, e))?;
        match blob {
            None => Ok(Vec::new()),
            Some(b) => blob_to_f32s(&b)
                .ok_or_else(|| corrupt_at(path, Corruption::FeatureLength { id, kind })),
        }
    };
    let image_feature = feature("image")?;
    let text_feature = feature("text")?;
    let mut voxels = BTreeMap::new();
    {
        let mut stmt = conn
            .prepare_cached("SELECT x, y, z, rgb, n FROM voxels WHERE rev = ?1 ORDER BY x, y, z")
            .map_err(|e| sql_err(path, e))?;
        let rows = stmt
            .query_map([rev], |r| {
                Ok((
                    [
                        r.get::<_, i32>(0)?,
                        r.get::<_, i32>(1)?,
                        r.get::<_, i32>(2)?,
                    ],
                    r.get::<_, i64>(3)?,
                    r.get::<_, u32>(4)?,
                ))
            })
            .map_err(|e| sql_err(path, e))?;
        for row in rows {
            let (k, rgb, n): (VoxelKey, i64, u32) = row.map_err(|e| sql_err(path, e))?;
            voxels.insert(
                k,
                Voxel {
                    rgb: unpack_rgb(rgb),
                    count: n,
                },
            );
        }
    }
    if voxels.len() as i64 != n_voxels {
        return Err(corrupt_at(
            path,
            Corruption::VoxelCount {
                id,
                revision: rev,
                listed: n_voxels,
                stored: voxels.len(),
            },
        ));
    }
    Ok(MapObject {
        id,
        class,
        class_votes,
        voxels,
        image_feature,
        text_feature,
        n_detections: n_det,
        score_sum: score_sum as f32,
    })
}

#[allow(clippy::too_many_arguments)]
fn write_version(
    tx: &Transaction<'_>,
    kind: VersionKind,
    parent: Option<u32>,
    map: &ObjectMap,
    graph: &SceneGraph,
    source: &str,
    stamp_ns: u64,
    summary: &str,
    path: &Path,
) -> Result<u32, StoreError> {
    let e = |source| sql_err(path, source);
    tx.execute(
        "INSERT INTO versions (parent, kind, source, stamp_ns, voxel_size_m, next_object_id, floor_alignment, summary) \
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
        params![
            parent,
            kind.as_str(),
            source,
            stamp_ns as i64,
            map.voxel_size as f64,
            map.next_id,
            iso_to_json(&map.floor_alignment),
            summary
        ],
    )
    .map_err(e)?;
    let version = tx.last_insert_rowid() as u32;
    let mut find = tx
        .prepare_cached("SELECT rev FROM object_revisions WHERE object_id = ?1 AND digest = ?2")
        .map_err(e)?;
    let mut add_rev = tx
        .prepare_cached(
            "INSERT INTO object_revisions (object_id, class, class_votes, n_detections, score_sum, n_voxels, digest) \
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
        )
        .map_err(e)?;
    let mut add_feature = tx
        .prepare_cached("INSERT INTO features VALUES (?1, ?2, ?3)")
        .map_err(e)?;
    let mut add_voxel = tx
        .prepare_cached("INSERT INTO voxels VALUES (?1, ?2, ?3, ?4, ?5, ?6)")
        .map_err(e)?;
    let mut link = tx
        .prepare_cached("INSERT INTO version_objects VALUES (?1, ?2, ?3)")
        .map_err(e)?;
    for (id, o) in &map.objects {
        let d = digest(o);
        let candidates: Vec<i64> = find
            .query_map(params![id, d], |r| r.get(0))
            .map_err(e)?
            .collect::<Result<_, _>>()
            .map_err(e)?;
        // A digest match is verified in full: a hash collision must never alias two states.
        let mut existing = None;
        for rev in candidates {
            if read_revision(tx, path, *id, rev)? == *o {
                existing = Some(rev);
                break;
            }
        }
        let rev = match existing {
            Some(rev) => rev,
            None => {
                let votes = serde_json::to_string(&o.class_votes).unwrap_or_else(|_| "{}".into());
                add_rev
                    .execute(params![
                        id,
                        o.class,
                        votes,
                        o.n_detections,
                        o.score_sum as f64,
                        o.voxels.len() as i64,
                        d
                    ])
                    .map_err(e)?;
                let rev = tx.last_insert_rowid();
                if !o.image_feature.is_empty() {
                    add_feature
                        .execute(params![rev, "image", f32s_to_blob(&o.image_feature)])
                        .map_err(e)?;
                }
                if !o.text_feature.is_empty() {
                    add_feature
                        .execute(params![rev, "text", f32s_to_blob(&o.text_feature)])
                        .map_err(e)?;
                }
                for (k, v) in &o.voxels {
                    add_voxel
                        .execute(params![rev, k[0], k[1], k[2], pack_rgb(v.rgb), v.count])
                        .map_err(e)?;
                }
                rev
            }
        };
        link.execute(params![version, id, rev]).map_err(e)?;
    }
    let mut add_edge = tx
        .prepare_cached("INSERT INTO edges VALUES (?1, ?2, ?3, ?4, ?5)")
        .map_err(e)?;
    for edge in graph.edges.values() {
        add_edge
            .execute(params![
                version,
                edge.child,
                edge.parent,
                edge.relation.name(),
                edge.confidence as f64
            ])
            .map_err(e)?;
    }
    tx.execute(
        "INSERT INTO head (id, version) VALUES (1, ?1) ON CONFLICT(id) DO UPDATE SET version = excluded.version",
        [version],
    )
    .map_err(e)?;
    Ok(version)
}

#[cfg(test)]
mod tests;
