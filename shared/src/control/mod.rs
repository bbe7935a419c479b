//! Reference spreading control for simultaneous guard activation
//! (Section 3.2.3): gain schedules over reference segments, and the RS law
//! with the multi-scale hybrid time `(t, i, k)`. Generic in the number of
//! guards and the system.

mod gains;
mod hybrid_time;
mod kind;
mod rs_law;

pub use gains::GainSchedule;
pub use hybrid_time::{HybridClock, Phase};
pub use kind::ControllerKind;
pub use rs_law::RsLaw;
