//! `refspread-analyzer`: the analyzer process (the same as `refspread analyzer`).

/// Counts heap allocations per thread (the shells report them per tick).
#[global_allocator]
static ALLOCATOR: refspread::transport::CountingAllocator = refspread::transport::CountingAllocator;
use clap::Parser;

/// The analyzer process of a refspread pipeline run.
#[derive(Parser)]
#[command(name = "refspread-analyzer", version)]
struct Cli {
    #[command(flatten)]
    args: refspread_analyzer::shell::AnalyzerArgs,
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = refspread_analyzer::shell::main(&cli.args) {
        refspread::say!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
