//! The three-process pipeline, launcher side: `refspread prepare` writes the
//! Bundle, `refspread run` spawns the plant, controller and analyzer (this
//! executable's `plant|controller|analyzer` subcommands, which are the shells
//! of the component crates), waits for them, reaps them on any failure or
//! Ctrl-C, removes the run's iceoryx2 files and reports latency and science.

pub mod prepare;
mod report;
pub mod roles;
pub mod run;
mod spawn;

use refspread::transport::TransportError;

/// Exit code of a refused input.
pub const EXIT_BAD_INPUT: i32 = 2;
/// Exit code of a failure.
pub const EXIT_FAILED: i32 = 1;
/// Exit code after Ctrl-C / SIGTERM.
pub const EXIT_INTERRUPTED: i32 = 130;

/// Why a pipeline command failed; one line, with its exit code.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PipelineError {
    /// The input was refused (exit code 2).
    BadInput(String),
    /// Something failed (exit code 1).
    Failed(String),
    /// Stopped by SIGINT/SIGTERM after cleaning up (exit code 130).
    Interrupted(String),
}

impl PipelineError {
    /// The process exit code.
    pub fn exit_code(&self) -> i32 {
        match self {
            PipelineError::BadInput(_) => EXIT_BAD_INPUT,
            PipelineError::Failed(_) => EXIT_FAILED,
            PipelineError::Interrupted(_) => EXIT_INTERRUPTED,
        }
    }
}

impl std::fmt::Display for PipelineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PipelineError::BadInput(m)
            | PipelineError::Failed(m)
            | PipelineError::Interrupted(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for PipelineError {}

impl From<TransportError> for PipelineError {
    fn from(e: TransportError) -> Self {
        match e.exit_code() {
            refspread::transport::EXIT_REFUSED => PipelineError::BadInput(e.to_string()),
            refspread::transport::EXIT_TERMINATED => PipelineError::Interrupted(e.to_string()),
            _ => PipelineError::Failed(e.to_string()),
        }
    }
}
