//! Benchmark commands (`dovsg bench ...`): seeded synthetic data sets, their on-disk format,
//! and timed runs of the geometry kernels for side-by-side comparison with Open3D.
//! This is an adapter (it reads and writes files); the kernels themselves live in `geometry`.

pub mod data;
pub mod kernels;
pub mod synth;

use crate::geometry::GeometryError;
use std::path::PathBuf;

/// Why a benchmark command failed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error("cannot access {path}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    BadData { path: PathBuf, reason: String },
    #[error("a geometry kernel failed")]
    Kernel {
        #[from]
        source: GeometryError,
    },
    #[error("no benchmark run was made")]
    NoRuns,
}

impl BenchError {
    /// True when the error is about the input (missing or malformed data), not the run.
    pub fn is_input(&self) -> bool {
        matches!(self, BenchError::Io { .. } | BenchError::BadData { .. })
    }
}
