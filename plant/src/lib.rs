//! The plant component: a pure state machine that advances the hybrid
//! system over one control period and reports the state at each tick.
//!
//! How it works:
//! 1. [`Plant::initial_sample`] reports tick 0 (`x(t0) = alpha(t0) + eps z0`).
//! 2. [`Plant::step`] takes the controller's [`Command`] for tick `k` (or
//!    none: feedforward-only fallback), holds its feedback over
//!    `[t_k, t_{k+1}]`, and integrates with exact impact location
//!    ([`refspread::sim::EventSimulator`]).
//! 3. The input inside the tick is `u(t) = mubar(t, segment) + feedback_k`:
//!    the feedforward is evaluated continuously by the plant's *drive* from
//!    the Bundle's dense table, and switches segment exactly at the plant's
//!    events by the RS rule ((3.15) measurable, (3.18) ante-event
//!    feedforward while the nominal event is incomplete). The feedback is a
//!    zero-order hold. Sampling the feedforward too would make the sampled
//!    system's first-order behaviour jump with the tick on which the event
//!    completes; see the README's design section.
//! 4. The sample carries the events located inside the tick, the hybrid time
//!    `(i, k)`, the input applied, and flags (fallback, a pulling contact).
//!
//! The plant owns only its integrator workspace and state; nothing is
//! allocated per tick.

mod drive;
mod perturbation;
mod plant;
pub mod shell;
pub mod timing;

pub use drive::{Drive, check_limits, feedforward_peak};
pub use perturbation::Perturbation;
pub use plant::{Actuation, Plant, PlantError};

/// The plank-block world the component tests run on (one place names its dimensions).
#[cfg(test)]
pub(crate) mod fixtures {
    use refspread::bundle::LoadedBundle;
    use refspread::scenario::Scenario;
    use refspread::study::PlankBlockSetup;
    use std::sync::OnceLock;

    type World = (PlankBlockSetup, LoadedBundle<8, 3>);

    fn build(rate_hz: f64) -> World {
        let mut sc = Scenario::builtin("thesis").unwrap();
        sc.control.rate_hz = rate_hz;
        let setup = PlankBlockSetup::new(&sc).unwrap();
        let bundle = LoadedBundle::from_bundle(&setup.bundle()).unwrap();
        (setup, bundle)
    }

    /// The `thesis` scenario at 1 kHz and its Bundle, built once.
    pub fn plank_block() -> &'static World {
        static W: OnceLock<World> = OnceLock::new();
        W.get_or_init(|| build(1000.0))
    }

    /// The same at 1000/3 Hz, where the nominal `tau` = 1 s falls inside
    /// a tick (a third of the way through tick 333).
    pub fn plank_block_off_grid() -> &'static World {
        static W: OnceLock<World> = OnceLock::new();
        W.get_or_init(|| build(1000.0 / 3.0))
    }
}
