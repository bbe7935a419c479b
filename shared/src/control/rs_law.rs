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
        match self.gains.and_then(|g| g.gain(key, t, &alpha)) {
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

    /// Completed when the hybrid time is measurable: the current nominal
    /// event's completed mode (or before the first event).
    fn event_completed(&self, _mode: Mode) -> Option<bool> {
        Some(self.clock.measurable())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::PlankBlock;
    use crate::reference::plank_block::PlankBlockModel;
    use crate::reference::{NominalEvent, Segment};
    use crate::scenario::Scenario;
    use crate::sim::{EventSimulator, HybridState, Observer, SimOptions};
    use nalgebra::Vector3;

    /// A lift of 100 N (five times the block's weight) from `t = 0.08 s`,
    /// after the tilted block's left corner has landed.
    struct Lift;
    impl Segment<8, 3> for Lift {
        fn state(&self, _t: f64) -> SVector<f64, 8> {
            SVector::zeros()
        }
        fn input(&self, t: f64) -> Vector3<f64> {
            Vector3::new(0.0, if t >= 0.08 { 100.0 } else { 0.0 }, 0.0)
        }
    }

    /// A reference whose one nominal event goes from free flight to `after`,
    /// every segment lifting the block.
    fn reference(after: Mode) -> ExtendedReference<8, 3> {
        let mut r = ExtendedReference::new(
            0.0,
            1.0,
            vec![NominalEvent {
                tau: 0.1,
                before: Mode::FREE,
                after,
            }],
        );
        for (macro_index, mode) in [(0, Mode::FREE), (1, Mode(1)), (1, after)] {
            r.insert(SegmentKey { macro_index, mode }, Box::new(Lift));
        }
        r
    }

    #[derive(Default)]
    struct Modes(Vec<Mode>);
    impl Observer<8> for Modes {
        fn on_event(&mut self, e: &Event<8>) {
            self.0.push(e.after);
        }
    }

    #[test]
    fn a_pulling_contact_leaves_the_model_once_the_current_nominal_event_is_completed() {
        let model = PlankBlockModel::new(PlankBlock::from_scenario(
            &Scenario::builtin("thesis").unwrap(),
        ));
        // Tilted: the left corner C_L (guard 1) lands first, at 0.067 s (the right one
        // would follow at 0.117 s without the lift).
        let x0 = SVector::<f64, 8>::from([1.0, 0.2, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let run = |after: Mode| {
            let r = reference(after);
            let mut sim = EventSimulator::new(model.clone(), SimOptions::default());
            let mut st = HybridState {
                t: 0.0,
                x: x0,
                mode: Mode::FREE,
            };
            let mut modes = Modes::default();
            let result = sim.advance(&mut st, 0.15, &mut RsLaw::open_loop(&r), &mut modes);
            (result, modes.0, sim.forces.pulled)
        };
        // The nominal event 01<-00 is completed once C_L is closed: lifting
        // the block then pulls on a contact the model holds, so the model is left.
        let (result, modes, _) = run(Mode(1));
        assert_eq!(modes, vec![Mode(1)]);
        let err = result
            .expect_err("a completed event with a pulling contact")
            .to_string();
        assert!(err.contains("pulls") && err.contains("t = 0.08"), "{err}");
        // The same lift during the event 11<-00 (mode 01 unspecified) is
        // reported, not refused (Assumption 3.2 holds the corner).
        let (result, modes, pulled) = run(Mode(3));
        assert!(result.is_ok(), "{result:?}");
        assert_eq!(modes, vec![Mode(1)]);
        assert!(pulled);
    }
}
