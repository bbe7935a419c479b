//! `refspread-plant`: the plant process (the same as `refspread plant`).

/// Counts heap allocations per thread (the shells report them per tick).
#[global_allocator]
static ALLOCATOR: refspread::transport::CountingAllocator = refspread::transport::CountingAllocator;
use clap::Parser;

/// The plant process of a refspread pipeline run.
#[derive(Parser)]
#[command(name = "refspread-plant", version)]
struct Cli {
    #[command(flatten)]
    args: refspread_plant::shell::PlantArgs,
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = refspread_plant::shell::main(&cli.args) {
        refspread::say!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
