//! The tick loop of one episode: publish sample k, wait for command k,
//! integrate tick k (realtime, with a long enough clock spin: inside the
//! spin window before deadline k+1). What it waits with is in `pacing`,
//! what it publishes in `publish`, how it watches its peers in `peers`.

use super::PlantArgs;
use super::report::Fault;
use super::timing::Timing;
use crate::timing::{ApplyAt, EpisodeSchedule, Fate};
use crate::{Plant, PlantError};
use hdrhistogram::Histogram;
use refspread::bundle::LoadedBundle;
use refspread::model::MechanicalSystem;
use refspread::transport::{
    Endpoint, Handshake, Limits, Pacing, PlantLink, Result, Run, TransportError, stop_requested,
};
use refspread::wire::inject::InjectPlan;
use refspread::wire::{Command, Rejects, StateSample, flags, monotonic_ns, phase};

pub(super) struct Counters {
    pub(super) late: u64,
    pub(super) missed: u64,
    pub(super) refused: u64,
    pub(super) stale: u64,
    pub(super) short: u64,
    pub(super) overruns: u64,
    pub(super) slip_ns: u64,
    pub(super) samples: u64,
    pub(super) completed: u32,
    pub(super) digest: u64,
    pub(super) flow_waits: u64,
    pub(super) rejects: Rejects,
    /// Commands the simulated loss (--loss) dropped.
    pub(super) lost: u64,
    /// Realtime: integrations that ran inside their tick's spin window.
    pub(super) in_spin_window: u64,
}

/// What waiting for command k gave.
pub(super) enum Got<const NX: usize, const NU: usize> {
    /// The command and when it arrived.
    Command(Command<NX, NU>, u64),
    /// Realtime: no command within the period (the controller lives).
    Missed,
    /// The controller process is gone.
    ControllerDead,
}

/// How tick k is integrated, decided when its command came (or did not):
/// on what the actuator bus brings, or on the extended feedforward alone.
/// Each carries the command's arrival time and the flags of the next sample.
#[derive(Clone, Copy)]
enum Step {
    OnBus(u64, u32),
    Fallback(u64, u32),
}

impl Step {
    fn run<
        S: MechanicalSystem<NQ, NC, NU>,
        const NQ: usize,
        const NX: usize,
        const NC: usize,
        const NU: usize,
    >(
        self,
        plant: &mut Plant<'_, S, NQ, NX, NC, NU>,
    ) -> std::result::Result<StateSample<NX, NU>, PlantError> {
        match self {
            Step::OnBus(received, extra) => plant.step_on_bus(received, extra),
            Step::Fallback(received, extra) => plant.step_fallback(received, extra),
        }
    }
}

/// Everything the tick loop needs.
pub(super) struct Loop<'a, const NX: usize, const NU: usize> {
    pub(super) args: &'a PlantArgs,
    pub(super) bundle: &'a LoadedBundle<NX, NU>,
    pub(super) run: &'a Run,
    /// This process's end of the transport (peer liveness).
    pub(super) endpoint: &'a Endpoint,
    pub(super) ports: &'a dyn PlantLink<NX, NU>,
    pub(super) hs: Handshake,
    pub(super) limits: Limits,
    pub(super) period_ns: u64,
    pub(super) spin_ns: u64,
    /// The controller's pid while one is connected; `None`: the plant runs
    /// on feedforward (FALLBACK) until a controller rejoins.
    pub(super) controller: Option<u32>,
    /// The analyzer's pid while one is connected.
    pub(super) analyzer: Option<u32>,
    /// Lockstep flow control on the analyzer's progress is on.
    pub(super) flow: bool,
    /// The analyzer's progress: samples it has taken.
    pub(super) analyzed: u64,
    pub(super) c: Counters,
    pub(super) rt: Histogram<u64>,
    pub(super) lateness: Histogram<u64>,
    /// How long each tick's integration took.
    pub(super) integration: Histogram<u64>,
    pub(super) trace: Vec<StateSample<NX, NU>>,
    pub(super) faults: Vec<Fault>,
    /// A controller rejoined: the next command it sends resumes closed-loop control.
    pub(super) resume_pending: bool,
    /// Tick of the last command applied in this episode.
    pub(super) last_applied: Option<u64>,
    pub(super) episode: u32,
    pub(super) inject: InjectPlan,
    /// Look for restarted peers every this many ticks while one is missing.
    pub(super) pump_every: u64,
    /// The run's timing options.
    pub(super) timing: &'a Timing<NU>,
    /// This episode's simulated delays and losses.
    pub(super) fates: EpisodeSchedule<'a>,
    /// Realtime, commands at their arrival: commands that came after their
    /// tick was over, with when they came (delivered at once).
    pub(super) late_commands: Vec<(Command<NX, NU>, u64)>,
}

impl<const NX: usize, const NU: usize> Loop<'_, NX, NU> {
    /// One episode; returns the plant error that ended it early, if any.
    pub(super) fn episode<S: MechanicalSystem<NQ, NC, NU>, const NQ: usize, const NC: usize>(
        &mut self,
        plant: &mut Plant<'_, S, NQ, NX, NC, NU>,
        k_global: &mut u64,
    ) -> Result<Option<PlantError>> {
        let realtime = self.args.pacing == Pacing::Realtime;
        let mut sample = plant.initial_sample();
        let mut base = monotonic_ns() + self.period_ns;
        let mut k = 0u64;
        self.last_applied = None;
        // The integration of the tick before, decided when its command came.
        let mut pending: Option<Step> = None;
        loop {
            if stop_requested() {
                return Err(TransportError::Terminated);
            }
            // A missing peer's restart is looked for every ~10 ms (reading the
            // Hellos costs 0.3-0.7 ms here), and at once when a command comes.
            if (*k_global).is_multiple_of(self.pump_every) {
                self.watch_for_peers(k)?;
            }
            self.bundle.release_pages_at(*k_global);
            if let Some(step) = pending.take() {
                let window = if realtime {
                    self.sleep_to_spin_window(base, k)
                } else {
                    None
                };
                let started = monotonic_ns();
                let next = step.run(plant);
                self.integrated(started, window);
                match next {
                    Ok(s) => sample = s,
                    Err(e) => {
                        // Tell the others the episode (and the run) ended here.
                        let mut end = sample;
                        end.flags |= flags::FINAL | flags::DOMAIN_EXIT;
                        end.sent_ns = monotonic_ns();
                        self.ports.publish(&end)?;
                        self.ports.notify_controller()?;
                        self.ports.notify_analyzer()?;
                        return Ok(Some(e));
                    }
                }
            }
            let deadline = realtime.then(|| self.await_deadline(&mut base, k));
            let last = plant.finished();
            let kg = *k_global;
            self.publish(&mut sample, kg, last)?;
            *k_global += 1;
            if last {
                self.record(&sample, kg, last)?;
                return Ok(None);
            }
            let got = self.await_command(k, sample.sent_ns, deadline);
            // Recorded also when the wait failed: the trace keeps every published sample.
            self.record(&sample, kg, last)?;
            let (got, mut extra) = got?;
            if let Got::Command(c, received) = &got {
                let rt = received.saturating_sub(sample.sent_ns).max(1);
                if realtime {
                    self.rt.record_correct(rt, self.period_ns).ok();
                    if rt > self.period_ns / 5 {
                        self.c.late += 1;
                        extra |= flags::LATE;
                    }
                } else {
                    self.rt.record(rt).ok();
                }
                if self.resume_pending {
                    self.resume_pending = false;
                    let pid = self.controller.unwrap_or(0);
                    self.fault("closed_loop_resumed", pid, k);
                    if let Some(f) = self.faults.last_mut() {
                        f.at_ns = *received;
                        f.command_sent_ns = Some(c.sent_ns);
                    }
                }
            }
            self.deliver_late(plant);
            if matches!(got, Got::Missed) {
                self.command_missed(k);
            }
            pending = Some(match got {
                Got::Command(c, received) if c.phase == phase::REFUSED => {
                    self.c.refused += 1;
                    Step::Fallback(received, extra)
                }
                Got::Command(c, received) => {
                    self.last_applied = Some(c.tick);
                    self.deliver(plant, &c, received);
                    self.forecast(plant);
                    Step::OnBus(received, extra)
                }
                // A rejoined controller has not answered yet (what the plant
                // held is the dead controller's last command), or a silent one
                // (`command_missed`): stay on feedforward.
                Got::Missed if self.resume_pending => {
                    self.c.missed += 1;
                    Step::Fallback(0, flags::MISSED)
                }
                Got::Missed => {
                    self.c.missed += 1;
                    Step::OnBus(0, flags::MISSED)
                }
                // No controller: the extended feedforward mubar alone.
                Got::ControllerDead => Step::Fallback(0, extra),
            });
            k += 1;
        }
    }

    /// Put command `c` (received at `received_ns`) on the plant's bus: its
    /// simulated fate (--inject, --loss), plus in realtime its measured
    /// arrival after its sample was published (--apply-at arrival).
    fn deliver<S: MechanicalSystem<NQ, NC, NU>, const NQ: usize, const NC: usize>(
        &mut self,
        plant: &mut Plant<'_, S, NQ, NX, NC, NU>,
        c: &Command<NX, NU>,
        received_ns: u64,
    ) {
        let injected = match self.fates.fate(c.tick) {
            Fate::Lost => {
                self.c.lost += 1;
                return;
            }
            Fate::Delivered(d) => d,
        };
        let sent = self
            .trace
            .get(c.tick as usize)
            .filter(|s| s.tick == c.tick)
            .map_or(received_ns, |s| s.sent_ns);
        let delay = self.timing.apply_at.delay(sent, received_ns, injected);
        if let Err(e) = plant.deliver(c, delay) {
            self.c.rejects.count(&e);
        }
    }

    /// In lockstep, tell the plant when the next command will come due: its
    /// delay is the simulated one alone, drawn now ([`Plant::forecast`]),
    /// as the in-process runner does. A realtime plant cannot know it.
    fn forecast<S: MechanicalSystem<NQ, NC, NU>, const NQ: usize, const NC: usize>(
        &mut self,
        plant: &mut Plant<'_, S, NQ, NX, NC, NU>,
    ) {
        if self.args.pacing == Pacing::Lockstep {
            let next = plant.tick() + 1;
            plant.forecast(next, self.fates.peek(next).delay());
        }
    }

    /// Deliver the commands that came after their tick (realtime, at their arrival).
    fn deliver_late<S: MechanicalSystem<NQ, NC, NU>, const NQ: usize, const NC: usize>(
        &mut self,
        plant: &mut Plant<'_, S, NQ, NX, NC, NU>,
    ) {
        let late = std::mem::take(&mut self.late_commands);
        for (c, received) in &late {
            self.deliver(plant, c, *received);
        }
        self.late_commands = late;
        self.late_commands.clear();
    }

    /// Realtime at the arrival: a command for a tick that is over still acts, late.
    pub(super) fn keeps_late_commands(&self) -> bool {
        self.args.pacing == Pacing::Realtime && self.timing.apply_at == ApplyAt::Arrival
    }
}
