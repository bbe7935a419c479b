//! The `refspread` launcher.
pub mod inprocess;
pub mod pipeline;

use clap::{Parser, Subcommand};

/// Reference spreading for the plank-block with simultaneous impacts.
#[derive(Debug, Parser)]
#[command(name = "refspread", version)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Build a scenario's Bundle (reference, feedforward, gains, jump gains, local-model
    /// transitions on the tick grid) that every pipeline process memory-maps.
    Prepare(pipeline::prepare::PrepareArgs),
    /// Run the three-process pipeline: plant, controller and analyzer exchanging state through
    /// iceoryx2 shared memory; prints the latency table and the science summary.
    Run(pipeline::run::RunArgs),
    /// The plant process of a run (started by `run`, or by hand with --run-id and --bundle).
    Plant(pipeline::roles::PlantArgs),
    /// The controller process of a run (started by `run`, or by hand).
    Controller(pipeline::roles::ControllerArgs),
    /// The analyzer process of a run (started by `run`, or by hand).
    Analyzer(pipeline::roles::AnalyzerArgs),
}

/// Parse the command line, run, print a one-line error on failure and
/// return the exit code (0 success, 1 failure, 2 refused input, 130 interrupted).
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return e.exit_code();
        }
    };
    let result = match &cli.command {
        Command::Prepare(a) => pipeline::prepare::main(a),
        Command::Run(a) => pipeline::run::main(a),
        Command::Plant(a) => pipeline::roles::plant(a),
        Command::Controller(a) => pipeline::roles::controller(a),
        Command::Analyzer(a) => pipeline::roles::analyzer(a),
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    }
}
