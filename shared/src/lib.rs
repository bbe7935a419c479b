//! refspread functional core.
pub mod hybrid;
pub mod math;
pub mod model;
#[cfg(feature = "plot")]
pub mod plot;
pub mod reference;
pub mod scenario;
pub mod sim;
