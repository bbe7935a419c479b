//! The plant's timing model (ARCHITECTURE.md, data flow step 3): when the
//! controller's commands reach the actuator, which ones never do, and what
//! the actuators can give. One code path for the in-process runner, the
//! timing study and the plant process.
//!
//! * [`Schedule`]: command latency — a fixed delay, a seeded distribution
//!   ([`Delay`]: uniform, truncated normal, exponential, a fixed base plus
//!   one of those, an `.hgrm` file ([`Hgrm`])) or a recorded run's
//!   `timing.csv` ([`Recorded`]) — and lost commands.
//! * [`Bus`]: commands come into force at `t_k + d_k`, in arrival order;
//!   stale ones are dropped; nothing new holds the command in force.
//! * The actuator limits `|u_j| <= u_max_j` on the total input are the
//!   drive's ([`crate::Drive`]).
//! * [`TickTiming`]: what each tick experienced, as `timing.csv` records it.
//! * [`ApplyAt`]: a realtime plant applies a command at its measured
//!   arrival (or, as before, at the start of the step).
//!
//! Sensor latency (the controller seeing `x(t_k - s)`) is not modelled.

mod apply_at;
mod bus;
mod dist;
mod hgrm;
mod record;
mod rng;
mod schedule;

pub use apply_at::ApplyAt;
pub use bus::{Bus, Due};
pub use dist::{Delay, parse_duration};
pub use hgrm::Hgrm;
pub use record::{Recorded, Status, TIMING_HEADER, TickTiming, timing_row};
pub use rng::SplitMix64;
pub use schedule::{DelaySource, EpisodeSchedule, Fate, Schedule};
