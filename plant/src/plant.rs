//! The plant state machine.

use crate::Drive;
use nalgebra::SVector;
use refspread::bundle::LoadedBundle;
use refspread::hybrid::HybridModel;
use refspread::model::{MechanicalSystem, PlankBlock};
use refspread::sim::{EventSimulator, HybridState, SimError, SimOptions};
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
    /// Ticks that held the previous command's feedback ([`Plant::step_holding`]).
    pub held: u64,
    /// Feedback and tick of the last accepted command.
    last_command: Option<(SVector<f64, NU>, u64)>,
}

/// The thesis's plank-block plant.
pub type PlankBlockPlant<'b> = Plant<'b, PlankBlock, 4, 8, 2, 3>;

impl<'b, S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
    Plant<'b, S, NQ, NX, NC, NU>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    /// A plant at `t0` in state `x0`.
    pub fn new(
        model: HybridModel<S, NQ, NX, NC, NU>,
        options: SimOptions,
        bundle: &'b LoadedBundle<NX, NU>,
        x0: SVector<f64, NX>,
    ) -> Self {
        let drive = Drive::new(bundle);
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
            last_command: None,
        }
    }

    /// The current tick.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// True when the last tick of the horizon has been reported.
    pub fn finished(&self) -> bool {
        self.tick >= self.bundle.ticks() as u64
    }

    /// The hybrid state.
    pub fn state(&self) -> &HybridState<NX> {
        &self.state
    }

    /// The integrator's contact-force log (minimum per mode over the run).
    pub fn contact_forces(&self) -> &refspread::sim::ContactForceLog {
        &self.sim.forces
    }

    fn sample(
        &self,
        flags: u32,
        u_applied: SVector<f64, NU>,
        command_tick: u64,
        command_received_ns: u64,
    ) -> StateSample<NX, NU> {
        let d = &self.drive;
        let mut x = [0.0; NX];
        x.copy_from_slice(self.state.x.as_slice());
        let mut u = [0.0; NU];
        u.copy_from_slice(u_applied.as_slice());
        let mut fb = [0.0; NU];
        fb.copy_from_slice(d.feedback.as_slice());
        let last = if self.finished() { flags::FINAL } else { 0 };
        StateSample {
            schema: SCHEMA_VERSION,
            flags: flags | last,
            tick: self.tick,
            t: self.state.t,
            x,
            mode: self.state.mode.0,
            macro_index: d.clock.i,
            micro_index: d.clock.k(),
            n_events: d.n_events.min(MAX_EVENTS_PER_TICK) as u32,
            events: d.events,
            u_applied: u,
            feedback_applied: fb,
            command_tick,
            min_contact_force: self.sim.forces.recent_min,
            sent_ns: 0,
            command_received_ns,
            episode: 0,
            reserved: 0,
        }
    }

    /// The sample of tick 0.
    pub fn initial_sample(&self) -> StateSample<NX, NU> {
        self.sample(0, self.drive.feedforward(self.state.t), u64::MAX, 0)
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

    /// Advance over `[t_k, t_{k+1}]` holding `cmd`'s feedback (none: the
    /// extended feedforward alone, flagged [`flags::FALLBACK`]). A refused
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
        let (feedback, command_tick, fl) = match cmd.map(|c| (c, self.accept(c))) {
            Some((c, Ok(fb))) => {
                self.last_command = Some((fb, c.tick));
                (fb, c.tick, 0)
            }
            Some((_, Err(_))) => {
                self.rejected += 1;
                (SVector::zeros(), u64::MAX, flags::FALLBACK)
            }
            None => (SVector::zeros(), u64::MAX, flags::FALLBACK),
        };
        self.advance(
            feedback,
            command_tick,
            fl | extra_flags,
            command_received_ns,
        )
    }

    /// Advance over `[t_k, t_{k+1}]` holding the feedback of the last
    /// accepted command (realtime pacing when tick k's command missed its
    /// deadline: a zero-order hold, as an actuator would). Before any
    /// command was accepted this is the feedforward-only fallback
    /// ([`flags::FALLBACK`]). `extra_flags` (usually [`flags::MISSED`]) are
    /// added to the new sample; the sample's `command_tick` names the held
    /// command.
    pub fn step_holding(
        &mut self,
        command_received_ns: u64,
        extra_flags: u32,
    ) -> Result<StateSample<NX, NU>, PlantError> {
        if self.finished() {
            return Err(PlantError::Finished(self.tick));
        }
        let (feedback, command_tick, fl) = match self.last_command {
            Some((fb, tick)) => {
                self.held += 1;
                (fb, tick, 0)
            }
            None => (SVector::zeros(), u64::MAX, flags::FALLBACK),
        };
        self.advance(
            feedback,
            command_tick,
            fl | extra_flags,
            command_received_ns,
        )
    }

    fn advance(
        &mut self,
        feedback: SVector<f64, NU>,
        command_tick: u64,
        mut fl: u32,
        command_received_ns: u64,
    ) -> Result<StateSample<NX, NU>, PlantError> {
        if fl & flags::FALLBACK != 0 {
            self.fallbacks += 1;
        }
        self.drive.begin_tick(feedback);
        self.sim.forces.clear_recent();
        let u_applied = self.drive.feedforward(self.state.t) + feedback;
        let t_end = self.bundle.tick_time(self.tick + 1);
        let result = self
            .sim
            .advance(&mut self.state, t_end, &mut self.drive, &mut ());
        self.tick += 1;
        if self.drive.n_events > MAX_EVENTS_PER_TICK {
            self.overflowed_events += 1;
        }
        if self.sim.forces.pulled {
            fl |= flags::PULLED;
        }
        result?;
        Ok(self.sample(fl, u_applied, command_tick, command_received_ns))
    }
}
