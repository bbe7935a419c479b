//! Bundle errors, one line each, naming the file and the fix.

/// Why a Bundle cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    /// Reading or writing the file failed.
    #[error("bundle {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The bytes are not a valid Bundle (truncated, corrupted, or another format).
    #[error(
        "bundle {path}: not a valid refspread Bundle ({reason}); rebuild it with `refspread prepare`"
    )]
    Corrupt {
        /// The file.
        path: String,
        /// What the validator said.
        reason: String,
    },
    /// Built by another schema version.
    #[error(
        "bundle {path}: schema {got}, this build reads schema {expected}; rebuild it with `refspread prepare`"
    )]
    Schema {
        /// The file.
        path: String,
        /// Found.
        got: u32,
        /// Supported.
        expected: u32,
    },
    /// Built for another scenario.
    #[error(
        "bundle {path}: built for scenario hash {got:016x}, but this run uses {expected:016x}; rebuild it with `refspread prepare`"
    )]
    Scenario {
        /// The file.
        path: String,
        /// Found.
        got: u64,
        /// Expected.
        expected: u64,
    },
    /// Dimensions differ from the model's.
    #[error("bundle {path}: dimensions nx={nx} nu={nu} nc={nc} do not match this model")]
    Dimensions {
        /// The file.
        path: String,
        /// Found.
        nx: u32,
        /// Found.
        nu: u32,
        /// Found.
        nc: u32,
    },
    /// Internally inconsistent (lengths or non-finite values).
    #[error("bundle {path}: inconsistent contents: {what}")]
    Inconsistent {
        /// The file.
        path: String,
        /// What.
        what: String,
    },
}
