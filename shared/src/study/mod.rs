//! In-process studies: the prepared plank-block scenario (model, reference,
//! gains, jump gains) and episodes simulated with continuous control.

mod episode;
mod setup;

pub use episode::{Episode, Sample, run_episode};
pub use setup::{PlankBlockSetup, SetupError, perturbed_state};

#[cfg(test)]
mod tests;
