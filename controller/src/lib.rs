//! The controller component: a pure state machine that answers every
//! [`StateSample`] with a [`Command`].
//!
//! How it works:
//! 1. From the sample's mode and macro counter `i` it rebuilds the
//!    multi-scale hybrid time against the Bundle's nominal events
//!    ([`refspread::control::HybridClock`]); nothing is kept that a restart
//!    could not rebuild, except the held feedback of (3.19).
//! 2. In measurable periods (3.15)-(3.16): `e_R = x - alphabar(t_k, i, 1)`
//!    and feedback `-K(t_k, i, 1) e_R`, with `alphabar` and `K` read from the
//!    Bundle at the tick.
//! 3. In unspecified modes: no feedback (3.18), or the feedback of the last
//!    measurable tick held (the sampled form of (3.19)).
//! 4. The feedforward `mubar` is added by the plant's drive (see the plant
//!    crate), so only the feedback travels.
//!
//! Refused samples (schema, non-finite, out of order, duplicate) are counted
//! and produce no command.
//!
//! [`ClassicController`] is the baseline RS is compared with: time-switched
//! tracking of the non-extended reference; [`AnyController`] runs either
//! (`--controller rs|classic`).

mod classic;
pub mod shell;

pub use classic::ClassicController;

use nalgebra::SVector;
use refspread::bundle::LoadedBundle;
use refspread::control::{ControllerKind, HybridClock, Phase};
use refspread::hybrid::Mode;
use refspread::scenario::UnspecifiedStrategy;
use refspread::wire::{Command, SCHEMA_VERSION, StateSample, WireError};

/// The RS controller.
#[derive(Clone)]
pub struct Controller<'b, const NX: usize, const NU: usize> {
    bundle: &'b LoadedBundle<NX, NU>,
    strategy: UnspecifiedStrategy,
    held: SVector<f64, NU>,
    last_tick: Option<u64>,
    /// Samples refused.
    pub rejected: u64,
}

impl<'b, const NX: usize, const NU: usize> Controller<'b, NX, NU> {
    /// A controller reading `bundle`.
    pub fn new(bundle: &'b LoadedBundle<NX, NU>, strategy: UnspecifiedStrategy) -> Self {
        Self {
            bundle,
            strategy,
            held: SVector::zeros(),
            last_tick: None,
            rejected: 0,
        }
    }

    /// The command for sample `s` (`received_ns`: when it arrived).
    pub fn on_sample(
        &mut self,
        s: &StateSample<NX, NU>,
        received_ns: u64,
    ) -> Result<Command<NX, NU>, WireError> {
        admit(self.bundle, &mut self.last_tick, &mut self.rejected, s)?;
        let x = SVector::<f64, NX>::from_row_slice(&s.x);
        let (phase, key, e_r, feedback) =
            match HybridClock::phase_of(self.bundle.events(), s.macro_index, Mode(s.mode)) {
                Phase::Measurable { key } => {
                    let seg = self
                        .bundle
                        .segment(key)
                        .expect("the Bundle has every segment");
                    let e_r = x - self.bundle.alpha(seg, s.tick);
                    let fb = self
                        .bundle
                        .gain(seg, s.tick)
                        .map_or(SVector::zeros(), |k| -(k * e_r));
                    self.held = fb;
                    (0, key, e_r, fb)
                }
                Phase::Unspecified { current, .. } => {
                    let fb = match self.strategy {
                        UnspecifiedStrategy::Feedforward => SVector::zeros(),
                        UnspecifiedStrategy::HoldFeedback => self.held,
                    };
                    (1, current, SVector::from_element(f64::NAN), fb)
                }
            };
        let mut cmd = Command {
            schema: SCHEMA_VERSION,
            phase,
            tick: s.tick,
            feedback: [0.0; NU],
            e_r: [0.0; NX],
            macro_index: key.macro_index,
            mode: key.mode.0,
            sample_received_ns: received_ns,
            sent_ns: 0,
        };
        cmd.feedback.copy_from_slice(feedback.as_slice());
        cmd.e_r.copy_from_slice(e_r.as_slice());
        Ok(cmd)
    }
}

/// Admit sample `s` to a controller that last answered `last_tick`: a
/// refused sample is counted in `rejected`, an admitted one becomes the last.
fn admit<const NX: usize, const NU: usize>(
    bundle: &LoadedBundle<NX, NU>,
    last_tick: &mut Option<u64>,
    rejected: &mut u64,
    s: &StateSample<NX, NU>,
) -> Result<(), WireError> {
    if let Err(e) = check_order(bundle, *last_tick, s) {
        *rejected += 1;
        return Err(e);
    }
    *last_tick = Some(s.tick);
    Ok(())
}

/// A sample a controller may answer: well-formed, after the last one it
/// answered (`last`), and inside the horizon.
fn check_order<const NX: usize, const NU: usize>(
    bundle: &LoadedBundle<NX, NU>,
    last: Option<u64>,
    s: &StateSample<NX, NU>,
) -> Result<(), WireError> {
    s.check()?;
    match last {
        Some(last) if s.tick == last => Err(WireError::Duplicate(s.tick)),
        Some(last) if s.tick < last => Err(WireError::OutOfOrder {
            got: s.tick,
            expected: last + 1,
        }),
        _ if s.tick > bundle.ticks() as u64 => Err(WireError::OutOfOrder {
            got: s.tick,
            expected: bundle.ticks() as u64,
        }),
        _ => Ok(()),
    }
}

/// The RS controller or the classic one, chosen at start-up.
#[derive(Clone)]
pub enum AnyController<'b, const NX: usize, const NU: usize> {
    /// Reference spreading.
    Rs(Controller<'b, NX, NU>),
    /// The classic time-switched baseline.
    Classic(ClassicController<'b, NX, NU>),
}

impl<'b, const NX: usize, const NU: usize> AnyController<'b, NX, NU> {
    /// The controller of `kind` (`strategy`: RS's (3.18) or (3.19)).
    pub fn new(
        kind: ControllerKind,
        bundle: &'b LoadedBundle<NX, NU>,
        strategy: UnspecifiedStrategy,
    ) -> Self {
        match kind {
            ControllerKind::Rs => AnyController::Rs(Controller::new(bundle, strategy)),
            ControllerKind::Classic => AnyController::Classic(ClassicController::new(bundle)),
        }
    }

    /// The command for sample `s` (`received_ns`: when it arrived).
    pub fn on_sample(
        &mut self,
        s: &StateSample<NX, NU>,
        received_ns: u64,
    ) -> Result<Command<NX, NU>, WireError> {
        match self {
            AnyController::Rs(c) => c.on_sample(s, received_ns),
            AnyController::Classic(c) => c.on_sample(s, received_ns),
        }
    }

    /// The controller of `kind` that has answered the samples this one
    /// has (the same last tick and refusals; RS's held feedback when both
    /// are RS). RS and classic answer alike before the first event and the
    /// first nominal `tau` (the same ante-event segment, error and gain),
    /// and classic keeps nothing else: only there is this the controller
    /// `kind` would have been (the timing study's shared prefix). A classic
    /// controller forks only as itself, RS's held feedback being unknown.
    pub fn fork_as(&self, kind: ControllerKind) -> Option<Self> {
        match (self, kind) {
            (AnyController::Rs(c), ControllerKind::Classic) => {
                Some(AnyController::Classic(ClassicController::following(c)))
            }
            (AnyController::Classic(_), ControllerKind::Rs) => None,
            _ => Some(self.clone()),
        }
    }

    /// Samples refused.
    pub fn rejected(&self) -> u64 {
        match self {
            AnyController::Rs(c) => c.rejected,
            AnyController::Classic(c) => c.rejected,
        }
    }
}
