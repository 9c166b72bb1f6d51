//! The executive: runs the jobs of the daemon and of the CLI commands by wiring the adapters
//! (bags, models, the store) to the pure algorithm cores, with progress on stderr and one
//! report per job. It owns the wall clock (stage timings); the cores never read it.

pub mod bench_map;
pub mod demo;
pub mod eval;
pub mod keyframes;
pub mod map_build;
pub mod map_update;
pub mod model_cache;
pub mod synth;

use crate::bag::BagError;
use crate::geometry::GeometryError;
use crate::memory::mapping::MappingError;
use crate::memory::store::StoreError;
use crate::perception::PerceptionError;
use std::path::PathBuf;

/// Why a job failed. [`ExecError::is_bad_input`] tells the CLI which exit code to use.
#[derive(Debug, thiserror::Error)]
pub enum ExecError {
    #[error(transparent)]
    Bag(#[from] BagError),
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Perception(#[from] PerceptionError),
    #[error(transparent)]
    Mapping(#[from] MappingError),
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    #[error(transparent)]
    Sim(#[from] crate::sim::SimError),
    #[error(transparent)]
    Update(#[from] crate::memory::update::UpdateError),
    #[error("{bag}: nothing to build: {reason}")]
    NothingToBuild { bag: PathBuf, reason: String },
    #[error("{option}: {reason}")]
    BadOption { option: String, reason: String },
    #[error("text model unavailable: {reason}")]
    ModelUnavailable { reason: String },
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl ExecError {
    /// True for errors caused by the input (a bad bag, a bad store, a missing model), which
    /// the CLI reports with exit code 2.
    pub fn is_bad_input(&self) -> bool {
        match self {
            ExecError::Bag(_) | ExecError::NothingToBuild { .. } | ExecError::BadOption { .. } => {
                true
            }
            ExecError::Store(e) => {
                !matches!(e, StoreError::Sqlite { .. } | StoreError::Folder { .. })
            }
            ExecError::Perception(_) | ExecError::ModelUnavailable { .. } => true,
            ExecError::Update(e) => matches!(e, crate::memory::update::UpdateError::Refused(_)),
            ExecError::Mapping(_)
            | ExecError::Geometry(_)
            | ExecError::Sim(_)
            | ExecError::Write { .. } => false,
        }
    }
}

/// Wall time per pipeline stage, seconds, in the order stages first ran.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct StageTimes(pub Vec<(String, f64)>);

impl StageTimes {
    /// Adds `seconds` to `stage`.
    pub fn add(&mut self, stage: &str, seconds: f64) {
        match self.0.iter_mut().find(|(s, _)| s == stage) {
            Some((_, t)) => *t += seconds,
            None => self.0.push((stage.to_string(), seconds)),
        }
    }

    /// Runs `f`, charging its time to `stage`.
    pub fn time<T>(&mut self, stage: &str, f: impl FnOnce() -> T) -> T {
        let start = std::time::Instant::now();
        let out = f();
        self.add(stage, start.elapsed().as_secs_f64());
        out
    }
}

/// Peak resident memory of this process in bytes (Linux `VmHWM`), `None` elsewhere.
pub fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// A progress bar on stderr (hidden when stderr is not a terminal or `quiet`).
pub fn progress_bar(len: u64, what: &str, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(len),
        indicatif::ProgressDrawTarget::stderr(),
    );
    let style = indicatif::ProgressStyle::with_template(
        "{msg:>12} [{bar:40}] {pos}/{len} {per_sec} eta {eta}",
    )
    .map(|s| s.progress_chars("=> "))
    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
    bar.set_style(style);
    bar.set_message(what.to_string());
    bar
}
