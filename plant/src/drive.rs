//! The plant's drive: feedforward from the Bundle plus the held feedback,
//! clipped to the actuator limits.

use nalgebra::SVector;
use refspread::bundle::LoadedBundle;
use refspread::control::{ControllerKind, HybridClock, Phase};
use refspread::hybrid::Mode;
use refspread::sim::{Event, InputLaw};
use refspread::wire::{MAX_EVENTS_PER_TICK, TickEvent};
use std::cell::Cell;

/// What the drive recorded over a tick that the integration passed the end
/// of without stopping ([`Drive::expect_pass`]), and how the next began.
#[derive(Debug, Clone, Copy)]
pub struct ClosedTick<const NU: usize> {
    /// Its events (as [`Drive::events`]).
    pub events: [TickEvent; MAX_EVENTS_PER_TICK],
    /// Their number (as [`Drive::n_events`]).
    pub n_events: usize,
    /// The hybrid time `(i, k)` at its end.
    pub clock: (u32, u32),
    /// The held feedback at its end.
    pub feedback: SVector<f64, NU>,
    /// Whether the limits clipped its input.
    pub saturated: bool,
    /// `u` at the next tick's start (the input the next sample reports applied).
    pub next_start_input: SVector<f64, NU>,
}

/// `u(t) = sat(mubar(t, segment) + feedback)`: the feedforward of the
/// controller's reference segment, the held feedback, and the actuator
/// limits `|u_j| <= u_max_j` on their sum.
///
/// The segment follows the controller ([`ControllerKind`]): RS switches it
/// at the plant's own events ((3.15), the ante-event segment while the
/// nominal event is incomplete (3.18)); the classic controller at the
/// nominal times `tau`, whatever the plant's mode ([`Drive::pass_time`]).
#[derive(Clone)]
pub struct Drive<'a, const NX: usize, const NU: usize> {
    bundle: &'a LoadedBundle<NX, NU>,
    kind: ControllerKind,
    /// The hybrid time, advanced at every event.
    pub clock: HybridClock,
    /// Feedforward segment in force (index into the Bundle).
    segment: usize,
    /// Classic: nominal events whose `tau` has passed.
    nominal_done: usize,
    /// The held feedback.
    pub feedback: SVector<f64, NU>,
    /// `u_max`, if the actuators saturate.
    limit: Option<SVector<f64, NU>>,
    /// The limits clipped the input since [`Drive::begin_tick`].
    saturated: Cell<bool>,
    /// Where the integration will pass the tick's end without stopping
    /// ([`Drive::expect_pass`]); `+inf`: it stops there.
    pass_at: f64,
    /// The limits clipped the input after `pass_at` (the next tick's).
    saturated_after: Cell<bool>,
    /// The tick closed at the last pass ([`InputLaw::on_pass`]).
    closed: Option<ClosedTick<NU>>,
    /// Events of the current tick.
    pub events: [TickEvent; MAX_EVENTS_PER_TICK],
    /// Number of events of the current tick (may exceed the array: extra ones are counted, not stored).
    pub n_events: usize,
    /// An event has happened since the start of the horizon.
    jumped: bool,
}

impl<'a, const NX: usize, const NU: usize> Drive<'a, NX, NU> {
    /// An RS drive without limits at the start of the horizon.
    pub fn new(bundle: &'a LoadedBundle<NX, NU>) -> Self {
        Self::with(bundle, ControllerKind::Rs, None)
    }

    /// A drive for `kind`'s reference, clipped to `limit`.
    pub fn with(
        bundle: &'a LoadedBundle<NX, NU>,
        kind: ControllerKind,
        limit: Option<SVector<f64, NU>>,
    ) -> Self {
        let clock = HybridClock::new(bundle.events());
        let mut d = Self {
            bundle,
            kind,
            clock,
            segment: 0,
            nominal_done: 0,
            feedback: SVector::zeros(),
            limit,
            saturated: Cell::new(false),
            pass_at: f64::INFINITY,
            saturated_after: Cell::new(false),
            closed: None,
            events: [TickEvent::NONE; MAX_EVENTS_PER_TICK],
            n_events: 0,
            jumped: false,
        };
        d.segment = d.feedforward_segment();
        d
    }

    /// True once an event has happened (the plant left its initial mode at
    /// least once).
    pub fn jumped(&self) -> bool {
        self.jumped
    }

    /// Follow `kind`'s reference from now on, keeping everything seen so
    /// far. Both controllers' drives are the same before the first event
    /// and the first nominal `tau` (the ante-event segment, the same
    /// feedforward): only there is this the drive `kind` would have become
    /// ([`crate::Plant::fork_as`]).
    pub(crate) fn retarget(&mut self, kind: ControllerKind) {
        self.kind = kind;
        self.segment = self.feedforward_segment();
    }

    /// The feedforward segment of the current phase: the segment itself when
    /// measurable, the ante-event segment in unspecified modes (3.18); for
    /// the classic controller the nominal segment.
    fn feedforward_segment(&self) -> usize {
        let key = match self.clock.phase() {
            _ if self.kind == ControllerKind::Classic => {
                let t = self
                    .bundle
                    .events()
                    .get(self.nominal_done.wrapping_sub(1))
                    .map_or(f64::NEG_INFINITY, |e| e.tau);
                return self.bundle.nominal_segment(t);
            }
            Phase::Measurable { key } => key,
            Phase::Unspecified { ante, .. } => ante,
        };
        self.bundle
            .segment(key)
            .expect("the Bundle has every segment of the reference")
    }

    /// Start a new tick with `feedback` in force.
    pub fn begin_tick(&mut self, feedback: SVector<f64, NU>) {
        self.feedback = feedback;
        self.n_events = 0;
        self.events = [TickEvent::NONE; MAX_EVENTS_PER_TICK];
        self.saturated.set(false);
    }

    /// The integration will pass the tick's end `t` without stopping: what
    /// happens after `t` belongs to the next tick, which begins there
    /// ([`InputLaw::on_pass`]) with the feedback in force.
    pub fn expect_pass(&mut self, t: f64) {
        self.pass_at = t;
    }

    /// The tick closed at the last pass, if one has not been taken since.
    pub fn take_closed(&mut self) -> Option<ClosedTick<NU>> {
        self.closed.take()
    }

    /// The next time in `(t, t_end)` at which the drive switches segment by
    /// the clock (the classic controller's nominal `tau`); the plant stops
    /// the integrator there.
    pub fn next_switch(&self, t: f64, t_end: f64) -> Option<f64> {
        if self.kind != ControllerKind::Classic {
            return None;
        }
        self.bundle
            .events()
            .get(self.nominal_done)
            .map(|e| e.tau)
            .filter(|&tau| tau > t && tau < t_end)
    }

    /// Whether the drive switches segment by the clock in `[t0, t1]` (the
    /// classic controller's nominal `tau`).
    pub fn switches_in(&self, t0: f64, t1: f64) -> bool {
        self.kind == ControllerKind::Classic
            && self
                .bundle
                .events()
                .get(self.nominal_done)
                .is_some_and(|e| e.tau >= t0 && e.tau <= t1)
    }

    /// Time has reached `t`: the classic controller's feedforward switches
    /// to the post-event segment of every nominal event with `tau <= t`.
    pub fn pass_time(&mut self, t: f64) {
        if self.kind != ControllerKind::Classic {
            return;
        }
        let events = self.bundle.events();
        let before = self.nominal_done;
        while events.get(self.nominal_done).is_some_and(|e| e.tau <= t) {
            self.nominal_done += 1;
        }
        if self.nominal_done != before {
            self.segment = self.feedforward_segment();
        }
    }

    /// The feedforward alone at `t`.
    pub fn feedforward(&self, t: f64) -> SVector<f64, NU> {
        self.bundle.feedforward(self.segment, t)
    }

    /// True when the limits clipped the input since the tick began.
    pub fn saturated(&self) -> bool {
        self.saturated.get()
    }

    /// `u(t)`: feedforward plus feedback, clipped to the limits (a clip
    /// after an expected pass counts for the next tick).
    #[inline]
    pub fn total_input(&self, t: f64) -> SVector<f64, NU> {
        let flag = if t > self.pass_at {
            &self.saturated_after
        } else {
            &self.saturated
        };
        self.clip_flagging(self.feedforward(t) + self.feedback, flag)
    }

    /// `u` clipped to the limits (unchanged, bit for bit, without limits).
    pub fn clip(&self, u: SVector<f64, NU>) -> SVector<f64, NU> {
        self.clip_flagging(u, &self.saturated)
    }

    #[inline]
    fn clip_flagging(&self, u: SVector<f64, NU>, flag: &Cell<bool>) -> SVector<f64, NU> {
        match &self.limit {
            None => u,
            Some(max) => {
                let clipped = u.zip_map(max, |v, m| v.clamp(-m, m));
                if clipped != u {
                    flag.set(true);
                }
                clipped
            }
        }
    }
}

impl<const NX: usize, const NU: usize> InputLaw<NX, NU> for Drive<'_, NX, NU> {
    fn input(&self, t: f64, _x: &SVector<f64, NX>, _mode: Mode) -> SVector<f64, NU> {
        self.total_input(t)
    }

    fn on_event(&mut self, event: &Event<NX>) {
        self.jumped = true;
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

    fn on_pass(&mut self, t: f64) {
        let saturated = self.saturated.replace(self.saturated_after.replace(false));
        let (events, n_events) = (self.events, self.n_events);
        self.events = [TickEvent::NONE; MAX_EVENTS_PER_TICK];
        self.n_events = 0;
        self.pass_at = f64::INFINITY;
        self.closed = Some(ClosedTick {
            events,
            n_events,
            clock: (self.clock.i, self.clock.k()),
            feedback: self.feedback,
            saturated,
            next_start_input: self.total_input(t),
        });
    }
}

/// The peak `|mu_j|` of the non-extended reference's feedforward over the
/// tick grid, and when it occurs: a limit below it makes the reference
/// itself infeasible.
pub fn feedforward_peak<const NX: usize, const NU: usize>(
    bundle: &LoadedBundle<NX, NU>,
) -> [(f64, f64); NU] {
    let mut peak = [(0.0, bundle.tick_time(0)); NU];
    for k in 0..=bundle.ticks() as u64 {
        let t = bundle.tick_time(k);
        let mu = bundle.mu(bundle.nominal_segment(t), k);
        for (p, v) in peak.iter_mut().zip(mu.iter()) {
            if v.abs() > p.0 {
                *p = (v.abs(), t);
            }
        }
    }
    peak
}

/// Check actuator limits `u_max` (one per input): positive, and not below
/// the reference's own feedforward ([`feedforward_peak`]); `flag` names the
/// option in the one-line error.
pub fn check_limits<const NX: usize, const NU: usize>(
    bundle: &LoadedBundle<NX, NU>,
    u_max: &[f64],
    flag: &str,
) -> Result<SVector<f64, NU>, String> {
    if u_max.len() != NU {
        return Err(format!(
            "{flag}: expected {NU} limits U1,...,U{NU}, one per input (got {})",
            u_max.len()
        ));
    }
    for (j, (&m, (peak, t))) in u_max.iter().zip(feedforward_peak(bundle)).enumerate() {
        if m.is_nan() || m <= 0.0 {
            return Err(format!(
                "{flag}: U{} = {m} must be a limit > 0 (inf: unlimited)",
                j + 1
            ));
        }
        if m < peak {
            return Err(format!(
                "{flag}: U{} = {m} is below the reference's own feedforward peak |mu_{}| = {peak:.4} at t = {t:.3} s: the reference itself is not feasible under this limit",
                j + 1,
                j + 1
            ));
        }
    }
    Ok(SVector::from_column_slice(u_max))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_below_the_feedforwards_own_peak_are_refused_naming_the_flag() {
        let (_, bundle) = crate::fixtures::plank_block();
        let peak = feedforward_peak(bundle);
        assert!(peak.iter().all(|p| p.0 > 0.0));
        let just = |f: f64| -> Vec<f64> { peak.iter().map(|p| p.0 * f).collect() };
        assert!(check_limits(bundle, &just(1.0), "--saturation").is_ok());
        let mut low = just(1.01);
        low[1] = peak[1].0 * 0.99;
        let e = check_limits(bundle, &low, "--saturation").unwrap_err();
        assert!(
            e.starts_with("--saturation: U2 = ") && e.contains("not feasible"),
            "{e}"
        );
        for bad in [vec![1.0], vec![0.0, 1e9, 1e9], vec![f64::NAN, 1e9, 1e9]] {
            let e = check_limits(bundle, &bad, "--saturation").unwrap_err();
            assert!(e.starts_with("--saturation: "), "{e}");
        }
        let inf = [f64::INFINITY; 3];
        assert!(check_limits(bundle, &inf, "--saturation").is_ok());
    }

    #[test]
    fn the_input_never_exceeds_the_limits_and_says_when_it_clipped() {
        let (_, bundle) = crate::fixtures::plank_block();
        let limit = SVector::from_column_slice(&[40.0, 40.0, 5.0]);
        let mut d = Drive::with(bundle, ControllerKind::Rs, Some(limit));
        for fb in [
            SVector::zeros(),
            SVector::from_column_slice(&[1e3, -1e3, 1e2]),
        ] {
            d.begin_tick(fb);
            let mut clipped = false;
            for i in 0..=3000 {
                let t = i as f64 * 1e-3;
                let u = d.total_input(t);
                let raw = d.feedforward(t) + fb;
                assert!(
                    u.iter().zip(&limit).all(|(v, m)| v.abs() <= *m),
                    "{u} at {t}"
                );
                clipped |= raw != u;
            }
            assert_eq!(d.saturated(), clipped);
            assert!(clipped, "the test's limits are below the input");
        }
        let free = Drive::new(bundle);
        assert_eq!(
            free.total_input(0.5),
            free.feedforward(0.5),
            "no limits: no clipping"
        );
    }
}
