//! The on-disk benchmark data set shared with `benches/open3d_side_by_side.py`: raw
//! little-endian arrays (row-major, `n x 3` for points and colours) named by a JSON manifest.
//!
//! `manifest.json`:
//! ```json
//! {"version": 1, "seed": 2024,
//!  "voxel":   {"points": "voxel_points.f32", "colors": "voxel_colors.f32", "n": 1000000,
//!              "voxel_size_m": 0.01},
//!  "dbscan":  {"points": "dbscan_points.f32", "n": 50000, "eps_m": 0.02, "min_points": 10,
//!              "expected_clusters": 6},
//!  "knn":     {"base": "knn_base.f32", "queries": "knn_queries.f32", "n_base": 1000000,
//!              "n_queries": 100000},
//!  "normals": {"points": "normals_points.f32", "n": 100000, "radius_m": 0.05, "max_nn": 30}}
//! ```

use super::BenchError;
use super::synth;
use crate::geometry::math::{Point3, Real};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Name of the manifest inside a data folder.
pub const MANIFEST: &str = "manifest.json";

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub version: u32,
    pub seed: u64,
    pub voxel: VoxelSet,
    pub dbscan: DbscanSet,
    pub knn: KnnSet,
    pub normals: NormalsSet,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VoxelSet {
    pub points: String,
    pub colors: String,
    pub n: usize,
    pub voxel_size_m: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DbscanSet {
    pub points: String,
    pub n: usize,
    pub eps_m: f64,
    pub min_points: usize,
    pub expected_clusters: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KnnSet {
    pub base: String,
    pub queries: String,
    pub n_base: usize,
    pub n_queries: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NormalsSet {
    pub points: String,
    pub n: usize,
    pub radius_m: f64,
    pub max_nn: usize,
}

/// Writes `values` as raw little-endian `f32`.
pub fn write_f32(path: &Path, values: impl IntoIterator<Item = Real>) -> Result<(), BenchError> {
    let bytes: Vec<u8> = values.into_iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes).map_err(|source| BenchError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes `values` as raw little-endian `i32`.
pub fn write_i32(path: &Path, values: &[i32]) -> Result<(), BenchError> {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes).map_err(|source| BenchError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes `values` as raw little-endian `u32`.
pub fn write_u32(path: &Path, values: &[u32]) -> Result<(), BenchError> {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes).map_err(|source| BenchError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes points as `n x 3` raw `f32`.
pub fn write_points(path: &Path, points: &[Point3]) -> Result<(), BenchError> {
    write_f32(path, points.iter().flat_map(|p| [p.x, p.y, p.z]))
}

/// Reads an `n x 3` raw `f32` file, checking its size against `n`.
pub fn read_triples(path: &Path, n: usize) -> Result<Vec<[Real; 3]>, BenchError> {
    let bytes = std::fs::read(path).map_err(|source| BenchError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if bytes.len() != n * 12 {
        return Err(BenchError::BadData {
            path: path.to_path_buf(),
            reason: format!(
                "{} bytes, expected {} (n = {n} x 3 f32)",
                bytes.len(),
                n * 12
            ),
        });
    }
    Ok(bytes
        .chunks_exact(12)
        .map(|c| {
            let f = |i: usize| Real::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
            [f(0), f(4), f(8)]
        })
        .collect())
}

/// Reads an `n x 3` raw `f32` file as points.
pub fn read_points(path: &Path, n: usize) -> Result<Vec<Point3>, BenchError> {
    Ok(read_triples(path, n)?
        .into_iter()
        .map(Point3::from)
        .collect())
}

/// Reads and checks the manifest of a data folder.
pub fn read_manifest(dir: &Path) -> Result<Manifest, BenchError> {
    let path = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&path).map_err(|source| BenchError::Io {
        path: path.clone(),
        source,
    })?;
    let m: Manifest = serde_json::from_str(&text).map_err(|e| BenchError::BadData {
        path: path.clone(),
        reason: e.to_string(),
    })?;
    if m.version != 1 {
        return Err(BenchError::BadData {
            path,
            reason: format!("version {} (this build reads version 1)", m.version),
        });
    }
    Ok(m)
}

/// Generates the seeded sets at the issue's sizes and writes them with their manifest.
pub fn write_data_set(dir: &Path, seed: u64) -> Result<Manifest, BenchError> {
    write_data_set_sized(dir, seed, &Sizes::default())
}

/// Set sizes (the defaults are the benchmark's; tests use small ones).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sizes {
    pub voxel: usize,
    pub dbscan: usize,
    pub knn_base: usize,
    pub knn_queries: usize,
    pub normals: usize,
}

impl Default for Sizes {
    fn default() -> Self {
        Self {
            voxel: synth::VOXEL_POINTS,
            dbscan: synth::DBSCAN_POINTS,
            knn_base: synth::KNN_BASE,
            knn_queries: synth::KNN_QUERIES,
            normals: synth::NORMALS_POINTS,
        }
    }
}

/// [`write_data_set`] with chosen sizes.
pub fn write_data_set_sized(dir: &Path, seed: u64, sizes: &Sizes) -> Result<Manifest, BenchError> {
    std::fs::create_dir_all(dir).map_err(|source| BenchError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let at = |name: &str| -> PathBuf { dir.join(name) };
    let m = Manifest {
        version: 1,
        seed,
        voxel: VoxelSet {
            points: "voxel_points.f32".into(),
            colors: "voxel_colors.f32".into(),
            n: sizes.voxel,
            voxel_size_m: 0.01,
        },
        dbscan: DbscanSet {
            points: "dbscan_points.f32".into(),
            n: sizes.dbscan,
            eps_m: 0.02,
            min_points: 10,
            expected_clusters: synth::DBSCAN_OBJECTS,
        },
        knn: KnnSet {
            base: "knn_base.f32".into(),
            queries: "knn_queries.f32".into(),
            n_base: sizes.knn_base,
            n_queries: sizes.knn_queries,
        },
        normals: NormalsSet {
            points: "normals_points.f32".into(),
            n: sizes.normals,
            radius_m: 0.05,
            max_nn: 30,
        },
    };
    let room = synth::room_scan(seed, m.voxel.n);
    write_points(&at(&m.voxel.points), &room.positions)?;
    write_f32(&at(&m.voxel.colors), room.colors.iter().flatten().copied())?;
    let (dbscan_pts, _) = synth::dbscan_scene(seed.wrapping_add(10), m.dbscan.n);
    write_points(&at(&m.dbscan.points), &dbscan_pts)?;
    let (base, queries) = synth::knn_sets(seed.wrapping_add(20), m.knn.n_base, m.knn.n_queries);
    write_points(&at(&m.knn.base), &base)?;
    write_points(&at(&m.knn.queries), &queries)?;
    let (normal_pts, _) = synth::normals_scene(seed.wrapping_add(30), m.normals.n);
    write_points(&at(&m.normals.points), &normal_pts)?;
    let json = serde_json::to_string_pretty(&m).map_err(|e| BenchError::BadData {
        path: at(MANIFEST),
        reason: e.to_string(),
    })?;
    std::fs::write(at(MANIFEST), json).map_err(|source| BenchError::Io {
        path: at(MANIFEST),
        source,
    })?;
    Ok(m)
}
