//! The `refspread` launcher: in-process studies of the thesis "Tracking
//! control for mechanical systems experiencing simultaneous impacts".
//!
//! Each subcommand lives in its own module; this file holds the command line
//! ([`Cli`]), the dispatch and the exit codes (0 success, 1 internal
//! failure, 2 refused input; see [`error`]).

pub mod certify;
pub mod common;
pub mod compare_timestep;
pub mod design_gains;
pub mod error;
pub mod gains_file;
pub mod inprocess;
pub mod jump_gains;
pub mod latency;
pub mod output;
pub mod pipeline;
pub mod reference;
pub mod replay;
pub mod reproduce;
pub mod simulate;
pub mod soak;
pub mod sweep;
pub mod timing;

use clap::{Parser, Subcommand};

use crate::error::{CliError, EXIT_INTERNAL};

/// Reference spreading for the plank-block with simultaneous impacts.
#[derive(Debug, Parser)]
#[command(
    name = "refspread",
    version,
    about = "Reference spreading control and positive homogenization for the plank-block with simultaneous impacts",
    long_about = "refspread implements the thesis \"Tracking control for mechanical systems \
experiencing simultaneous impacts\" for its benchmark: a rigid block (Table 5.1) landing flat \
on a hinged, spring-damped plank (Table 5.2) so that both lower corners hit at the same \
nominal time tau (Table 5.3). A small perturbation eps * direction of the initial state \
makes one corner hit first (mode 01: left corner C_L, guard 1; mode 10: right corner C_R, \
guard 2) and the other shortly after (mode 11). The commands design the reference, simulate \
the hybrid plant open or closed loop with the reference spreading (RS) law, compute the jump \
gains of the positive homogenization and check its first-order prediction eps z against the \
plant.\n\n\
Scenarios are TOML files (SCENARIO.md); the built-in `thesis` is Tables 5.1-5.3 with the \
gains of Section 5.4. State order (5.19): (x_l, y_l, theta_l, phi, xdot_l, ydot_l, \
thetadot_l, phidot); input (5.6): (F_1, F_2, tau_rot).\n\n\
Exit codes: 0 success; 2 refused input (unknown scenario/case/key, missing file, \
non-physical value, psi < pi/2 (2.19), plant left the validity domain); 1 internal failure.",
    after_help = "Examples:\n  \
refspread reference\n  \
refspread simulate --case case3 --eps 1 --loop closed\n  \
refspread jump-gains --compare-thesis\n  \
refspread sweep --case case1 --eps-range 1e-4:1:25 --out out/sweep\n  \
refspread compare-timestep\n  \
refspread reproduce --out out/chapter5\n\n\
Run `refspread help <command>` for the equations and flags of each command."
)]
pub struct Cli {
    /// The study to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands (each documented on its own `*Cmd` struct, which is
/// where `--help` takes its text from).
#[derive(Debug, Subcommand)]
pub enum Command {
    Reference(reference::ReferenceCmd),
    Simulate(simulate::SimulateCmd),
    JumpGains(jump_gains::JumpGainsCmd),
    DesignGains(design_gains::DesignGainsCmd),
    Certify(certify::CertifyCmd),
    Sweep(sweep::SweepCmd),
    CompareTimestep(compare_timestep::CompareTimestepCmd),
    Reproduce(reproduce::ReproduceCmd),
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
    Replay(replay::ReplayArgs),
    Timing(timing::TimingCmd),
    /// Run the pipeline for a long time, episodes back to back from seeded perturbations, next
    /// to a timer-only baseline; report per-minute latency, RSS over time, late/missed/lost ticks.
    Soak(soak::SoakArgs),
    /// The pipeline's latency against the floors of this machine, in one invocation: a raw
    /// iceoryx2 three-process ring, the timer-only loop, the in-process pipeline and the real
    /// three-process pipeline; ratios against the issue-6 targets.
    #[command(long_about = latency::LONG_ABOUT)]
    Latency(latency::LatencyArgs),
    /// One node of `latency`'s raw iceoryx2 ring (started by `refspread latency`).
    #[command(hide = true)]
    LatencyNode(latency::ring::RingNodeArgs),
}

impl Cli {
    /// Run the parsed command.
    pub fn run(&self) -> Result<(), CliError> {
        match &self.command {
            Command::Reference(c) => c.run(),
            Command::Simulate(c) => c.run(),
            Command::JumpGains(c) => c.run(),
            Command::DesignGains(c) => c.run(),
            Command::Certify(c) => c.run(),
            Command::Sweep(c) => c.run(),
            Command::CompareTimestep(c) => c.run(),
            Command::Reproduce(c) => c.run(),
            Command::Prepare(a) => pipeline::prepare::main(a),
            Command::Run(a) => pipeline::run::main(a),
            Command::Plant(a) => pipeline::roles::plant(a),
            Command::Controller(a) => pipeline::roles::controller(a),
            Command::Analyzer(a) => pipeline::roles::analyzer(a),
            Command::Replay(a) => replay::main(a),
            Command::Timing(c) => c.run(),
            Command::Soak(a) => soak::main(a),
            Command::Latency(a) => latency::main(a),
            Command::LatencyNode(a) => latency::ring::main(a),
        }
    }
}

/// Parse the command line, run, print a one-line error on failure and
/// return the exit code. A panic is caught and reported as an internal
/// failure (exit code 1), never as a crash.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return clap_error(&e),
    };
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| (*s).to_owned())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".to_owned());
        let at = info
            .location()
            .map_or(String::new(), |l| format!(" at {}:{}", l.file(), l.line()));
        refspread::say!(
            "error: internal failure: {}{at} (this is a bug in refspread; please report it with the command line)",
            msg.replace('\n', " ")
        );
    }));
    let result = std::panic::catch_unwind(|| cli.run());
    std::panic::set_hook(default_hook);
    match result {
        Ok(Ok(())) => 0,
        Ok(Err(e)) => {
            refspread::say!("error: {e}");
            e.exit_code()
        }
        Err(_) => EXIT_INTERNAL,
    }
}

/// `--help` and `--version` print as clap renders them; a usage error is
/// folded into one line on stderr (exit code 2), keeping clap's tips.
fn clap_error(e: &clap::Error) -> i32 {
    use clap::error::ErrorKind;
    match e.kind() {
        ErrorKind::DisplayHelp
        | ErrorKind::DisplayVersion
        | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let _ = e.print();
        }
        _ => {
            let text = e.render().to_string();
            let parts: Vec<&str> = text
                .lines()
                .map(str::trim)
                .filter(|l| {
                    !l.is_empty()
                        && !l.starts_with("Usage:")
                        && !l.starts_with("For more information")
                })
                .collect();
            let mut line = String::new();
            for p in parts {
                if !line.is_empty() {
                    line.push_str(if line.ends_with(':') { " " } else { "; " });
                }
                line.push_str(p);
            }
            refspread::say!("{line} (see --help)");
        }
    }
    e.exit_code()
}
