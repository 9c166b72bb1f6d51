//! The command line's shape (clap derive): every command and its arguments. `main.rs` parses
//! it and calls one function per command.

use clap::{Args, Parser, Subcommand};
use dovsg::bag::Compression;
use dovsg::bench::kernels::Kernel;
use dovsg::sim::{ChangeLevel, NoiseSelection};
use std::path::PathBuf;

/// Most frames a command may synthesise or read per home (an hour of a 30 Hz camera, far
/// beyond any scan; bounds the memory and disk a typo could ask for).
pub const MAX_FRAMES: i64 = 108_000;
/// Most seeds one `eval` may run (each seed synthesises, builds and updates a home).
pub const MAX_SEEDS: u64 = 10_000;

/// `--noise`: none, all, or a list of depth,labels,pose.
fn noise(spec: &str) -> Result<NoiseSelection, String> {
    NoiseSelection::parse(spec).map_err(|e| e.to_string())
}

/// One `--levels` item.
fn level(name: &str) -> Result<ChangeLevel, String> {
    ChangeLevel::ALL
        .into_iter()
        .find(|l| l.name() == name.trim())
        .ok_or_else(|| {
            let names: Vec<&str> = ChangeLevel::ALL.iter().map(|l| l.name()).collect();
            format!("unknown level {name:?} (expected {})", names.join(", "))
        })
}

/// `--compression`.
fn compression(name: &str) -> Result<Compression, String> {
    match name {
        "zstd" => Ok(Compression::Zstd),
        "lz4" => Ok(Compression::Lz4),
        "none" => Ok(Compression::None),
        other => Err(format!("{other:?}: expected zstd, lz4 or none")),
    }
}

/// One `--kernel`.
fn kernel(name: &str) -> Result<Kernel, String> {
    Kernel::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = Kernel::ALL.iter().map(|k| k.name()).collect();
        format!("unknown kernel {name:?} (expected {})", names.join(", "))
    })
}

/// The seeds of `--seeds`, in the order given.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SeedList(pub Vec<u64>);

/// `--seeds`: a range `1..20` (inclusive) or a list `1,4,7`, at most [`MAX_SEEDS`] seeds.
pub fn seeds(spec: &str) -> Result<SeedList, String> {
    let bad = || format!("{spec:?}: expected A..B or a list A,B,C");
    let seeds: Vec<u64> = if let Some((a, b)) = spec.split_once("..") {
        let (a, b): (u64, u64) = (
            a.trim().parse().map_err(|_| bad())?,
            b.trim().parse().map_err(|_| bad())?,
        );
        if a > b {
            return Err(format!("{spec:?}: the range is empty ({a} > {b})"));
        }
        if b - a >= MAX_SEEDS {
            return Err(format!(
                "{spec:?}: {} seeds, at most {MAX_SEEDS} are allowed",
                (b - a).saturating_add(1)
            ));
        }
        (a..=b).collect()
    } else {
        let list: Result<Vec<u64>, _> = spec.split(',').map(|s| s.trim().parse()).collect();
        list.map_err(|_| bad())?
    };
    if seeds.is_empty() {
        return Err(bad());
    }
    if seeds.len() as u64 > MAX_SEEDS {
        return Err(format!(
            "{spec:?}: {} seeds, at most {MAX_SEEDS} are allowed",
            seeds.len()
        ));
    }
    Ok(SeedList(seeds))
}

/// Text features: the configured model, or exact class names.
#[derive(Args, Debug, Clone, Copy)]
pub struct ModelArgs {
    /// Exact class-name text features instead of the text model (nothing fetched or loaded).
    #[arg(long)]
    pub offline: bool,
}

/// Output of a command that reports a summary.
#[derive(Args, Debug, Clone, Copy)]
pub struct OutputArgs {
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// Print the summary as one JSON document.
    #[arg(long)]
    pub json: bool,
}

#[derive(Parser, Debug)]
#[command(
    name = "dovsg",
    version,
    about = "Dynamic open-vocabulary 3D scene graphs for a mobile manipulator"
)]
pub struct Cli {
    /// Configuration file (TOML) laid over the defaults of config/default.toml.
    #[arg(long, global = true, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Log level: error, warn, info, debug or trace (RUST_LOG overrides).
    #[arg(long, global = true, value_name = "LEVEL", default_value = "info")]
    pub log: String,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Check or print configuration.
    #[command(subcommand)]
    Config(ConfigCommand),
    /// Inspect ROS 2 MCAP bags.
    #[command(subcommand)]
    Bag(BagCommand),
    /// Write a synthetic home: scan bag, change-level observation bags and ground truth.
    Synth(SynthArgs),
    /// Build or update the object memory.
    #[command(subcommand)]
    Map(MapCommand),
    /// Print the scene graph of a memory (a version, or the difference between two).
    Graph(GraphArgs),
    /// Pictures of a memory version: map.png (top-down, objects outlined and labelled, the
    /// navigation grid behind, changes since --diff drawn), graph.svg and graph.png (the scene
    /// graph as a tree) and report.html holding both with the version summary.
    Report(ReportArgs),
    /// A memory version as an MCAP that Foxglove opens: /dovsg/scene (foxglove.SceneUpdate,
    /// JSON: a box and a label per object, relation lines) and /dovsg/voxels (PointCloud2).
    Export(ExportArgs),
    /// Synthesise homes, build and update their memory, and score it against ground truth.
    Eval(EvalArgs),
    /// The main job on a built-in synthetic home: scan, build, three change levels, scores.
    Demo(DemoArgs),
    /// Benchmarks of the geometry kernels.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Plan a path from a pose to beside an object of the memory. The target is, for now, the
    /// object of the class named by --to nearest the start; phrase grounding (`locate`) comes
    /// with the planning work.
    Navigate(NavigateArgs),
    /// The simulated base of a synthetic home as a ROS 2 node speaking the ranger_ros2
    /// driver's topics (/cmd_vel in; /odom and /tf out) plus its true pose on a ground-truth
    /// topic, until SIGINT or SIGTERM; then prints where it stopped. Arm and cameras: not yet.
    SimRobot(SimRobotArgs),
    /// The daemon: a ROS 2 node taking natural-language tasks on the task topic, carrying them
    /// out one after the other with the long-term task loop, publishing one JSON status event
    /// per state change; cancel on the cancel topic; SIGINT/SIGTERM stop it (exit 0). The
    /// robot is, for now, the in-process simulated one (--sim-seed).
    Run(RunArgs),
    /// Forward and inverse kinematics of the xArm6 (poses in `link_base`).
    #[command(subcommand)]
    Arm(ArmCommand),
    /// Plan a grasp of an object of the memory (named by class name for now: "the pen" is
    /// class `pen`; phrase grounding comes later).
    Grasp(GraspArgs),
    /// Plan a place (Eq. 13) of a held object on or into an object of the memory (objects
    /// named by class name for now).
    Place(PlaceArgs),
    /// Split a task into subtasks (navigate, pick_up, place); with --memory, ground them.
    Plan(PlanArgs),
    /// Find the object of the memory a phrase means ("the pen on the cabinet").
    Locate(LocateArgs),
    /// Detections as a service: copy a bag adding the detections and instance masks of every
    /// colour frame (what `map build`'s labels backend reads), or, with --live, publish them
    /// for each frame of the colour topic over ROS 2 until SIGINT or SIGTERM.
    Perceive(PerceiveArgs),
}

#[derive(Args, Debug)]
pub struct PerceiveArgs {
    /// The input bag (.mcap); it needs the colour topic (config `topics.color`).
    #[arg(long, required_unless_present = "live", conflicts_with = "live")]
    pub bag: Option<PathBuf>,
    /// The output bag: the input unchanged plus `topics.detections` and
    /// `topics.detection_masks` (written as OUT.partial, renamed when complete).
    #[arg(long, required_unless_present = "live", conflicts_with = "live")]
    pub out: Option<PathBuf>,
    /// Leave out the input's own detection topics and write them anew (without it, an input
    /// that has them is refused).
    #[arg(long, conflicts_with = "live")]
    pub replace: bool,
    /// Chunk compression of the output: zstd, lz4 or none.
    #[arg(long, default_value = "zstd", value_parser = compression, conflicts_with = "live")]
    pub compression: Compression,
    /// A ROS 2 node instead: colour in, detections and masks out (domain: config
    /// `ros.domain_id`, `ROS_DOMAIN_ID` wins).
    #[arg(long)]
    pub live: bool,
    #[command(flatten)]
    pub output: OutputArgs,
}

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Write the seeded benchmark point sets and their manifest (manifest.json) into a folder.
    Data(BenchDataArgs),
    /// Time the geometry kernels on the point sets of a folder (one thread, best of --repeat).
    Kernels(BenchKernelsArgs),
    /// Time mapping and a local update on a synthetic home, and measure the memory's size.
    Map(BenchMapArgs),
    /// The path follower in simulation on synthetic homes: random reachable goals, share
    /// reached, collisions with the true geometry, time to goal (issue 15).
    Nav(BenchNavArgs),
}

#[derive(Args, Debug)]
pub struct BenchMapArgs {
    /// Seed of the home.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Room edge, metres (square room; 6.32 m is 40 m^2).
    #[arg(long, default_value_t = 6.32)]
    pub room_m: f32,
    /// Scan frames.
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u32).range(1..=MAX_FRAMES))]
    pub frames: u32,
    /// Noise kinds: none, all, or a list of depth,labels,pose.
    #[arg(long, default_value = "none", value_parser = noise)]
    pub noise: NoiseSelection,
    /// Scratch folder.
    #[arg(long, default_value = "bench-work")]
    pub work: PathBuf,
}

#[derive(Args, Debug)]
pub struct BenchDataArgs {
    /// Folder to write (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Seed of the synthetic sets.
    #[arg(long, default_value_t = 2024)]
    pub seed: u64,
}

#[derive(Args, Debug)]
pub struct BenchKernelsArgs {
    /// Folder with manifest.json and the point sets (see `dovsg bench data`).
    #[arg(long, value_name = "DIR")]
    pub data: PathBuf,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Runs per kernel; the fastest is reported.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=1000))]
    pub repeat: u64,
    /// Only these kernels (repeatable: voxel, dbscan, knn, normals); all by default.
    #[arg(long, value_name = "NAME", value_parser = kernel)]
    pub kernel: Vec<Kernel>,
    /// Also write each kernel's output into this folder (for comparison).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Seed of the home.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder for every step's scene_graph.json (and the work files).
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Noise kinds: none, all, or a list of depth,labels,pose.
    #[arg(long, default_value = "none", value_parser = noise)]
    pub noise: NoiseSelection,
    /// Scan frames (default: config `sim.scan_frames`).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_FRAMES))]
    pub frames: Option<u32>,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Seeds: a range `1..20` (inclusive) or a list `1,4,7`.
    #[arg(long, default_value = "1..5", value_parser = seeds)]
    pub seeds: SeedList,
    /// Noise kinds: none, all, or a list of depth,labels,pose.
    #[arg(long, default_value = "none", value_parser = noise)]
    pub noise: NoiseSelection,
    /// Change levels to apply and score (in order; each builds on the previous ones).
    #[arg(long, default_value = "minor,appearance,shift", value_delimiter = ',', value_parser = level)]
    pub levels: Vec<ChangeLevel>,
    /// Scratch folder for the bags and memories.
    #[arg(long, default_value = "eval-work")]
    pub work: PathBuf,
    /// Scan frames per home (default: config `sim.scan_frames`).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_FRAMES))]
    pub frames: Option<u32>,
    #[command(flatten)]
    pub model: ModelArgs,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// Also write the report as JSON to this file.
    #[arg(long)]
    pub json_out: Option<PathBuf>,
    /// Seeds evaluated at once, each on its own thread (each seed's pipeline runs on about
    /// one core; the report is the same, in seed order, whatever the number).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub jobs: u32,
    /// Measure grasps instead (issue 16): per home, a grasp of every mapped small object
    /// with the base at the navigation goal, checked against the true geometry.
    #[arg(long)]
    pub grasp: bool,
    /// Measure grounding instead: build each home's scan memory and `locate` every object
    /// with a parent in the true graph as "<class> on/in the <parent class>" (own table).
    #[arg(long)]
    pub locate: bool,
    /// Measure long-term tasks instead (issue 17, Table II): per home, after each change
    /// level a two-clause task ("put the X on the Y, then put the Z on the W") carried out by
    /// the daemon's loop on the simulated robot, judged from the simulator's truth.
    #[arg(long, conflicts_with_all = ["grasp", "locate"])]
    pub tasks: bool,
}

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Seed of the home (the same seed gives byte-identical output).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Scan frames (default: config `sim.scan_frames`).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_FRAMES))]
    pub frames: Option<u32>,
    /// Noise kinds: none, all, or a list of depth,labels,pose.
    #[arg(long, default_value = "none", value_parser = noise)]
    pub noise: NoiseSelection,
    /// Chunk compression of the bags: zstd, lz4 or none.
    #[arg(long, default_value = "zstd", value_parser = compression)]
    pub compression: Compression,
    /// Also save scan frame N as PNG (colour, false-colour and 16-bit depth, mask) into
    /// `OUT/png/` (repeatable).
    #[arg(long = "png", value_name = "N")]
    pub png: Vec<usize>,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Subcommand, Debug)]
pub enum MapCommand {
    /// Build the memory of a home from a scan bag.
    Build(MapBuildArgs),
    /// Apply new observations (a bag) to the memory as a new version.
    Update(MapUpdateArgs),
    /// Make an earlier version current again (as a new version; history is kept).
    Rollback(MapRollbackArgs),
    /// List the versions: number, parent, kind, source bag, frames used and lost.
    Log(MapLogArgs),
}

#[derive(Args, Debug)]
pub struct MapLogArgs {
    /// The memory folder.
    #[arg(long)]
    pub memory: PathBuf,
    /// Print `{"current": N, "versions": [...]}` instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct MapUpdateArgs {
    /// The observation bag (.mcap).
    #[arg(long)]
    pub bag: PathBuf,
    /// The memory folder.
    #[arg(long)]
    pub memory: PathBuf,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Apply even when a guard refuses (frames that see nothing mapped, depth contradicting
    /// most of what they see, or too much of the map removed).
    #[arg(long)]
    pub force: bool,
    /// Refuse a bag recovered from a cut-off file (by default its intact part is used, with a
    /// warning, and the version records the recovery).
    #[arg(long)]
    pub strict: bool,
    #[command(flatten)]
    pub output: OutputArgs,
}

#[derive(Args, Debug)]
pub struct MapRollbackArgs {
    /// The memory folder.
    #[arg(long)]
    pub memory: PathBuf,
    /// The version to return to.
    #[arg(long)]
    pub to: u32,
}

#[derive(Args, Debug)]
pub struct MapBuildArgs {
    /// The scan bag (.mcap).
    #[arg(long)]
    pub bag: PathBuf,
    /// The memory folder (created; must not hold a map yet).
    #[arg(long)]
    pub memory: PathBuf,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Refuse a bag recovered from a cut-off file (by default its intact part is used, with a
    /// warning, and the version records the recovery).
    #[arg(long)]
    pub strict: bool,
    #[command(flatten)]
    pub output: OutputArgs,
}

#[derive(Args, Debug)]
pub struct GraphArgs {
    /// The memory folder.
    #[arg(long)]
    pub memory: PathBuf,
    /// The version to show (default: the current one).
    #[arg(long)]
    pub version: Option<u32>,
    /// Show the difference from this version to --version (or the current one).
    #[arg(long)]
    pub diff: Option<u32>,
    /// Print JSON (the scene-graph document of DESIGN §4, or the diff).
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// The memory folder.
    #[arg(long)]
    pub memory: PathBuf,
    /// Folder to write map.png, graph.svg, graph.png and report.html into (created).
    #[arg(long)]
    pub out: PathBuf,
    /// The version to draw (default: the current one).
    #[arg(long)]
    pub version: Option<u32>,
    /// Draw what changed from this version to --version (or the current one).
    #[arg(long)]
    pub diff: Option<u32>,
    /// Voxel colours: each object in its palette colour (with a legend), or the voxels' own.
    #[arg(long, value_enum, default_value_t = dovsg::report::ColourBy::Object)]
    pub colour: dovsg::report::ColourBy,
    /// Print JSON (what was written).
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// The memory folder.
    #[arg(long)]
    pub memory: PathBuf,
    /// The MCAP file to write.
    #[arg(long)]
    pub foxglove: PathBuf,
    /// The version to export (default: the current one).
    #[arg(long)]
    pub version: Option<u32>,
    /// Print JSON (what was written).
    #[arg(long)]
    pub json: bool,
}

#[derive(Subcommand, Debug)]
pub enum BagCommand {
    /// List topics, types, message counts, time range and compression (like `ros2 bag info`).
    Info(BagFileArgs),
    /// Count the synchronised RGB-D frames and the skipped colour images by reason.
    Frames(BagFileArgs),
}

#[derive(Args, Debug)]
pub struct BagFileArgs {
    /// The .mcap file.
    pub file: PathBuf,
    /// Print one JSON document instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Subcommand, Debug)]
pub enum ConfigCommand {
    /// Validate a config file; exits 2 naming the bad key.
    Check(ConfigCheckArgs),
    /// Print the effective configuration (defaults + --config) as TOML.
    Dump,
}

#[derive(Args, Debug)]
pub struct ConfigCheckArgs {
    /// The file to check.
    pub file: PathBuf,
}

/// `--from`: `X,Y` or `X,Y,YAW` (metres, radians; yaw 0 when left out).
pub fn pose2(spec: &str) -> Result<dovsg::navigation::Pose2, String> {
    let v: Result<Vec<f64>, _> = spec.split(',').map(|s| s.trim().parse::<f64>()).collect();
    match v.as_deref() {
        Ok([x, y]) if x.is_finite() && y.is_finite() => {
            Ok(dovsg::navigation::Pose2::new(*x, *y, 0.0))
        }
        Ok([x, y, yaw]) if x.is_finite() && y.is_finite() && yaw.is_finite() => {
            Ok(dovsg::navigation::Pose2::new(*x, *y, *yaw))
        }
        _ => Err(format!(
            "{spec:?}: expected X,Y or X,Y,YAW (finite numbers)"
        )),
    }
}

#[derive(Args, Debug)]
pub struct NavigateArgs {
    /// The memory folder.
    #[arg(long)]
    pub memory: PathBuf,
    /// The target: a class name of the memory ("the table" and "table" are the same); until
    /// phrase grounding lands, the object of that class nearest the start is chosen.
    #[arg(long)]
    pub to: String,
    /// Start pose X,Y[,YAW] in the map frame (metres, radians); default: the floor position of
    /// the memory's last keyframe camera.
    #[arg(long, value_parser = pose2, allow_hyphen_values = true)]
    pub from: Option<dovsg::navigation::Pose2>,
    /// Print one JSON document.
    #[arg(long)]
    pub json: bool,
    /// Also draw the grid, inflated obstacles, labelled objects, the path and the goal here.
    #[arg(long, value_name = "FILE")]
    pub png: Option<PathBuf>,
    /// Then drive the base over ROS 2: publish /map and /dovsg/path, follow the path from
    /// /odom to /cmd_vel, stop at the goal (domain: config `ros.domain_id` or ROS_DOMAIN_ID).
    /// The base is taken to start at --from (or the default start).
    #[arg(long)]
    pub drive: bool,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    /// The memory folder (built by `map build`); every observation adds a version.
    #[arg(long)]
    pub memory: PathBuf,
    /// Run on the in-process simulated robot of synthetic home N (where its scan ended,
    /// config `sim.scan_frames` frames); the robot over ROS 2 is not built yet.
    #[arg(long)]
    pub sim_seed: Option<u64>,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Print one JSON document when it stops.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct SimRobotArgs {
    /// Seed of the home (as in `dovsg synth`).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// True start pose X,Y[,YAW] in the map frame; default: the floor pose of the last camera
    /// of the home's scan (config `sim.scan_frames` frames).
    #[arg(long, value_parser = pose2, allow_hyphen_values = true)]
    pub start: Option<dovsg::navigation::Pose2>,
    /// Scale of the odometry drift (0 = exact odometry, 1 = the simulator's default).
    #[arg(long, default_value_t = 1.0)]
    pub odom_noise: f64,
    /// Topic of the true pose (nav_msgs/Odometry in the map frame).
    #[arg(long, default_value = dovsg::jobs::sim_robot::DEFAULT_TRUTH_TOPIC)]
    pub truth_topic: String,
    /// Print one JSON document when it stops.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct BenchNavArgs {
    /// Seeds of the homes: a range `1..20` (inclusive) or a list.
    #[arg(long, default_value = "1..20", value_parser = seeds)]
    pub seeds: SeedList,
    /// Random reachable goals per home.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub goals: u32,
    /// Scale of the simulated odometry noise (0 = exact pose, 1 = the sim's default drift).
    #[arg(long, default_value_t = 1.0)]
    pub odom_noise: f64,
    /// Print one JSON document.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct PlanArgs {
    /// The task, e.g. "move the pen on the cabinet to the table".
    pub task: String,
    /// Ground each subtask in this memory folder and print the object ids.
    #[arg(long)]
    pub memory: Option<PathBuf>,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Print one JSON document (DESIGN §4 subtask JSON, plus `grounded` with --memory).
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct LocateArgs {
    /// The phrase, e.g. "the pen on the cabinet".
    pub phrase: String,
    /// The memory folder.
    #[arg(long)]
    pub memory: PathBuf,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Print one JSON document.
    #[arg(long)]
    pub json: bool,
}

/// `--joints q1,...,q6` (radians).
fn joints(spec: &str) -> Result<dovsg::manipulation::Joints, String> {
    dovsg::manipulation::parse_joints(spec)
        .ok_or_else(|| format!("{spec:?}: expected six finite numbers q1,...,q6 (radians)"))
}

/// `--pose x,y,z,qx,qy,qz,qw`.
fn pose(spec: &str) -> Result<dovsg::manipulation::PoseXyzw, String> {
    dovsg::manipulation::parse_pose(spec).ok_or_else(|| {
        format!("{spec:?}: expected x,y,z,qx,qy,qz,qw (metres; a non-zero quaternion)")
    })
}

/// `--frame link_tcp|link_eef`.
fn frame(name: &str) -> Result<dovsg::manipulation::Frame, String> {
    match name {
        "link_tcp" => Ok(dovsg::manipulation::Frame::Tcp),
        "link_eef" => Ok(dovsg::manipulation::Frame::Eef),
        other => Err(format!("{other:?}: expected link_tcp or link_eef")),
    }
}

/// `--base X,Y,YAW` (metres, radians, `map`).
fn base_pose(spec: &str) -> Result<dovsg::navigation::Pose2, String> {
    let v: Option<Vec<f64>> = spec.split(',').map(|s| s.trim().parse().ok()).collect();
    match v.as_deref() {
        Some(&[x, y, yaw]) if x.is_finite() && y.is_finite() && yaw.is_finite() => {
            Ok(dovsg::navigation::Pose2::new(x, y, yaw))
        }
        _ => Err(format!("{spec:?}: expected X,Y,YAW (metres, radians)")),
    }
}

/// `--relation on|inside`.
fn relation(name: &str) -> Result<dovsg::manipulation::PlaceRelation, String> {
    match name {
        "on" => Ok(dovsg::manipulation::PlaceRelation::On),
        "inside" => Ok(dovsg::manipulation::PlaceRelation::Inside),
        other => Err(format!("{other:?}: expected on or inside")),
    }
}

#[derive(Subcommand, Debug)]
pub enum ArmCommand {
    /// Poses of link_eef and link_tcp in link_base for a joint vector (radians in, metres out).
    Fk(ArmFkArgs),
    /// Joints that put link_tcp (or link_eef) at a pose in link_base; exit 1 when none does.
    Ik(ArmIkArgs),
}

#[derive(Args, Debug)]
pub struct ArmFkArgs {
    /// Joint angles q1,...,q6, radians.
    #[arg(long, value_parser = joints, allow_hyphen_values = true)]
    pub joints: dovsg::manipulation::Joints,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ArmIkArgs {
    /// Target pose in link_base: x,y,z (metres), qx,qy,qz,qw.
    #[arg(long, value_parser = pose, allow_hyphen_values = true)]
    pub pose: dovsg::manipulation::PoseXyzw,
    /// The frame placed at the pose: link_tcp or link_eef.
    #[arg(long, default_value = "link_tcp", value_parser = frame)]
    pub frame: dovsg::manipulation::Frame,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct GraspArgs {
    /// The memory folder.
    #[arg(long)]
    pub memory: PathBuf,
    /// The object, by class name ("the pen" is class `pen`).
    #[arg(long)]
    pub object: String,
    /// Base pose X,Y,YAW in map (default: the navigation goal beside the object).
    #[arg(long, value_parser = base_pose, allow_hyphen_values = true)]
    pub base: Option<dovsg::navigation::Pose2>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct PlaceArgs {
    /// The memory folder.
    #[arg(long)]
    pub memory: PathBuf,
    /// The target, by class name ("the table" is class `table`).
    #[arg(long)]
    pub on: String,
    /// The held object, by class name; its grasp is planned from the goal beside it.
    #[arg(long)]
    pub holding: String,
    /// Base pose X,Y,YAW in map at the place (default: the navigation goal beside the target).
    #[arg(long, value_parser = base_pose, allow_hyphen_values = true)]
    pub base: Option<dovsg::navigation::Pose2>,
    /// On the target's top, or inside it (a container).
    #[arg(long, default_value = "on", value_parser = relation)]
    pub relation: dovsg::manipulation::PlaceRelation,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_ranges_and_lists_are_bounded() {
        assert_eq!(seeds("1..3"), Ok(SeedList(vec![1, 2, 3])));
        assert_eq!(seeds("4, 7,9"), Ok(SeedList(vec![4, 7, 9])));
        assert!(seeds("3..1").is_err_and(|e| e.contains("empty")));
        assert!(seeds("0..4000000000").is_err_and(|e| e.contains("at most")));
        assert!(seeds("0..18446744073709551615").is_err_and(|e| e.contains("at most")));
        assert!(seeds("a..b").is_err());
        assert!(seeds("").is_err());
    }

    #[test]
    fn value_types_parse_and_name_the_bad_value() {
        assert_eq!(compression("lz4"), Ok(Compression::Lz4));
        assert!(compression("gzip").is_err_and(|e| e.contains("gzip")));
        assert_eq!(level("shift"), Ok(ChangeLevel::Shift));
        assert!(level("huge").is_err_and(|e| e.contains("minor")));
        assert!(kernel("fft").is_err_and(|e| e.contains("dbscan")));
        assert!(noise("depth,labels").is_ok_and(|n| n.depth && n.labels && !n.pose));
    }

    #[test]
    fn start_poses_parse() {
        assert!(pose2("1,-2.5").is_ok_and(|p| p.x == 1.0 && p.y == -2.5 && p.yaw == 0.0));
        assert!(pose2("-1, 2, 0.5").is_ok_and(|p| p.x == -1.0 && p.yaw == 0.5));
        assert!(pose2("1").is_err_and(|e| e.contains("X,Y")));
        assert!(pose2("1,nan").is_err());
        assert!(pose2("1,2,3,4").is_err());
    }

    #[test]
    fn the_cli_shape_is_valid() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
    }
}
