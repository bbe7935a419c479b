//! refspread functional core.
pub mod bundle;
pub mod control;
pub mod homogenization;
pub mod hybrid;
pub mod math;
pub mod model;
#[cfg(feature = "plot")]
pub mod plot;
pub mod reference;
pub mod say;
pub mod scenario;
pub mod sim;
pub mod study;
pub mod system;
pub mod thesis;
pub mod transport;
pub mod wire;
