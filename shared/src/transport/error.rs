//! Errors of the transport and of the process shells built on it: one line
//! each, naming the run, the process and what to do, with an exit code.

/// Exit code of a refused input (bad run id, a Bundle that does not match the
/// plant's, an incompatible build).
pub const EXIT_REFUSED: i32 = 2;
/// Exit code of a failure (iceoryx2 error, a peer that vanished, a timeout).
pub const EXIT_FAILED: i32 = 1;
/// Exit code after SIGINT/SIGTERM (128 + SIGINT), once everything was flushed.
pub const EXIT_TERMINATED: i32 = 130;

/// Why a transport operation or a process shell stopped.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TransportError {
    /// The input was refused: a mismatching peer, a bad run id, a bad Bundle.
    #[error("{0}")]
    Refused(String),
    /// iceoryx2 failed.
    #[error("{what}: {detail}")]
    Iceoryx {
        /// What was attempted, with the service or port name.
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// A peer did not show up, or stopped answering, within the time allowed.
    #[error("{0}")]
    Timeout(String),
    /// A peer process died or left the run.
    #[error("{0}")]
    PeerGone(String),
    /// SIGINT or SIGTERM was received.
    #[error("stopped by SIGINT/SIGTERM")]
    Terminated,
    /// Anything else (files, numbers).
    #[error("{0}")]
    Other(String),
}

impl TransportError {
    /// An iceoryx2 failure while doing `what`.
    pub fn iceoryx(what: impl Into<String>, detail: impl std::fmt::Debug) -> Self {
        TransportError::Iceoryx {
            what: what.into(),
            detail: format!("{detail:?}"),
        }
    }

    /// The process exit code for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            TransportError::Refused(_) => EXIT_REFUSED,
            TransportError::Terminated => EXIT_TERMINATED,
            _ => EXIT_FAILED,
        }
    }
}

/// Shorthand.
pub type Result<T, E = TransportError> = std::result::Result<T, E>;
