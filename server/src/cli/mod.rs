//! Subcommands of the `orchard` command line.

mod eval;
mod ground;
mod info;
mod process;
mod keys;
mod serve;
mod synth;
mod train;

use clap::{Parser, Subcommand};

/// Turns a LiDAR map of an orchard into a map robots can work with.
#[derive(Debug, Parser)]
#[command(name = "orchard", version, about)]
pub(crate) struct Cli {
    #[command(subcommand)]
    command: Command,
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
        Command::Train(args) => train::run(&args),
    }
}
