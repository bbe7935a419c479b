//! `refspread-controller`: the controller process (the same as `refspread controller`).

/// Counts heap allocations per thread (the shells report them per tick).
#[global_allocator]
static ALLOCATOR: refspread::transport::CountingAllocator = refspread::transport::CountingAllocator;
use clap::Parser;

/// The controller process of a refspread pipeline run.
#[derive(Parser)]
#[command(name = "refspread-controller", version)]
struct Cli {
    #[command(flatten)]
    args: refspread_controller::shell::ControllerArgs,
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = refspread_controller::shell::main(&cli.args) {
        refspread::say!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
