//! The plant state machine.

use crate::Drive;
use crate::drive::ClosedTick;
use crate::timing::{Bus, Due, Status, TickTiming};
use nalgebra::SVector;
use refspread::bundle::LoadedBundle;
use refspread::control::ControllerKind;
use refspread::hybrid::HybridModel;
use refspread::model::MechanicalSystem;
use refspread::sim::{EventSimulator, HybridState, Observer, Passed, SimError, SimOptions};
use refspread::wire::{
    Command, MAX_EVENTS_PER_TICK, SCHEMA_VERSION, StateSample, WireError, flags,
};

/// Why the plant cannot continue.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// The hybrid system left its validity domain or the integrator failed.
    #[error("plant: {0}")]
    Simulation(#[from] SimError),
    /// The episode is over.
    #[error("plant: the episode ended at tick {0}")]
    Finished(u64),
}

/// What drives the actuators: whose feedforward (the controller's
/// reference) and their limits.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Actuation<const NU: usize> {
    /// RS or classic: which reference segment the drive's feedforward follows.
    pub controller: ControllerKind,
    /// `u_max`: `|u_j| <= u_max_j` on the total input (feedforward plus
    /// feedback); `None`: unlimited.
    pub limit: Option<SVector<f64, NU>>,
}

/// The plant of a system with `NQ` coordinates, `NC` contacts, `NU` inputs.
#[derive(Clone)]
pub struct Plant<'b, S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize> {
    sim: EventSimulator<S, NQ, NX, NC, NU>,
    bundle: &'b LoadedBundle<NX, NU>,
    drive: Drive<'b, NX, NU>,
    state: HybridState<NX>,
    tick: u64,
    /// Commands refused (non-finite, wrong tick, wrong schema): the tick ran on fallback.
    pub rejected: u64,
    /// Ticks run on feedforward only.
    pub fallbacks: u64,
    /// Ticks with more events than a sample can carry.
    pub overflowed_events: u64,
    /// Ticks in which no new command came into force: the one in force was held.
    pub held: u64,
    /// Ticks in which the actuator limits clipped the input.
    pub saturated: u64,
    /// Commands in flight and the one in force.
    bus: Bus<NU>,
    /// What every tick experienced ([`Plant::keep_timing_log`]).
    log: Option<Vec<TickTiming>>,
    /// The next command and when it will come due (`None`: lost), told
    /// before it is computed ([`Plant::forecast`]).
    forecast: Option<(u64, Option<Due>)>,
    /// The current tick began where the last step passed its start: the
    /// input then ([`ClosedTick::next_start_input`]).
    begun: Option<SVector<f64, NU>>,
}

/// How a tick ended where the integration passed its end
/// ([`Plant::forecast`]).
struct TickEnd<const NX: usize, const NU: usize> {
    state: HybridState<NX>,
    drive: ClosedTick<NU>,
    recent_min: f64,
    pulled: bool,
}

impl<'b, S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
    Plant<'b, S, NQ, NX, NC, NU>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    /// A plant at `t0` in state `x0`, driven for RS without limits.
    pub fn new(
        model: HybridModel<S, NQ, NX, NC, NU>,
        options: SimOptions,
        bundle: &'b LoadedBundle<NX, NU>,
        x0: SVector<f64, NX>,
    ) -> Self {
        Self::with(model, options, bundle, x0, Actuation::default())
    }

    /// A plant at `t0` in state `x0` with its actuation.
    pub fn with(
        model: HybridModel<S, NQ, NX, NC, NU>,
        options: SimOptions,
        bundle: &'b LoadedBundle<NX, NU>,
        x0: SVector<f64, NX>,
        actuation: Actuation<NU>,
    ) -> Self {
        let drive = Drive::with(bundle, actuation.controller, actuation.limit);
        let state = HybridState {
            t: bundle.tick_time(0),
            x: x0,
            mode: drive.clock.mode(),
        };
        Self {
            sim: EventSimulator::new(model, options),
            bundle,
            drive,
            state,
            tick: 0,
            rejected: 0,
            fallbacks: 0,
            overflowed_events: 0,
            held: 0,
            saturated: 0,
            bus: Bus::default(),
            log: None,
            forecast: None,
            begun: None,
        }
    }

    /// Record what every tick experienced ([`Plant::timing_log`]).
    pub fn keep_timing_log(mut self) -> Self {
        self.log = Some(vec![TickTiming::EMPTY; self.bundle.ticks() as usize]);
        self
    }

    /// What every tick experienced so far (with [`Plant::keep_timing_log`]).
    pub fn timing_log(&self) -> Option<&[TickTiming]> {
        self.log.as_deref().map(|l| &l[..self.tick as usize])
    }

    /// True once an event has happened, also in an integration ahead of the
    /// tick's end ([`Plant::forecast`]).
    pub fn jumped(&self) -> bool {
        self.drive.jumped()
    }

    /// A copy of this plant whose drive follows `kind`'s reference from now
    /// on: the plant `kind` would have given, as long as neither an event
    /// ([`Plant::jumped`]) nor the first nominal `tau` has come, where RS and
    /// classic drive alike (the timing study runs that prefix once for both).
    pub fn fork_as(&self, kind: ControllerKind) -> Self {
        let mut fork = self.clone();
        fork.drive.retarget(kind);
        fork
    }

    /// The Bundle the plant reads.
    pub fn bundle(&self) -> &'b LoadedBundle<NX, NU> {
        self.bundle
    }

    /// The current tick.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// True when the last tick of the horizon has been reported.
    pub fn finished(&self) -> bool {
        self.tick >= self.bundle.ticks() as u64
    }

    /// The hybrid state: at the last sample's time, or past it up to where
    /// a forecast command comes due ([`Plant::forecast`]).
    pub fn state(&self) -> &HybridState<NX> {
        &self.state
    }

    /// The integrator's contact-force log (minimum per mode over the run).
    pub fn contact_forces(&self) -> &refspread::sim::ContactForceLog {
        &self.sim.forces
    }

    /// The integrator's work so far (steps, rejections, vector-field evaluations).
    pub fn integrator_stats(&self) -> refspread::sim::dopri::Stats {
        self.sim.stats()
    }

    /// Commands dropped because a newer one was in force when they came due.
    pub fn stale(&self) -> u64 {
        self.bus.stale
    }

    /// The sample of the tick that ended where the plant stopped (`end`:
    /// `None`) or where the integration passed its end.
    fn sample(
        &self,
        end: Option<&TickEnd<NX, NU>>,
        flags: u32,
        u_applied: SVector<f64, NU>,
        command_tick: u64,
        command_received_ns: u64,
    ) -> StateSample<NX, NU> {
        let d = &self.drive;
        let (state, events, n_events, clock, feedback, recent_min) = match end {
            Some(e) => (
                &e.state,
                &e.drive.events,
                e.drive.n_events,
                e.drive.clock,
                &e.drive.feedback,
                e.recent_min,
            ),
            None => (
                &self.state,
                &d.events,
                d.n_events,
                (d.clock.i, d.clock.k()),
                &d.feedback,
                self.sim.forces.recent_min,
            ),
        };
        let mut x = [0.0; NX];
        x.copy_from_slice(state.x.as_slice());
        let mut u = [0.0; NU];
        u.copy_from_slice(u_applied.as_slice());
        let mut fb = [0.0; NU];
        fb.copy_from_slice(feedback.as_slice());
        let last = if self.finished() { flags::FINAL } else { 0 };
        StateSample {
            schema: SCHEMA_VERSION,
            flags: flags | last,
            tick: self.tick,
            t: state.t,
            x,
            mode: state.mode.0,
            macro_index: clock.0,
            micro_index: clock.1,
            n_events: n_events.min(MAX_EVENTS_PER_TICK) as u32,
            events: *events,
            u_applied: u,
            feedback_applied: fb,
            command_tick,
            min_contact_force: recent_min,
            sent_ns: 0,
            command_received_ns,
            episode: 0,
            reserved: 0,
        }
    }

    /// The sample of tick 0.
    pub fn initial_sample(&self) -> StateSample<NX, NU> {
        // (The nominal events come after t0: the classic feedforward starts on
        // its first segment too.)
        let d = &self.drive;
        let u = d.clip(d.feedforward(self.state.t));
        self.sample(None, 0, u, u64::MAX, 0)
    }

    /// Validate a command for the current tick.
    pub fn accept(&self, cmd: &Command<NX, NU>) -> Result<SVector<f64, NU>, WireError> {
        cmd.check()?;
        if cmd.tick != self.tick {
            return Err(if cmd.tick < self.tick {
                WireError::Duplicate(cmd.tick)
            } else {
                WireError::OutOfOrder {
                    got: cmd.tick,
                    expected: self.tick,
                }
            });
        }
        Ok(SVector::from_row_slice(&cmd.feedback))
    }

    /// Where command `tick`, arriving `delay` seconds after `t_tick`, comes
    /// into force: `t_tick + delay`, in the step that contains it; a delay
    /// of a whole number of periods (to 1e-9 of a period) lands exactly on
    /// that tick's start; never before the current tick's start (a command
    /// cannot act in the past).
    pub fn due(&self, tick: u64, delay: f64) -> Due {
        let at_start = |k: u64| Due {
            tick: k,
            t: self.bundle.tick_time(k),
        };
        let periods = delay.max(0.0) * self.bundle.rate_hz();
        let whole = periods.floor();
        let frac = periods - whole;
        let due = if frac < 1e-9 {
            at_start(tick + whole as u64)
        } else if frac > 1.0 - 1e-9 {
            at_start(tick + whole as u64 + 1)
        } else {
            let j = tick + whole as u64;
            let t = self.bundle.tick_time(tick) + delay;
            if t <= self.bundle.tick_time(j) {
                at_start(j)
            } else if t >= self.bundle.tick_time(j + 1) {
                at_start(j + 1)
            } else {
                Due { tick: j, t }
            }
        };
        if due.tick < self.tick {
            at_start(self.tick)
        } else {
            due
        }
    }

    /// Put command `cmd` on the actuator bus, arriving `delay` seconds
    /// after its tick's time ([`Plant::due`]). Refused (and not applied):
    /// malformed commands and commands for a tick not yet sampled.
    pub fn deliver(&mut self, cmd: &Command<NX, NU>, delay: f64) -> Result<Due, WireError> {
        let due = self.due(cmd.tick, delay);
        self.deliver_due(cmd, due, delay)
    }

    /// Put `cmd` on the bus to come into force at `due` (a recorded
    /// schedule's replay; `delay` is what the log records).
    pub fn deliver_due(
        &mut self,
        cmd: &Command<NX, NU>,
        due: Due,
        delay: f64,
    ) -> Result<Due, WireError> {
        cmd.check()?;
        if cmd.tick > self.tick {
            return Err(WireError::OutOfOrder {
                got: cmd.tick,
                expected: self.tick,
            });
        }
        self.bus
            .send(cmd.tick, SVector::from_row_slice(&cmd.feedback), due);
        if let Some(r) = self.log.as_mut().and_then(|l| l.get_mut(cmd.tick as usize)) {
            r.delay = delay;
            r.due = Some(due);
            r.status = Status::Pending;
        }
        Ok(due)
    }

    /// Command `tick`, the next to come, will arrive `delay` seconds after
    /// its tick's time (`None`: it will be lost): told before it is computed
    /// (a drawn schedule, in lockstep). Then every switch of the input in
    /// step `tick` is known, and the step before it does not stop at its own
    /// end but integrates on, with the command in force, to the first of
    /// them; the sample is the state at the step's end by the dense output.
    /// The input does not switch there, so one integrator step covers both
    /// sides: a delay inside a step costs no extra integration per tick. A
    /// fallback decided for step `tick` takes effect from where the plant is.
    pub fn forecast(&mut self, tick: u64, delay: Option<f64>) {
        self.forecast_due(tick, delay.map(|d| self.due(tick, d)));
    }

    /// [`Plant::forecast`] with where command `tick` comes due (a recorded
    /// lockstep run's replay).
    pub fn forecast_due(&mut self, tick: u64, due: Option<Due>) {
        self.forecast = Some((tick, due));
    }

    /// Advance over `[t_k, t_{k+1}]` applying `cmd`'s feedback from `t_k`
    /// (none: the extended feedforward alone, flagged [`flags::FALLBACK`]). A refused
    /// command counts in [`Plant::rejected`] and the tick runs on fallback.
    /// `extra_flags` (late/missed) are added to the new sample.
    pub fn step(
        &mut self,
        cmd: Option<&Command<NX, NU>>,
        command_received_ns: u64,
        extra_flags: u32,
    ) -> Result<StateSample<NX, NU>, PlantError> {
        if self.finished() {
            return Err(PlantError::Finished(self.tick));
        }
        match cmd.map(|c| (c, self.accept(c))) {
            Some((c, Ok(_))) => {
                self.deliver(c, 0.0)
                    .expect("accepted: well-formed and for this tick");
                self.step_on_bus(command_received_ns, extra_flags)
            }
            Some((_, Err(_))) => {
                self.rejected += 1;
                self.step_fallback(command_received_ns, extra_flags)
            }
            None => self.step_fallback(command_received_ns, extra_flags),
        }
    }

    /// Advance over `[t_k, t_{k+1}]` with what the actuator bus brings:
    /// the command in force is held, and every command that comes due
    /// inside the step takes over at its time (the integrator stops
    /// there). A tick in which none comes into force counts in
    /// [`Plant::held`]; one with no command in force at all runs on the
    /// feedforward alone ([`flags::FALLBACK`]). `extra_flags` (late/missed)
    /// are added to the new sample.
    pub fn step_on_bus(
        &mut self,
        command_received_ns: u64,
        extra_flags: u32,
    ) -> Result<StateSample<NX, NU>, PlantError> {
        self.step_on_bus_observed(command_received_ns, extra_flags, &mut ())
    }

    /// [`Plant::step_on_bus`], with the integrator's steps and events
    /// reported to `observer` (its dense output: tests and traces).
    pub fn step_on_bus_observed<O: Observer<NX>>(
        &mut self,
        command_received_ns: u64,
        extra_flags: u32,
        observer: &mut O,
    ) -> Result<StateSample<NX, NU>, PlantError> {
        self.advance(false, command_received_ns, extra_flags, observer)
    }

    /// Advance over `[t_k, t_{k+1}]` on the extended feedforward alone
    /// ([`flags::FALLBACK`]: no controller, a refused sample); commands due
    /// inside the step are dropped.
    pub fn step_fallback(
        &mut self,
        command_received_ns: u64,
        extra_flags: u32,
    ) -> Result<StateSample<NX, NU>, PlantError> {
        self.advance(true, command_received_ns, extra_flags, &mut ())
    }

    /// Bring into force what is due in the current tick up to `t`; true
    /// when the command in force changed.
    fn arrive_until(&mut self, t: f64) -> bool {
        let log = &mut self.log;
        self.bus.arrive_until(self.tick, t, |tick, applied| {
            if let Some(r) = log.as_mut().and_then(|l| l.get_mut(tick as usize)) {
                r.status = if applied {
                    Status::Applied
                } else {
                    Status::Stale
                };
            }
        })
    }

    fn advance<O: Observer<NX>>(
        &mut self,
        fallback: bool,
        command_received_ns: u64,
        extra_flags: u32,
        observer: &mut O,
    ) -> Result<StateSample<NX, NU>, PlantError> {
        if self.finished() {
            return Err(PlantError::Finished(self.tick));
        }
        let k = self.tick;
        let t_end = self.bundle.tick_time(k + 1);
        let mut arrived = false;
        if fallback {
            self.bus.drop_due_in(k);
        } else {
            arrived = self.arrive_until(self.bundle.tick_time(k).max(self.state.t));
        }
        let in_force = |bus: &Bus<NU>| {
            if fallback { None } else { bus.in_force() }
        };
        let start = in_force(&self.bus).map_or(SVector::zeros(), |(fb, _)| fb);
        let u_applied = match self.begun.take() {
            // Begun where the last step passed t_k ([`Plant::forecast`]).
            Some(u) => {
                self.drive.feedback = start;
                u
            }
            None => {
                self.drive.begin_tick(start);
                self.sim.forces.clear_recent();
                self.drive.total_input(self.state.t)
            }
        };
        self.drive.pass_time(self.state.t);
        // Stop the integrator wherever the input switches inside the step:
        // a command coming due, or the classic feedforward's nominal tau.
        let mut result = Ok(());
        loop {
            let due = if fallback {
                None
            } else {
                self.bus.next_due_in(k)
            };
            let switch = self.drive.next_switch(self.state.t, t_end);
            let Some(t_b) = [due, switch].into_iter().flatten().reduce(f64::min) else {
                break;
            };
            result = self
                .sim
                .advance(&mut self.state, t_b, &mut self.drive, observer);
            if result.is_err() {
                break;
            }
            if due == Some(t_b) && self.arrive_until(t_b) {
                arrived = true;
                self.drive.feedback = self.bus.in_force().map_or(SVector::zeros(), |(fb, _)| fb);
            }
            self.drive.pass_time(t_b);
        }
        let ahead = self.ahead(k, t_end, fallback);
        let mut passed = None;
        if result.is_ok() {
            if ahead.is_some() {
                self.drive.expect_pass(t_end);
            }
            result = self
                .sim
                .advance_through(
                    &mut self.state,
                    ahead.map(|_| t_end),
                    ahead.unwrap_or(t_end),
                    &mut self.drive,
                    observer,
                )
                .map(|p| passed = p);
        }
        let tick_end = passed.map(|p| self.end_at_pass(p));
        let (saturated, n_events, pulled) = match &tick_end {
            Some(e) => (e.drive.saturated, e.drive.n_events, e.pulled),
            None => (
                self.drive.saturated(),
                self.drive.n_events,
                self.sim.forces.pulled,
            ),
        };
        let end = in_force(&self.bus);
        let mut fl = extra_flags;
        if end.is_none() {
            fl |= flags::FALLBACK;
            self.fallbacks += 1;
        } else if !arrived {
            self.held += 1;
        }
        if saturated {
            fl |= flags::SATURATED;
            self.saturated += 1;
        }
        if let Some(r) = self.log.as_mut().and_then(|l| l.get_mut(k as usize)) {
            r.late = extra_flags & flags::LATE != 0;
            r.missed = extra_flags & flags::MISSED != 0;
            r.fallback = fallback;
            r.saturated = saturated;
        }
        self.tick += 1;
        if n_events > MAX_EVENTS_PER_TICK {
            self.overflowed_events += 1;
        }
        if pulled {
            fl |= flags::PULLED;
        }
        result?;
        Ok(self.sample(
            tick_end.as_ref(),
            fl,
            u_applied,
            end.map_or(u64::MAX, |(_, tick)| tick),
            command_received_ns,
        ))
    }

    /// How far past the end `t_end` of step `k` to integrate: to the first
    /// switch of step `k + 1`, a command on the bus or the forecast one
    /// ([`Plant::forecast`]) coming due, if the drive does not switch on the
    /// way and step `k + 1` is not the last; `None`: stop at `t_end`.
    fn ahead(&mut self, k: u64, t_end: f64, fallback: bool) -> Option<f64> {
        let (tick, due) = self.forecast.take()?;
        if fallback || tick != k + 1 || k + 2 > self.bundle.ticks() as u64 {
            return None;
        }
        let forecast = due.filter(|d| d.tick == k + 1).map(|d| d.t);
        let t = [self.bus.next_due_in(k + 1), forecast]
            .into_iter()
            .flatten()
            .reduce(f64::min)?;
        (t > t_end && !self.drive.switches_in(t_end, t)).then_some(t)
    }

    /// The tick ended where the integration passed its end: the drive's
    /// record closed there, and the next tick has begun.
    fn end_at_pass(&mut self, p: Passed<NX>) -> TickEnd<NX, NU> {
        let drive = self
            .drive
            .take_closed()
            .expect("the drive closes its tick at every pass");
        self.begun = Some(drive.next_start_input);
        TickEnd {
            state: p.state,
            drive,
            recent_min: p.recent_min,
            pulled: p.pulled,
        }
    }
}

#[cfg(test)]
mod tests;
