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
    /// Benchmarks of the geometry kernels.
    #[command(subcommand)]
    Bench(BenchCommand),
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

#[derive(Subcommand, Debug)]
enum BenchCommand {
    /// Write the seeded benchmark point sets and their manifest (manifest.json) into a folder.
    Data(BenchDataArgs),
    /// Time the geometry kernels on the point sets of a folder (one thread, best of --repeat).
    Kernels(BenchKernelsArgs),
}

#[derive(Args, Debug)]
struct BenchDataArgs {
    /// Folder to write (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Seed of the synthetic sets.
    #[arg(long, default_value_t = 2024)]
    seed: u64,
}

#[derive(Args, Debug)]
struct BenchKernelsArgs {
    /// Folder with manifest.json and the point sets (see `dovsg bench data`).
    #[arg(long, value_name = "DIR")]
    data: PathBuf,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Runs per kernel; the fastest is reported.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..))]
    repeat: u64,
    /// Only these kernels (repeatable); all by default.
    #[arg(long, value_name = "NAME", value_parser = ["voxel", "dbscan", "knn", "normals"])]
    kernel: Vec<String>,
    /// Also write each kernel's output into this folder (for comparison).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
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
        Command::Bench(BenchCommand::Data(args)) => bench_data(&args),
        Command::Bench(BenchCommand::Kernels(args)) => bench_kernels(&args),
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
