//! The classic tracking controller, the baseline RS is compared with
//! (`--controller classic`; the thesis does not run it).
//!
//! It tracks the *non-extended* reference `alpha(t)`, `mu(t)`: the
//! ante-event segment before each nominal `tau`, the post-event segment
//! from `tau` on, whatever the plant's mode — the traditional time-based
//! switching. Its error is the Euclidean `e = x - alpha(t_k)` (3.2) and its
//! feedback `-K(t_k) e` with the Bundle's gains of the same segments as RS
//! uses. When the impacts do not come at `tau`, `alpha(t)` jumps while the
//! plant has not (or has, before it), and `e` and `u` peak: Figure F.10.
//! The plant's drive switches the feedforward `mu` at `tau` too
//! ([`refspread::control::ControllerKind::Classic`]).

use nalgebra::SVector;
use refspread::bundle::LoadedBundle;
use refspread::wire::{Command, SCHEMA_VERSION, StateSample, WireError, phase};

/// The classic time-switched tracking controller.
#[derive(Clone)]
pub struct ClassicController<'b, const NX: usize, const NU: usize> {
    bundle: &'b LoadedBundle<NX, NU>,
    last_tick: Option<u64>,
    /// Samples refused.
    pub rejected: u64,
}

impl<'b, const NX: usize, const NU: usize> ClassicController<'b, NX, NU> {
    /// A controller reading `bundle`.
    pub fn new(bundle: &'b LoadedBundle<NX, NU>) -> Self {
        Self {
            bundle,
            last_tick: None,
            rejected: 0,
        }
    }

    /// The classic controller that answered the samples `rs` answered
    /// ([`crate::AnyController::fork_as`]).
    pub fn following(rs: &crate::Controller<'b, NX, NU>) -> Self {
        Self {
            bundle: rs.bundle,
            last_tick: rs.last_tick,
            rejected: rs.rejected,
        }
    }

    /// The command for sample `s` (`received_ns`: when it arrived).
    pub fn on_sample(
        &mut self,
        s: &StateSample<NX, NU>,
        received_ns: u64,
    ) -> Result<Command<NX, NU>, WireError> {
        crate::admit(self.bundle, &mut self.last_tick, &mut self.rejected, s)?;
        let seg = self.bundle.nominal_segment(s.t);
        let x = SVector::<f64, NX>::from_row_slice(&s.x);
        let e = x - self.bundle.alpha(seg, s.tick);
        let feedback = self
            .bundle
            .gain(seg, s.tick)
            .map_or(SVector::zeros(), |k| -(k * e));
        let key = self.bundle.segment_key(seg);
        let mut cmd = Command {
            schema: SCHEMA_VERSION,
            phase: phase::MEASURABLE,
            tick: s.tick,
            feedback: [0.0; NU],
            e_r: [0.0; NX],
            macro_index: key.macro_index,
            mode: key.mode.0,
            sample_received_ns: received_ns,
            sent_ns: 0,
        };
        cmd.feedback.copy_from_slice(feedback.as_slice());
        cmd.e_r.copy_from_slice(e.as_slice());
        Ok(cmd)
    }
}
