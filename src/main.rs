//! The `dovsg` command line: parses arguments, loads the config, and calls one function per
//! command. Exit codes: 0 success, 1 failure at run time, 2 bad usage, config or input.

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use dovsg::config::Config;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "dovsg",
    version,
    about = "Dynamic open-vocabulary 3D scene graphs for a mobile manipulator"
)]
struct Cli {
    /// Configuration file (TOML) laid over the defaults of config/default.toml.
    #[arg(long, global = true, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Log level: error, warn, info, debug or trace (RUST_LOG overrides).
    #[arg(long, global = true, value_name = "LEVEL", default_value = "info")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Check or print configuration.
    #[command(subcommand)]
    Config(ConfigCommand),
    /// Inspect ROS 2 MCAP bags.
    #[command(subcommand)]
    Bag(BagCommand),
}

#[derive(Subcommand, Debug)]
enum BagCommand {
    /// List topics, types, message counts, time range and compression (like `ros2 bag info`).
    Info(BagFileArgs),
    /// Count the synchronised RGB-D frames and the skipped colour images by reason.
    Frames(BagFileArgs),
}

#[derive(Args, Debug)]
struct BagFileArgs {
    /// The .mcap file.
    file: PathBuf,
    /// Print one JSON document instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand, Debug)]
enum ConfigCommand {
    /// Validate a config file; exits 2 naming the bad key.
    Check(ConfigCheckArgs),
    /// Print the effective configuration (defaults + --config) as TOML.
    Dump,
}

#[derive(Args, Debug)]
struct ConfigCheckArgs {
    /// The file to check.
    file: PathBuf,
}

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
    }
}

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
