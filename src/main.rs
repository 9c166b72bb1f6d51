//! The `dovsg` command line: parses arguments, loads the config, and calls one function per
//! command; what the command returns is printed (text, or JSON with `--json`). Exit codes: 0
//! success, 1 failure at run time, 2 bad usage, config or input.

use anyhow::Context;
use clap::Parser;
use dovsg::config::Config;
use dovsg::jobs::{self, JobError, Report};
use std::path::{Path, PathBuf};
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
            eprintln!("error: {}", error_text(&e));
            ExitCode::from(2)
        }
        Err(Failure::Runtime(e)) => {
            eprintln!("error: {}", error_text(&e));
            ExitCode::from(1)
        }
    }
}

/// The error and its causes on one line, each said once: many errors already put their
/// source's text in their own (`memory store X: disk I/O error`), and printing the chain as
/// well (`{:#}`) would say it twice.
fn error_text(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if text.is_empty() || out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out += ": ";
        }
        out += &text;
    }
    out
}

/// A flag that SIGINT and SIGTERM raise, for the commands that drive something and must stop
/// it before they exit. A second SIGINT exits at once (for a loop that no longer looks).
fn stop_on_signals() -> Result<std::sync::Arc<std::sync::atomic::AtomicBool>, Failure> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for signal in [SIGINT, SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(signal, 1, flag.clone())
            .and_then(|_| signal_hook::flag::register(signal, flag.clone()))
            .context("cannot install the SIGINT/SIGTERM handlers")?;
    }
    Ok(flag)
}

fn init_logging(level: &str) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env()
        .or_else(|_| EnvFilter::try_new(level))
        .unwrap_or_else(|_| EnvFilter::new("info"));
    // RustDDS logs a warning per large datagram; keep its target at `error` unless asked.
    let filter = dovsg::ros::quiet_rustdds(filter);
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .init();
}

fn run(cli: Cli) -> Result<(), Failure> {
    let config = || load_config(&cli.config);
    match &cli.command {
        Command::Config(ConfigCommand::Check(args)) => {
            load_config(&Some(args.file.clone()))?;
            println!("{}: ok", args.file.display());
            Ok(())
        }
        Command::Config(ConfigCommand::Dump) => {
            print!("{}", config()?.to_toml());
            Ok(())
        }
        Command::Bag(BagCommand::Info(args)) => emit(
            jobs::bag::bag_info(&args.file),
            args.json,
            &bag_context(&args.file),
        ),
        Command::Bag(BagCommand::Frames(args)) => emit(
            jobs::bag::bag_frames(&args.file, &config()?),
            args.json,
            &bag_context(&args.file),
        ),
        Command::Synth(args) => {
            let opts = jobs::synth::SynthOptions {
                seed: args.seed,
                out: args.out.clone(),
                frames: args.frames,
                noise: args.noise,
                compression: args.compression,
                quiet: args.quiet,
                png_frames: args.png.clone(),
            };
            let context = format!("synth into {}", args.out.display());
            emit(jobs::synth::synth(&config()?, &opts), true, &context)
        }
        Command::Map(MapCommand::Build(args)) => {
            let opts = jobs::build::BuildOptions {
                bag: args.bag.clone(),
                memory: args.memory.clone(),
                offline: args.model.offline,
                quiet: args.output.quiet,
                strict: args.strict,
            };
            let context = format!("map build from {}", args.bag.display());
            emit(
                jobs::build::build_map(&config()?, &opts),
                args.output.json,
                &context,
            )
        }
        Command::Map(MapCommand::Update(args)) => {
            let opts = jobs::update::UpdateOptions {
                bag: args.bag.clone(),
                memory: args.memory.clone(),
                offline: args.model.offline,
                quiet: args.output.quiet,
                force: args.force,
                strict: args.strict,
            };
            let context = format!("map update from {}", args.bag.display());
            emit(
                jobs::update::update_memory(&config()?, &opts),
                args.output.json,
                &context,
            )
        }
        Command::Map(MapCommand::Log(args)) => {
            config()?;
            let context = format!("memory {}", args.memory.display());
            emit(jobs::log::memory_log(&args.memory), args.json, &context)
        }
        Command::Map(MapCommand::Rollback(args)) => {
            // Not used by a rollback, but a --config that does not load is an error everywhere.
            config()?;
            let context = format!("map rollback of {}", args.memory.display());
            emit(
                jobs::rollback::rollback_memory(&args.memory, args.to),
                false,
                &context,
            )
        }
        Command::Graph(args) => {
            let opts = jobs::graph::GraphOptions {
                memory: args.memory.clone(),
                version: args.version,
                diff_from: args.diff,
                moved: config()?.update.moved_rule(),
            };
            let context = format!("memory {}", args.memory.display());
            emit(jobs::graph::graph(&opts), args.json, &context)
        }
        Command::Report(args) => {
            let opts = jobs::report::ReportOptions {
                memory: args.memory.clone(),
                out: args.out.clone(),
                version: args.version,
                diff_from: args.diff,
                colour: args.colour,
                moved: config()?.update.moved_rule(),
                notes: Vec::new(),
                quiet: false,
            };
            let context = format!("memory {}", args.memory.display());
            emit(jobs::report::report(&config()?, &opts), args.json, &context)
        }
        Command::Export(args) => {
            let opts = jobs::export::ExportOptions {
                memory: args.memory.clone(),
                foxglove: args.foxglove.clone(),
                version: args.version,
            };
            let context = format!("memory {}", args.memory.display());
            emit(jobs::export::export(&opts), args.json, &context)
        }
        Command::Eval(args) if args.grasp => {
            let opts = dovsg::eval::grasp::GraspEvalOptions {
                seeds: args.seeds.0.clone(),
                noise: args.noise,
                work: args.work.clone(),
                frames: args.frames,
                quiet: args.quiet,
                json_out: args.json_out.clone(),
            };
            emit(
                dovsg::eval::grasp::evaluate_grasps(&config()?, &opts),
                false,
                "eval --grasp",
            )
        }
        Command::Eval(args) => {
            let opts = dovsg::eval::harness::EvalOptions {
                seeds: args.seeds.0.clone(),
                noise: args.noise,
                levels: args.levels.clone(),
                work: args.work.clone(),
                frames: args.frames,
                offline: args.model.offline,
                quiet: args.quiet,
                json_out: args.json_out.clone(),
                jobs: args.jobs as usize,
            };
            if args.tasks {
                return emit(
                    dovsg::eval::tasks::evaluate_tasks(&config()?, &opts),
                    false,
                    "eval --tasks",
                );
            }
            if args.locate {
                return emit(
                    dovsg::eval::locate::evaluate_locate(&config()?, &opts),
                    false,
                    "eval --locate",
                );
            }
            emit(
                dovsg::eval::harness::evaluate(&config()?, &opts),
                false,
                "eval",
            )
        }
        Command::Demo(args) => {
            let opts = jobs::demo::DemoOptions {
                seed: args.seed,
                out: args.out.clone(),
                offline: args.model.offline,
                noise: args.noise,
                frames: args.frames,
            };
            // The demo prints each step as it completes; its result is already on stdout.
            jobs::demo::run_demo(&config()?, &opts).map_err(|e| job_failure(e, "demo"))?;
            Ok(())
        }
        Command::Bench(BenchCommand::Data(args)) => emit(
            jobs::bench::bench_data(&args.out, args.seed),
            false,
            "bench data",
        ),
        Command::Bench(BenchCommand::Kernels(args)) => emit(
            jobs::bench::bench_kernels(
                &args.data,
                &args.kernel,
                args.repeat as usize,
                args.out.as_deref(),
            ),
            args.json,
            "bench kernels",
        ),
        Command::Bench(BenchCommand::Map(args)) => {
            let opts = jobs::bench::BenchMapOptions {
                seed: args.seed,
                work: args.work.clone(),
                room_m: args.room_m,
                frames: args.frames,
                noise: args.noise,
            };
            emit(jobs::bench::bench_map(&config()?, &opts), true, "bench map")
        }
        Command::Navigate(args) => {
            let opts = jobs::navigate::NavigateOptions {
                memory: args.memory.clone(),
                to: args.to.clone(),
                from: args.from,
                png: args.png.clone(),
                drive: args.drive,
                cancel: if args.drive {
                    stop_on_signals()?
                } else {
                    Default::default()
                },
            };
            let context = format!("navigate in {}", args.memory.display());
            emit(
                jobs::navigate::navigate(&config()?, &opts),
                args.json,
                &context,
            )
        }
        Command::SimRobot(args) => {
            if !(args.odom_noise.is_finite() && args.odom_noise >= 0.0) {
                return Err(Failure::Input(anyhow::anyhow!(
                    "--odom-noise {}: expected a finite number >= 0",
                    args.odom_noise
                )));
            }
            let job = jobs::sim_robot::SimRobotJob {
                seed: args.seed,
                start: args.start,
                odom_noise: args.odom_noise,
                truth_topic: args.truth_topic.clone(),
            };
            let stop = stop_on_signals()?;
            emit(
                jobs::sim_robot::sim_robot(&config()?, &job, &stop),
                args.json,
                "sim-robot",
            )
        }
        Command::Run(args) => {
            let opts = jobs::run::RunOptions {
                memory: args.memory.clone(),
                sim_seed: args.sim_seed,
                offline: args.model.offline,
            };
            let stop = stop_on_signals()?;
            let context = format!("run on memory {}", args.memory.display());
            emit(
                jobs::run::run(&config()?, &opts, &stop),
                args.json,
                &context,
            )
        }
        Command::Arm(ArmCommand::Fk(args)) => {
            emit(jobs::arm::arm_fk_job(&args.joints), args.json, "arm fk")
        }
        Command::Arm(ArmCommand::Ik(args)) => emit(
            jobs::arm::arm_ik_job(&config()?, &args.pose, args.frame),
            args.json,
            "arm ik",
        ),
        Command::Grasp(args) => {
            let opts = jobs::grasp::GraspOptions {
                memory: args.memory.clone(),
                object: args.object.clone(),
                base: args.base,
            };
            let context = format!("grasp in {}", args.memory.display());
            emit(
                jobs::grasp::grasp_job(&config()?, &opts),
                args.json,
                &context,
            )
        }
        Command::Bench(BenchCommand::Nav(args)) => {
            let opts = dovsg::eval::navigation::NavEvalOptions {
                seeds: args.seeds.0.clone(),
                goals_per_seed: args.goals as usize,
                odom_noise_scale: args.odom_noise,
            };
            emit(
                dovsg::eval::navigation::evaluate_navigation(&config()?, &opts),
                args.json,
                "bench nav",
            )
        }
        Command::Place(args) => {
            let opts = jobs::grasp::PlaceOptions {
                memory: args.memory.clone(),
                on: args.on.clone(),
                holding: args.holding.clone(),
                base: args.base,
                relation: args.relation,
            };
            let context = format!("place in {}", args.memory.display());
            emit(
                jobs::grasp::place_job(&config()?, &opts),
                args.json,
                &context,
            )
        }
        Command::Plan(args) => {
            let opts = jobs::plan::PlanOptions {
                task: args.task.clone(),
                memory: args.memory.clone(),
                offline: args.model.offline,
            };
            emit(jobs::plan::plan(&config()?, &opts), args.json, "plan")
        }
        Command::Locate(args) => {
            let opts = jobs::locate::LocateOptions {
                memory: args.memory.clone(),
                phrase: args.phrase.clone(),
                offline: args.model.offline,
            };
            let context = format!("locate in {}", args.memory.display());
            emit(jobs::locate::locate(&config()?, &opts), args.json, &context)
        }
        Command::Perceive(args) => perceive(&config()?, args),
    }
}

/// `perceive`: the bag copy or the live node, with the ONNX chain of `perception.models`.
fn perceive(config: &Config, args: &PerceiveArgs) -> Result<(), Failure> {
    use jobs::perceive::{PerceiveOptions, perceive_bag, perceive_live};
    let load = || -> Result<Box<dyn dovsg::perception::FramePerception>, _> {
        Ok(Box::new(dovsg::perception::onnx::OnnxChain::load(
            &config.perception,
        )?))
    };
    if args.live {
        let stop = stop_on_signals()?;
        let report = perceive_live(config, &stop, load).map_err(JobError::from);
        return emit(report, args.output.json, "perceive");
    }
    let (Some(bag), Some(out)) = (&args.bag, &args.out) else {
        return Err(Failure::Input(anyhow::anyhow!(
            "perceive needs --bag IN --out OUT, or --live"
        )));
    };
    let opts = PerceiveOptions {
        bag: bag.clone(),
        out: out.clone(),
        replace: args.replace,
        compression: args.compression,
        quiet: args.output.quiet,
    };
    let context = format!("perceive {}", bag.display());
    emit(
        perceive_bag(config, &opts, load).map_err(JobError::from),
        args.output.json,
        &context,
    )
}

/// Prints a job's report (JSON when asked or when the command only has JSON), or turns its
/// error into the failure that picks the exit code.
fn emit<R: Report>(result: Result<R, JobError>, json: bool, context: &str) -> Result<(), Failure> {
    let report = result.map_err(|e| job_failure(e, context))?;
    if json || report.json_only() {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).context("JSON output")?
        );
    } else {
        print!("{}", report.text());
    }
    Ok(())
}

fn job_failure(e: JobError, context: &str) -> Failure {
    let bad_input = e.is_bad_input();
    let e = anyhow::Error::new(e).context(context.to_string());
    if bad_input {
        Failure::Input(e)
    } else {
        Failure::Runtime(e)
    }
}

fn bag_context(file: &Path) -> String {
    format!("bag {}", file.display())
}

fn load_config(path: &Option<PathBuf>) -> Result<Config, Failure> {
    Config::load(path.as_deref())
        .with_context(|| match path {
            Some(p) => format!("config {}", p.display()),
            None => "default config".to_string(),
        })
        .map_err(Failure::Input)
}
