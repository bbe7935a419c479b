//! The reference trajectory and its extended segments (Section 3.1.2,
//! Appendix D, Table 5.3).
//!
//! An [`ExtendedReference`] holds, for every segment `(i, mode)` of the
//! multi-scale hybrid time (macro counter `i`, mode `sigma_k(i)`), the
//! extended reference state `alphabar` and extended feedforward `mubar` on
//! the whole horizon `[t0, tf]`, plus the nominal events. The thesis design
//! for the plank-block lives in [`plank_block`]; nothing else here is
//! specific to it.

mod extend;
pub mod ground;
mod inverse_dynamics;
pub mod plank_block;
mod quintic;
pub mod tripod;

pub use extend::{
    ExtensionDomain, NumericSegment, TRUNCATION_KEEP, TRUNCATION_MIN, UNSPECIFIED_WINDOW,
    extend_by_integration, failure_time, insert_unspecified_segments, one_impact_reference,
};
pub use inverse_dynamics::{constrained_inverse_dynamics, inverse_dynamics_along};
pub use quintic::{Jet, Quintic};

use crate::hybrid::Mode;
use nalgebra::SVector;

/// Identifies a reference segment: the macro counter `i` (nominal events
/// initiated so far) and the mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SegmentKey {
    /// Macro counter `i` of the multi-scale hybrid time (3.12).
    pub macro_index: u32,
    /// The mode `sigma_k(i)`.
    pub mode: Mode,
}

/// One nominal event: at `tau` the reference goes from `before` to `after`
/// in one (simultaneous) jump.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NominalEvent {
    /// Nominal event time `tau_i`.
    pub tau: f64,
    /// `sigma_0(i)`: the mode before the event.
    pub before: Mode,
    /// `sigma_c(i)`: the mode after the event is completed.
    pub after: Mode,
}

impl NominalEvent {
    /// The guards that take part in the event.
    pub fn guards(&self) -> Mode {
        Mode(self.after.0 & !self.before.0)
    }
}

/// An extended reference segment: state and feedforward at any time of the horizon.
pub trait Segment<const NX: usize, const NU: usize>: Send + Sync {
    /// `alphabar(t)`.
    fn state(&self, t: f64) -> SVector<f64, NX>;
    /// `mubar(t)`.
    fn input(&self, t: f64) -> SVector<f64, NU>;
    /// `d/dt mubar(t)`; by default a fourth-order central difference with step 1e-4 s.
    fn input_rate(&self, t: f64) -> SVector<f64, NU> {
        let d = 1e-4;
        (self.input(t - 2.0 * d) - self.input(t - d) * 8.0 + self.input(t + d) * 8.0
            - self.input(t + 2.0 * d))
            / (12.0 * d)
    }
    /// The segment whose feedforward this one's is, if it is another's (an
    /// unspecified mode's extended segment flows under the ante-event
    /// feedforward, (B.28)): `input` and `input_rate` are then that
    /// segment's, value for value, and the Bundle tabulates them once.
    fn input_source(&self) -> Option<SegmentKey> {
        None
    }
}

impl<const NX: usize, const NU: usize, T: Segment<NX, NU> + ?Sized> Segment<NX, NU>
    for std::sync::Arc<T>
{
    fn state(&self, t: f64) -> SVector<f64, NX> {
        (**self).state(t)
    }
    fn input(&self, t: f64) -> SVector<f64, NU> {
        (**self).input(t)
    }
    fn input_rate(&self, t: f64) -> SVector<f64, NU> {
        (**self).input_rate(t)
    }
    fn input_source(&self) -> Option<SegmentKey> {
        (**self).input_source()
    }
}

/// The reference, its nominal events and every extended segment.
pub struct ExtendedReference<const NX: usize, const NU: usize> {
    /// Start of the horizon.
    pub t0: f64,
    /// End of the horizon.
    pub tf: f64,
    /// Nominal events in time order.
    pub events: Vec<NominalEvent>,
    segments: Vec<(SegmentKey, Box<dyn Segment<NX, NU>>)>,
}

impl<const NX: usize, const NU: usize> std::fmt::Debug for ExtendedReference<NX, NU> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExtendedReference")
            .field("t0", &self.t0)
            .field("tf", &self.tf)
            .field("events", &self.events)
            .field("segments", &self.keys())
            .finish()
    }
}

impl<const NX: usize, const NU: usize> ExtendedReference<NX, NU> {
    /// An empty reference on `[t0, tf]`.
    pub fn new(t0: f64, tf: f64, events: Vec<NominalEvent>) -> Self {
        Self {
            t0,
            tf,
            events,
            segments: Vec::new(),
        }
    }

    /// Add (or replace) a segment.
    pub fn insert(&mut self, key: SegmentKey, segment: Box<dyn Segment<NX, NU>>) {
        self.segments.retain(|(k, _)| *k != key);
        self.segments.push((key, segment));
        self.segments.sort_by_key(|(k, _)| *k);
    }

    /// The keys of all segments.
    pub fn keys(&self) -> Vec<SegmentKey> {
        self.segments.iter().map(|(k, _)| *k).collect()
    }

    /// The segment for `key`, if the reference has one.
    pub fn segment(&self, key: SegmentKey) -> Option<&dyn Segment<NX, NU>> {
        self.segments
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, s)| s.as_ref())
    }

    fn expect(&self, key: SegmentKey) -> &dyn Segment<NX, NU> {
        self.segment(key)
            .unwrap_or_else(|| panic!("the reference has no segment {key:?}"))
    }

    /// `alphabar(t, i, mode)`.
    pub fn state(&self, key: SegmentKey, t: f64) -> SVector<f64, NX> {
        self.expect(key).state(t)
    }

    /// `mubar(t, i, mode)`.
    pub fn input(&self, key: SegmentKey, t: f64) -> SVector<f64, NU> {
        self.expect(key).input(t)
    }

    /// The key of the nominal (unextended) reference at `t`: before the first
    /// event the initial mode, after event `i` its completed mode.
    pub fn nominal_key(&self, t: f64) -> SegmentKey {
        let i = self.events.iter().take_while(|e| t >= e.tau).count();
        let mode = if i == 0 {
            self.events.first().map_or(Mode::FREE, |e| e.before)
        } else {
            self.events[i - 1].after
        };
        SegmentKey {
            macro_index: i as u32,
            mode,
        }
    }

    /// The nominal reference `alpha(t)` (jumps at every `tau_i`; right-continuous).
    pub fn nominal_state(&self, t: f64) -> SVector<f64, NX> {
        self.state(self.nominal_key(t), t)
    }

    /// The nominal input `mu(t)`.
    pub fn nominal_input(&self, t: f64) -> SVector<f64, NU> {
        self.input(self.nominal_key(t), t)
    }

    /// `alpha^{sigma_0}(tau_i)`: the state just before nominal event `i` (1-based).
    pub fn pre_event(&self, i: usize) -> SVector<f64, NX> {
        let e = &self.events[i - 1];
        self.state(
            SegmentKey {
                macro_index: (i - 1) as u32,
                mode: e.before,
            },
            e.tau,
        )
    }

    /// `alpha^{sigma_c}(tau_i)`: the state just after nominal event `i` (1-based).
    pub fn post_event(&self, i: usize) -> SVector<f64, NX> {
        let e = &self.events[i - 1];
        self.state(
            SegmentKey {
                macro_index: i as u32,
                mode: e.after,
            },
            e.tau,
        )
    }
}
