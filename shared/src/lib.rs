//! refspread functional core.
#[cfg(feature = "plot")]
pub mod plot;
pub mod scenario;
