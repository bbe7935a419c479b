//! The RS control law for simultaneous guard activation applied
//! continuously, as in the thesis's simulations: (3.15)-(3.16) in measurable
//! periods and (3.18) or (3.19) in the unspecified modes.

use super::{GainSchedule, HybridClock, Phase};
use crate::hybrid::Mode;
use crate::reference::{ExtendedReference, SegmentKey};
use crate::scenario::UnspecifiedStrategy;
use crate::sim::{Event, InputLaw};
use nalgebra::SVector;

/// `u = mubar(t, i, 1) - K(t, i, 1) e_R` with the hybrid time tracked from
/// the plant's events.
pub struct RsLaw<'a, const NX: usize, const NU: usize> {
    reference: &'a ExtendedReference<NX, NU>,
    gains: Option<&'a dyn GainSchedule<NX, NU>>,
    strategy: UnspecifiedStrategy,
    clock: HybridClock,
    frozen: SVector<f64, NU>,
}

impl<'a, const NX: usize, const NU: usize> RsLaw<'a, NX, NU> {
    /// Closed loop with `gains`.
    pub fn new(
        reference: &'a ExtendedReference<NX, NU>,
        gains: &'a dyn GainSchedule<NX, NU>,
        strategy: UnspecifiedStrategy,
    ) -> Self {
        Self {
            reference,
            gains: Some(gains),
            strategy,
            clock: HybridClock::new(&reference.events),
            frozen: SVector::zeros(),
        }
    }

    /// Open loop: the extended feedforward only, (3.18) in unspecified modes.
    pub fn open_loop(reference: &'a ExtendedReference<NX, NU>) -> Self {
        Self {
            reference,
            gains: None,
            strategy: UnspecifiedStrategy::Feedforward,
            clock: HybridClock::new(&reference.events),
            frozen: SVector::zeros(),
        }
    }

    /// The hybrid time tracker.
    pub fn clock(&self) -> &HybridClock {
        &self.clock
    }

    /// The feedback `-K(t, key) e_R` for segment `key` (zero without gains or
    /// in segments without feedback).
    pub fn feedback(&self, key: SegmentKey, t: f64, x: &SVector<f64, NX>) -> SVector<f64, NU> {
        let alpha = self.reference.state(key, t);
        match self.gains.and_then(|g| g.gain(key, &alpha)) {
            Some(k) => -(k * (x - alpha)),
            None => SVector::zeros(),
        }
    }

    /// The feedback frozen at the first event of the current nominal event (3.19).
    pub fn frozen_feedback(&self) -> SVector<f64, NU> {
        self.frozen
    }
}

impl<const NX: usize, const NU: usize> InputLaw<NX, NU> for RsLaw<'_, NX, NU> {
    fn input(&self, t: f64, x: &SVector<f64, NX>, _mode: Mode) -> SVector<f64, NU> {
        match self.clock.phase() {
            Phase::Measurable { key } => self.reference.input(key, t) + self.feedback(key, t, x),
            Phase::Unspecified { ante, .. } => {
                let ff = self.reference.input(ante, t);
                match self.strategy {
                    UnspecifiedStrategy::Feedforward => ff,
                    UnspecifiedStrategy::HoldFeedback => ff + self.frozen,
                }
            }
        }
    }

    fn on_event(&mut self, event: &Event<NX>) {
        if let Phase::Measurable { key } = self.clock.phase() {
            // The event initiates a nominal event: freeze the feedback at t_i (3.19).
            self.frozen = self.feedback(key, event.t, &event.pre);
        }
        self.clock.observe(event.after);
    }
}
