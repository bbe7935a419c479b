//! refspread functional core.
pub mod hybrid;
pub mod math;
pub mod model;
pub mod scenario;
