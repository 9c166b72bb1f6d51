//! The work of each CLI command, one file per command: wiring the adapters (bags, models, the
//! store) to the pure algorithm cores, with progress on stderr and one report per job. Jobs own
//! the wall clock (stage timings); the cores never read it. The daemon's loop is `executive`.

pub mod arm;
pub mod bag;
pub mod bench;
pub mod build;
pub mod demo;
pub mod export;
pub mod graph;
pub mod grasp;
pub mod locate;
pub mod log;
pub mod memory_folder;
pub mod models;
pub mod navigate;
pub mod perceive;
pub mod plan;
pub mod report;
pub mod rollback;
pub mod run;
pub mod sim_robot;
pub mod synth;
pub mod update;

use crate::bag::BagError;
use crate::geometry::GeometryError;
use crate::input::{InputError, SkipCounts};
use crate::memory::mapping::MappingError;
use crate::perception::PerceptionError;
use crate::store::StoreError;
use std::path::PathBuf;

/// Why a job failed. [`JobError::is_bad_input`] tells the CLI which exit code to use.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error(transparent)]
    Bag(#[from] BagError),
    #[error(transparent)]
    Input(#[from] InputError),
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
    #[error(transparent)]
    Bench(#[from] crate::bench::BenchError),
    #[error("{bag}: nothing to build: {reason}")]
    NothingToBuild {
        bag: PathBuf,
        reason: NothingToBuild,
    },
    #[error(transparent)]
    StoredParams(memory_folder::ParamMismatch),
    #[error(
        "{bag}: the bag was recovered from a cut-off file ({reason}); --strict refuses it (drop --strict to use the intact part)"
    )]
    RecoveredBag { bag: PathBuf, reason: String },
    #[error("--png {frame}: the scan has {frames} frames (0..={last})", last = frames.saturating_sub(1))]
    PngFrame { frame: usize, frames: usize },
    #[error("text model unavailable: {reason}")]
    ModelUnavailable { reason: ModelUnavailable },
    #[error("the perception chain is unusable: a previous frame panicked inside it")]
    ChainPoisoned,
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Navigate(#[from] navigate::NavigateError),
    #[error(transparent)]
    Robot(#[from] crate::robot::RobotError),
    #[error(
        "no robot to run: the robot over ROS 2 (camera, base and xarm_ros2 drivers) is not \
         built yet; give --sim-seed N to run on the in-process simulated robot of home N"
    )]
    NoRobot,
    #[error(transparent)]
    Arm(arm::ArmJobError),
    #[error(transparent)]
    Grasp(grasp::GraspJobError),
    #[error(transparent)]
    Plan(#[from] crate::planning::PlanError),
    #[error(transparent)]
    Grounding(#[from] crate::planning::grounding::GroundingError),
    #[error(transparent)]
    Perceive(#[from] perceive::PerceiveError),
    #[error(transparent)]
    Report(crate::report::ReportError),
    #[error(
        "nothing in the memory matches `{phrase}`: {}; best candidates: {}",
        locate::not_found_text(*reason),
        locate::candidate_list(candidates)
    )]
    NotFound {
        phrase: String,
        reason: crate::planning::grounding::NotFoundReason,
        candidates: Vec<crate::planning::grounding::Candidate>,
    },
}

/// Why a bag gave nothing to build a memory from.
#[derive(Debug, thiserror::Error)]
pub enum NothingToBuild {
    #[error("no synchronised RGB-D frame with a pose (skipped: {skipped})")]
    NoFrames { skipped: SkipCounts },
    #[error("no detections on {detections} + {masks} (the labels backend needs them)")]
    NoDetections { detections: String, masks: String },
}

/// Why the text model's files could not be had.
#[derive(Debug, thiserror::Error)]
pub enum ModelUnavailable {
    #[error("{configured} is missing and no cache folder is known (HOME unset)")]
    NoCacheFolder { configured: PathBuf },
    #[error(
        "{script} exited with {status}; run with --offline to use exact class-name text features"
    )]
    FetchFailed {
        script: PathBuf,
        status: std::process::ExitStatus,
    },
    #[error("cannot run {script}: {source}; run with --offline")]
    FetchNotRun {
        script: PathBuf,
        source: std::io::Error,
    },
}

impl JobError {
    /// True for errors caused by the input (a bad bag, a bad store, a missing model), which
    /// the CLI reports with exit code 2.
    pub fn is_bad_input(&self) -> bool {
        match self {
            JobError::Bag(_)
            | JobError::Input(_)
            | JobError::NothingToBuild { .. }
            | JobError::PngFrame { .. }
            | JobError::StoredParams(_)
            | JobError::RecoveredBag { .. }
            | JobError::NoRobot => true,
            JobError::Store(e) => !matches!(
                e,
                StoreError::Sqlite { .. }
                    | StoreError::Folder { .. }
                    | StoreError::Lock { .. }
                    | StoreError::HeadMoved { .. }
            ),
            JobError::Perception(_) | JobError::ModelUnavailable { .. } => true,
            JobError::Update(e) => matches!(e, crate::memory::update::UpdateError::Refused(_)),
            JobError::Bench(e) => e.is_input(),
            JobError::Mapping(_)
            | JobError::Geometry(_)
            | JobError::Sim(_)
            | JobError::Write { .. }
            | JobError::Json { .. }
            | JobError::Read { .. }
            | JobError::ChainPoisoned => false,
            JobError::Navigate(e) => e.is_input(),
            JobError::Robot(e) => matches!(
                e,
                crate::robot::RobotError::NoStart { .. }
                    | crate::robot::RobotError::Ros(crate::ros::RosError::DomainIdEnv { .. })
            ),
            JobError::Arm(_) => false,
            JobError::Grasp(e) => e.is_bad_input(),
            // The text does not parse or the LLM is misconfigured: the input; the LLM failing
            // to answer is a failure at run time.
            JobError::Plan(e) => plan::is_bad_task(e),
            JobError::Grounding(e) => {
                matches!(e, crate::planning::grounding::GroundingError::Phrase { .. })
            }
            JobError::NotFound { .. } => false,
            JobError::Perceive(e) => e.is_bad_input(),
            JobError::Report(_) => false,
        }
    }
}

/// `Read` error constructor for `map_err`.
pub(crate) fn read_error(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> JobError + '_ {
    move |source| JobError::Read {
        path: path.to_path_buf(),
        source,
    }
}

/// `Write` error constructor for `map_err`.
pub(crate) fn write_error(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> JobError + '_ {
    move |source| JobError::Write {
        path: path.to_path_buf(),
        source,
    }
}

/// What a command prints on stdout: one JSON document with `--json`, else text for people.
pub trait Report: serde::Serialize {
    /// The text form, ending in a newline.
    fn text(&self) -> String;

    /// Commands whose result is only ever JSON (`synth`, `bench map`) say so.
    fn json_only(&self) -> bool {
        false
    }
}

/// `#3, #7` (or `none`): object ids for people.
pub fn id_list(ids: &[u32]) -> String {
    if ids.is_empty() {
        return "none".to_string();
    }
    ids.iter()
        .map(|id| format!("#{id}"))
        .collect::<Vec<_>>()
        .join(", ")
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

    /// One indented `stage: seconds` line per stage.
    pub fn text(&self) -> String {
        self.0
            .iter()
            .map(|(stage, t)| format!("  {stage:>16}: {t:.2} s\n"))
            .collect()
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
