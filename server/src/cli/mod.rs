//! Subcommands of the `orchard` command line.

mod eval;
mod ground;
mod healthcheck;
mod info;
mod process;
mod keys;
mod serve;
mod synth;
mod train;

use clap::{Parser, Subcommand};
use orchard_server::service::config::{LogFormat, DEFAULT_LOG_FORMAT};

/// Turns a LiDAR map of an orchard into a map robots can work with.
#[derive(Debug, Parser)]
#[command(name = "orchard", version, about)]
pub(crate) struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Log lines as text or as one JSON object per line.
    #[arg(long, global = true, env = "ORCHARD_LOG_FORMAT", value_enum, default_value_t = DEFAULT_LOG_FORMAT)]
    pub(crate) log_format: LogFormat,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Describe a point-cloud file (PCD, LAS/LAZ, PLY): format, points, bounds.
    Info(info::InfoArgs),
    /// Separate ground from everything else (Cloth Simulation Filter).
    Ground(ground::GroundArgs),
    /// Measure a stage's accuracy against ground truth.
    #[command(subcommand)]
    Eval(eval::EvalCommand),
    /// Simulate a LiDAR survey of an orchard and write the map with its ground truth.
    Synth(synth::SynthArgs),
    /// Run the whole pipeline on one map: ground, trees, semantics, rows, navigation graph.
    Process(process::ProcessArgs),
    /// Train the 3D-ODN tree detector on simulator scenes and write its weights.
    Train(train::TrainArgs),
    /// Run the map service: uploads, processing jobs, maps and routes over HTTP.
    Serve(serve::ServeArgs),
    /// Manage the service's API keys.
    #[command(subcommand)]
    Keys(keys::KeysCommand),
    /// Ask a running service on this machine whether it is alive (exit 0) or not (exit 1).
    Healthcheck(healthcheck::HealthcheckArgs),
}

/// Runs the chosen subcommand.
pub(crate) fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Info(args) => info::run(&args),
        Command::Ground(args) => ground::run(&args),
        Command::Eval(cmd) => eval::run(&cmd),
        Command::Synth(args) => synth::run(&args),
        Command::Process(args) => process::run(&args),
        Command::Serve(args) => serve::run(args),
        Command::Keys(cmd) => keys::run(cmd),
        Command::Healthcheck(args) => healthcheck::run(&args),
        Command::Train(args) => train::run(&args),
    }
}
