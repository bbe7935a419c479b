//! In-process studies: episodes simulated with continuous control, on a
//! prepared scenario of any registered system ([`crate::system::Setup`];
//! the plank-block's is re-exported here as it always was).

mod episode;

pub use crate::system::{PlankBlockSetup, SetupError, TripodSetup, perturbed_state};
pub use episode::{Episode, Sample, run_episode};

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tripod_tests;
