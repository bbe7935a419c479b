//! Reference spreading control for simultaneous guard activation
//! (Section 3.2.3): feedback gains per reference segment, and the RS law
//! with the multi-scale hybrid time `(t, i, k)`.

mod gains;
mod hybrid_time;
mod rs_law;

pub use gains::{GainSchedule, PlankBlockGains};
pub use hybrid_time::{HybridClock, Phase};
pub use rs_law::RsLaw;
