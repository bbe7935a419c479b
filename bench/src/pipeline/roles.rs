//! `refspread plant|controller|analyzer`: the process shells of the
//! component crates, reachable from the launcher's executable so that `run`
//! needs nothing else built (and so that they can be started by hand, in any
//! order, with a shared `--run-id` and `--bundle`).

use crate::error::CliError;
pub use refspread_analyzer::shell::AnalyzerArgs;
pub use refspread_controller::shell::ControllerArgs;
pub use refspread_plant::shell::PlantArgs;

/// `refspread plant`.
pub fn plant(args: &PlantArgs) -> Result<(), CliError> {
    refspread_plant::shell::main(args)
        .map(|_| ())
        .map_err(Into::into)
}

/// `refspread controller`.
pub fn controller(args: &ControllerArgs) -> Result<(), CliError> {
    refspread_controller::shell::main(args)
        .map(|_| ())
        .map_err(Into::into)
}

/// `refspread analyzer`.
pub fn analyzer(args: &AnalyzerArgs) -> Result<(), CliError> {
    refspread_analyzer::shell::main(args)
        .map(|_| ())
        .map_err(Into::into)
}
