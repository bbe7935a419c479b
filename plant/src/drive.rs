//! The plant's drive: feedforward from the Bundle plus the held feedback.

use nalgebra::SVector;
use refspread::bundle::LoadedBundle;
use refspread::control::{HybridClock, Phase};
use refspread::hybrid::Mode;
use refspread::sim::{Event, InputLaw};
use refspread::wire::{MAX_EVENTS_PER_TICK, TickEvent};

/// `u(t) = mubar(t, segment(i, mode)) + feedback`, switching segment at events.
#[derive(Clone)]
pub struct Drive<'a, const NX: usize, const NU: usize> {
    bundle: &'a LoadedBundle<NX, NU>,
    /// The hybrid time, advanced at every event.
    pub clock: HybridClock,
    /// Feedforward segment in force (index into the Bundle).
    segment: usize,
    /// The held feedback.
    pub feedback: SVector<f64, NU>,
    /// Events of the current tick.
    pub events: [TickEvent; MAX_EVENTS_PER_TICK],
    /// Number of events of the current tick (may exceed the array: extra ones are counted, not stored).
    pub n_events: usize,
}

impl<'a, const NX: usize, const NU: usize> Drive<'a, NX, NU> {
    /// A drive at the start of the horizon.
    pub fn new(bundle: &'a LoadedBundle<NX, NU>) -> Self {
        let clock = HybridClock::new(bundle.events());
        let mut d = Self {
            bundle,
            clock,
            segment: 0,
            feedback: SVector::zeros(),
            events: [TickEvent::NONE; MAX_EVENTS_PER_TICK],
            n_events: 0,
        };
        d.segment = d.feedforward_segment();
        d
    }

    /// The feedforward segment of the current phase: the segment itself when
    /// measurable, the ante-event segment in unspecified modes (3.18).
    fn feedforward_segment(&self) -> usize {
        let key = match self.clock.phase() {
            Phase::Measurable { key } => key,
            Phase::Unspecified { ante, .. } => ante,
        };
        self.bundle
            .segment(key)
            .expect("the Bundle has every segment of the reference")
    }

    /// Start a new tick.
    pub fn begin_tick(&mut self, feedback: SVector<f64, NU>) {
        self.feedback = feedback;
        self.n_events = 0;
        self.events = [TickEvent::NONE; MAX_EVENTS_PER_TICK];
    }

    /// The feedforward alone at `t`.
    pub fn feedforward(&self, t: f64) -> SVector<f64, NU> {
        self.bundle.feedforward(self.segment, t)
    }
}

impl<const NX: usize, const NU: usize> InputLaw<NX, NU> for Drive<'_, NX, NU> {
    fn input(&self, t: f64, _x: &SVector<f64, NX>, _mode: Mode) -> SVector<f64, NU> {
        self.feedforward(t) + self.feedback
    }

    fn on_event(&mut self, event: &Event<NX>) {
        self.clock.observe(event.after);
        self.segment = self.feedforward_segment();
        if self.n_events < MAX_EVENTS_PER_TICK {
            self.events[self.n_events] = TickEvent {
                t: event.t,
                guards: event.guards.0,
                mode_after: event.after.0,
            };
        }
        self.n_events += 1;
    }
}
