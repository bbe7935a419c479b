//! refspread functional core.
pub mod scenario;
#[cfg(feature = "plot")]
pub mod plot;
