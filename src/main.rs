//! The `dovsg` command line: parses arguments, loads the config, and calls one function per
//! command. Exit codes: 0 success, 1 failure at run time, 2 bad usage, config or input.

use anyhow::Context;
use clap::Parser;
use dovsg::bag::Compression;
use dovsg::config::Config;
use dovsg::executive::ExecError;
use dovsg::executive::map_build::BuildOptions;
use dovsg::executive::synth::SynthOptions;
use dovsg::memory::graph_json::{GraphDiff, SceneGraphJson};
use dovsg::memory::store::Store;
use dovsg::sim::NoiseSelection;
use std::path::PathBuf;
use std::process::ExitCode;

mod cli;
use cli::*;

/// How a command failed, which decides the exit code.
enum Failure {
    /// Bad usage, config or input: exit 2.
    Input(anyhow::Error),
    /// Failure while running: exit 1.
    Runtime(anyhow::Error),
}

impl Failure {
    fn input(e: impl Into<anyhow::Error>) -> Self {
        Failure::Input(e.into())
    }
}

impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        Failure::Runtime(e)
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // clap prints help/version to stdout (exit 0) and usage errors to stderr (exit 2).
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    init_logging(&cli.log);
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
        Err(Failure::Runtime(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn init_logging(level: &str) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env()
        .or_else(|_| EnvFilter::try_new(level))
        .unwrap_or_else(|_| EnvFilter::new("info"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .init();
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Config(ConfigCommand::Check(args)) => config_check(&args.file),
        Command::Config(ConfigCommand::Dump) => {
            let config = load_config(&cli.config)?;
            print!("{}", config.to_toml());
            Ok(())
        }
        Command::Bag(BagCommand::Info(args)) => bag_info(&args),
        Command::Bag(BagCommand::Frames(args)) => {
            let config = load_config(&cli.config)?;
            bag_frames(&args, &config)
        }
        Command::Synth(args) => {
            let config = load_config(&cli.config)?;
            synth(&args, &config)
        }
        Command::Map(MapCommand::Build(args)) => {
            let config = load_config(&cli.config)?;
            map_build(&args, &config)
        }
        Command::Map(MapCommand::Update(args)) => {
            let config = load_config(&cli.config)?;
            map_update(&args, &config)
        }
        Command::Map(MapCommand::Rollback(args)) => {
            let version = dovsg::executive::map_update::rollback_memory(&args.memory, args.to)
                .map_err(|e| {
                    exec_failure(e, format!("map rollback of {}", args.memory.display()))
                })?;
            println!(
                "memory {}: version {} is now current (a copy of version {})",
                args.memory.display(),
                version,
                args.to
            );
            Ok(())
        }
        Command::Graph(args) => graph(&args),
        Command::Eval(args) => {
            let config = load_config(&cli.config)?;
            eval(&args, &config)
        }
        Command::Demo(args) => {
            let config = load_config(&cli.config)?;
            let noise = NoiseSelection::parse(&args.noise)
                .with_context(|| format!("--noise {}", args.noise))
                .map_err(Failure::input)?;
            let opts = dovsg::executive::demo::DemoOptions {
                seed: args.seed,
                out: args.out.clone(),
                offline: args.offline,
                noise,
                frames: args.frames,
            };
            dovsg::executive::demo::run_demo(&config, &opts)
                .map_err(|e| exec_failure(e, "demo".to_string()))?;
            Ok(())
        }
        Command::Bench(BenchCommand::Data(args)) => bench_data(&args),
        Command::Bench(BenchCommand::Kernels(args)) => bench_kernels(&args),
        Command::Bench(BenchCommand::Map(args)) => {
            let config = load_config(&cli.config)?;
            let noise = NoiseSelection::parse(&args.noise)
                .with_context(|| format!("--noise {}", args.noise))
                .map_err(Failure::input)?;
            let opts = dovsg::executive::bench_map::BenchMapOptions {
                seed: args.seed,
                work: args.work.clone(),
                room_m: args.room_m,
                frames: args.frames,
                noise,
            };
            let report = dovsg::executive::bench_map::bench_map(&config, &opts)
                .map_err(|e| exec_failure(e, "bench map".to_string()))?;
            print_json(&report)
        }
    }
}

fn bench_failure(e: dovsg::bench::BenchError) -> Failure {
    if e.is_input() {
        Failure::Input(e.into())
    } else {
        Failure::Runtime(e.into())
    }
}

fn bench_data(args: &BenchDataArgs) -> Result<(), Failure> {
    dovsg::bench::data::write_data_set(&args.out, args.seed).map_err(bench_failure)?;
    println!("{}", args.out.join(dovsg::bench::data::MANIFEST).display());
    Ok(())
}

fn bench_kernels(args: &BenchKernelsArgs) -> Result<(), Failure> {
    use dovsg::bench::kernels::{Kernel, run_kernels};
    let kernels: Vec<Kernel> = if args.kernel.is_empty() {
        Kernel::ALL.to_vec()
    } else {
        // clap restricted the names to the known ones.
        args.kernel
            .iter()
            .filter_map(|n| Kernel::from_name(n))
            .collect()
    };
    let report = run_kernels(
        &args.data,
        &kernels,
        args.repeat as usize,
        args.out.as_deref(),
    )
    .map_err(bench_failure)?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&report).context("serialise report")?
        );
    } else {
        print!("{}", report.to_table());
    }
    Ok(())
}

fn eval(args: &EvalArgs, config: &Config) -> Result<(), Failure> {
    let seeds = parse_seeds(&args.seeds)
        .filter(|s| !s.is_empty())
        .ok_or_else(|| {
            Failure::input(anyhow::anyhow!(
                "--seeds {}: expected A..B or a list A,B,C",
                args.seeds
            ))
        })?;
    let noise = NoiseSelection::parse(&args.noise)
        .with_context(|| format!("--noise {}", args.noise))
        .map_err(Failure::input)?;
    let mut levels = Vec::new();
    for name in args
        .levels
        .split(',')
        .map(str::trim)
        .filter(|n| !n.is_empty())
    {
        let level = dovsg::sim::ChangeLevel::ALL
            .into_iter()
            .find(|l| l.name() == name)
            .ok_or_else(|| {
                Failure::input(anyhow::anyhow!(
                    "--levels: unknown level {name:?} (minor, appearance, shift, removal)"
                ))
            })?;
        levels.push(level);
    }
    let opts = dovsg::executive::eval::EvalOptions {
        seeds,
        noise,
        levels,
        work: args.work.clone(),
        frames: args.frames,
        offline: args.offline,
        quiet: args.quiet,
    };
    let report = dovsg::executive::eval::evaluate(config, &opts)
        .map_err(|e| exec_failure(e, "eval".to_string()))?;
    if let Some(path) = &args.json_out {
        std::fs::write(
            path,
            serde_json::to_string_pretty(&report).context("JSON output")?,
        )
        .with_context(|| format!("write {}", path.display()))?;
    }
    print!("{}", report.to_text());
    Ok(())
}

fn exec_failure(e: ExecError, context: String) -> Failure {
    let bad_input = e.is_bad_input();
    let e = anyhow::Error::new(e).context(context);
    if bad_input {
        Failure::Input(e)
    } else {
        Failure::Runtime(e)
    }
}

fn print_json<T: serde::Serialize>(value: &T) -> Result<(), Failure> {
    println!(
        "{}",
        serde_json::to_string_pretty(value).context("JSON output")?
    );
    Ok(())
}

fn synth(args: &SynthArgs, config: &Config) -> Result<(), Failure> {
    let noise = NoiseSelection::parse(&args.noise)
        .with_context(|| format!("--noise {}", args.noise))
        .map_err(Failure::input)?;
    let compression = match args.compression.as_str() {
        "zstd" => Compression::Zstd,
        "lz4" => Compression::Lz4,
        "none" => Compression::None,
        other => {
            return Err(Failure::input(anyhow::anyhow!(
                "--compression {other}: expected zstd, lz4 or none"
            )));
        }
    };
    let opts = SynthOptions {
        seed: args.seed,
        out: args.out.clone(),
        frames: args.frames,
        noise,
        compression,
        quiet: args.quiet,
        png_frames: args.png.clone(),
    };
    let report = dovsg::executive::synth::synth(config, &opts)
        .map_err(|e| exec_failure(e, format!("synth into {}", args.out.display())))?;
    print_json(&report)
}

fn map_build(args: &MapBuildArgs, config: &Config) -> Result<(), Failure> {
    let opts = BuildOptions {
        bag: args.bag.clone(),
        memory: args.memory.clone(),
        offline: args.offline,
        quiet: args.quiet,
    };
    let report = dovsg::executive::map_build::build_map(config, &opts)
        .map_err(|e| exec_failure(e, format!("map build from {}", args.bag.display())))?;
    if args.json {
        return print_json(&report);
    }
    println!("memory {} version {}", report.memory, report.version);
    println!(
        "frames: {} synchronised, {} keyframes, {} skipped {}",
        report.sync.frames,
        report.keyframes,
        report.sync.skipped.total(),
        serde_json::to_string(&report.sync.skipped).unwrap_or_default()
    );
    println!(
        "detections: {} in, {} kept by the 2D filters, {} became 3D candidates; dropped: {}",
        report.filters.input,
        report.filters.kept,
        report.mapping.detections.kept,
        serde_json::to_string(&serde_json::json!({
            "filters": &report.filters, "labels": &report.labels, "mapping": &report.mapping.detections
        }))
        .unwrap_or_default()
    );
    match &report.floor {
        Some(f) => println!(
            "floor: {:?}, tilt {:.2} deg, height {:.3} m, {} inliers of {}",
            f.source, f.tilt_deg, f.height_m, f.inliers, f.points
        ),
        None => println!("floor: not found, poses used as they are"),
    }
    println!(
        "objects: {}, voxels: {}, edges: {}, text features: {}",
        report.objects, report.voxels, report.edges, report.text_features
    );
    for (stage, t) in &report.stage_seconds.0 {
        println!("  {stage:>16}: {t:.2} s");
    }
    if let Some(mb) = report.peak_memory_mb {
        println!("peak memory: {mb:.0} MB");
    }
    println!(
        "store: {:.1} MB, keyframes: {:.1} MB",
        report.store_bytes as f64 / 1e6,
        report.keyframes_bytes as f64 / 1e6
    );
    Ok(())
}

fn map_update(args: &MapUpdateArgs, config: &Config) -> Result<(), Failure> {
    let opts = dovsg::executive::map_update::UpdateOptions {
        bag: args.bag.clone(),
        memory: args.memory.clone(),
        offline: args.offline,
        quiet: args.quiet,
        force: args.force,
    };
    let s = dovsg::executive::map_update::update_memory(config, &opts)
        .map_err(|e| exec_failure(e, format!("map update from {}", args.bag.display())))?;
    if args.json {
        return print_json(&s);
    }
    let u = &s.update;
    println!(
        "memory {}: version {} -> {}",
        s.memory, s.from_version, s.version
    );
    println!(
        "frames: {}, stored voxels seen: {}, obsolete: {} ({:.1} % of those seen)",
        u.frames,
        u.visible_voxels,
        u.obsolete_voxels,
        100.0 * u.contradicted_fraction
    );
    println!(
        "objects: removed {:?}, trimmed {:?}, moved (re-identified) {:?}, added {:?}",
        u.removed, u.trimmed, u.reidentified, u.added
    );
    println!(
        "edges recomputed for {} objects, changed for {:?}",
        u.affected.len(),
        u.changed_edges
    );
    if let Some(f) = &u.forced {
        println!("forced past: {f}");
    }
    for (stage, t) in &s.stage_seconds.0 {
        println!("  {stage:>16}: {t:.2} s");
    }
    Ok(())
}

fn graph(args: &GraphArgs) -> Result<(), Failure> {
    let ctx = || format!("memory {}", args.memory.display());
    let store = Store::open(&args.memory)
        .with_context(ctx)
        .map_err(Failure::input)?;
    let doc = |v: Option<u32>| -> Result<SceneGraphJson, Failure> {
        let version = match v {
            Some(v) => v,
            None => store
                .head()
                .with_context(ctx)
                .map_err(Failure::input)?
                .ok_or_else(|| Failure::input(anyhow::anyhow!("{}: no map yet", ctx())))?,
        };
        let (map, graph) = store
            .load(Some(version))
            .with_context(ctx)
            .map_err(Failure::input)?;
        let stamp = store
            .versions()
            .with_context(ctx)
            .map_err(Failure::input)?
            .iter()
            .find(|i| i.version == version)
            .map(|i| i.stamp_ns)
            .unwrap_or(0);
        Ok(SceneGraphJson::new(version, stamp, &map, &graph))
    };
    let after = doc(args.version)?;
    match args.diff {
        Some(from) => {
            let before = doc(Some(from))?;
            let diff = GraphDiff::between(&before, &after, MOVED_THRESHOLD_M);
            if args.json {
                print_json(&diff)
            } else {
                print!("{}", diff.to_text());
                Ok(())
            }
        }
        None if args.json => {
            println!("{}", after.to_json_pretty());
            Ok(())
        }
        None => {
            println!(
                "version {} ({} objects, {} edges)",
                after.version,
                after.objects.len(),
                after.edges.len()
            );
            let class_of = |id: u32| {
                after
                    .objects
                    .iter()
                    .find(|o| o.id == id)
                    .map(|o| o.class.as_str())
                    .unwrap_or("?")
            };
            for o in &after.objects {
                let edge = after.edges.iter().find(|e| e.child == o.id);
                let rel = match edge {
                    None => "(no relation)".to_string(),
                    Some(e) => match e.parent {
                        None => format!("{:?} the floor", e.relation).to_lowercase(),
                        Some(p) => format!(
                            "{} {} #{p}",
                            format!("{:?}", e.relation).to_lowercase(),
                            class_of(p)
                        ),
                    },
                };
                println!(
                    "  #{:<4} {:<10} at ({:6.2}, {:6.2}, {:5.2})  {} voxels  {}",
                    o.id, o.class, o.centroid[0], o.centroid[1], o.centroid[2], o.n_voxels, rel
                );
            }
            Ok(())
        }
    }
}

/// An object counts as moved in a diff when its centroid shifts more than this (metres).
const MOVED_THRESHOLD_M: f32 = 0.05;

fn bag_context(file: &std::path::Path) -> String {
    format!("bag {}", file.display())
}

fn bag_info(args: &BagFileArgs) -> Result<(), Failure> {
    let reader = dovsg::bag::BagReader::open(&args.file)
        .with_context(|| bag_context(&args.file))
        .map_err(Failure::input)?;
    let info = reader.info();
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&info).context("JSON output")?
        );
    } else {
        print!("{info}");
    }
    Ok(())
}

fn bag_frames(args: &BagFileArgs, config: &Config) -> Result<(), Failure> {
    let reader = dovsg::bag::BagReader::open(&args.file)
        .with_context(|| bag_context(&args.file))
        .map_err(Failure::input)?;
    let mut sync = dovsg::bag::FrameSync::new(&reader, config)
        .with_context(|| bag_context(&args.file))
        .map_err(Failure::input)?;
    for frame in sync.by_ref() {
        frame
            .with_context(|| bag_context(&args.file))
            .map_err(Failure::input)?;
    }
    let stats = *sync.stats();
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&stats).context("JSON output")?
        );
    } else {
        let s = &stats.skipped;
        println!("frames: {}", stats.frames);
        println!("skipped: {}", s.total());
        for (name, n) in [
            ("no_camera_info", s.no_camera_info),
            ("bad_color", s.bad_color),
            ("no_depth", s.no_depth),
            ("bad_depth", s.bad_depth),
            ("size_mismatch", s.size_mismatch),
            ("bad_camera_info", s.bad_camera_info),
            ("no_transform", s.no_transform),
        ] {
            println!("  {name}: {n}");
        }
        println!(
            "frames_without_detections: {}",
            stats.frames_without_detections
        );
        println!("bad_transforms: {}", stats.bad_transforms);
        println!("bad_messages: {}", stats.bad_messages);
    }
    Ok(())
}

fn load_config(path: &Option<PathBuf>) -> Result<Config, Failure> {
    Config::load(path.as_deref())
        .with_context(|| match path {
            Some(p) => format!("config {}", p.display()),
            None => "default config".to_string(),
        })
        .map_err(Failure::input)
}

fn config_check(file: &std::path::Path) -> Result<(), Failure> {
    Config::load(Some(file))
        .with_context(|| format!("config {}", file.display()))
        .map_err(Failure::input)?;
    println!("{}: ok", file.display());
    Ok(())
}
