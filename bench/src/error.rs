//! One-line errors and their exit codes.
//!
//! Exit code 2 means the input was refused (unknown scenario, case or key, a
//! missing file, non-physical values, psi < pi/2 (2.19), a plant that leaves
//! the model's validity domain); exit code 1 means refspread itself failed
//! (an integrator gave up, a file could not be rendered). Every message is
//! one line that names the key, file or quantity at fault and what to do.

use std::fmt;

use refspread::homogenization::HomogenizationError;
use refspread::plot::PlotError;
use refspread::reference::plank_block::ReferenceError;
use refspread::reference::tripod::TripodReferenceError;
use refspread::scenario::ScenarioError;
use refspread::sim::{IntegrationError, SimError};
use refspread::study::SetupError;

/// Exit code of a refused input.
pub const EXIT_BAD_INPUT: i32 = 2;
/// Exit code of an internal failure.
pub const EXIT_INTERNAL: i32 = 1;
/// Exit code after Ctrl-C / SIGTERM (after cleaning up).
pub const EXIT_INTERRUPTED: i32 = 130;

/// What went wrong, and whose fault it is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CliError {
    /// The user's input was refused (exit code 2).
    BadInput(String),
    /// refspread failed (exit code 1).
    Internal(String),
    /// Stopped by SIGINT/SIGTERM after cleaning up (exit code 130).
    Interrupted(String),
}

impl CliError {
    /// A refused input.
    pub fn bad(msg: impl Into<String>) -> Self {
        CliError::BadInput(one_line(&msg.into()))
    }

    /// An internal failure.
    pub fn internal(msg: impl Into<String>) -> Self {
        CliError::Internal(one_line(&msg.into()))
    }

    /// Stopped by a signal.
    pub fn interrupted(msg: impl Into<String>) -> Self {
        CliError::Interrupted(one_line(&msg.into()))
    }

    /// The process exit code.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::BadInput(_) => EXIT_BAD_INPUT,
            CliError::Internal(_) => EXIT_INTERNAL,
            CliError::Interrupted(_) => EXIT_INTERRUPTED,
        }
    }

    /// The message without the `error:` prefix.
    pub fn message(&self) -> &str {
        match self {
            CliError::BadInput(m) | CliError::Internal(m) | CliError::Interrupted(m) => m,
        }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.message())
    }
}

impl std::error::Error for CliError {}

/// Newlines and other control characters would break the one-line rule.
fn one_line(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect()
}

impl From<refspread::transport::TransportError> for CliError {
    fn from(e: refspread::transport::TransportError) -> Self {
        match e.exit_code() {
            refspread::transport::EXIT_REFUSED => CliError::bad(e.to_string()),
            refspread::transport::EXIT_TERMINATED => CliError::interrupted(e.to_string()),
            _ => CliError::internal(e.to_string()),
        }
    }
}

impl From<ScenarioError> for CliError {
    fn from(e: ScenarioError) -> Self {
        CliError::bad(e.to_string())
    }
}

impl From<SetupError> for CliError {
    fn from(e: SetupError) -> Self {
        match e {
            SetupError::Reference(r) => r.into(),
            SetupError::TripodReference(r) => r.into(),
            SetupError::Homogenization(h) => h.into(),
            SetupError::WrongModel(_) => CliError::bad(e.to_string()),
        }
    }
}

impl From<ReferenceError> for CliError {
    fn from(e: ReferenceError) -> Self {
        match e {
            ReferenceError::Superfluous { .. } | ReferenceError::Singular { .. } => {
                CliError::bad(format!("reference design refused: {e}"))
            }
            ReferenceError::Integration(_) => {
                CliError::internal(format!("reference design failed: {e}"))
            }
        }
    }
}

impl From<TripodReferenceError> for CliError {
    fn from(e: TripodReferenceError) -> Self {
        match e {
            TripodReferenceError::Integration(_) => {
                CliError::internal(format!("reference design failed: {e}"))
            }
            _ => CliError::bad(format!("reference design refused: {e}")),
        }
    }
}

impl From<HomogenizationError> for CliError {
    fn from(e: HomogenizationError) -> Self {
        CliError::bad(format!("jump gains do not exist: {e}"))
    }
}

impl From<PlotError> for CliError {
    fn from(e: PlotError) -> Self {
        CliError::internal(e.to_string())
    }
}

impl From<IntegrationError> for CliError {
    fn from(e: IntegrationError) -> Self {
        CliError::internal(format!("integration failed: {e}"))
    }
}

/// A simulation that stopped early: leaving the validity domain is the
/// input's fault (2), an integrator failure is ours (1).
pub fn sim_error(e: &SimError) -> CliError {
    match e {
        SimError::Domain { .. } => CliError::bad(format!(
            "the plant left the validity domain {e} (pass --ignore-domain to treat the plank as unbounded, as the thesis's simulations did)"
        )),
        SimError::Integration(_) => CliError::internal(format!("simulation failed: {e}")),
    }
}

/// A file that could not be written.
pub fn io_error(path: &std::path::Path, e: &std::io::Error) -> CliError {
    CliError::bad(format!(
        "cannot write `{}`: {e} (check that the directory is writable)",
        path.display()
    ))
}
