//! The tick loop of one episode: publish sample k, wait for command k,
//! integrate tick k. What it waits with is in `pacing`, what it publishes
//! in `publish`, how it watches its peers in `peers`.

use super::PlantArgs;
use super::report::Fault;
use crate::{PlankBlockPlant, PlantError};
use hdrhistogram::Histogram;
use refspread::bundle::LoadedBundle;
use refspread::transport::{
    Handshake, Limits, Pacing, PlantPorts, Result, Run, TransportError, stop_requested,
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
}

/// What waiting for command k gave.
pub(super) enum Got {
    /// The command and when it arrived.
    Command(Command<8, 3>, u64),
    /// Realtime: no command within the period (the controller lives).
    Missed,
    /// The controller process is gone.
    ControllerDead,
}

/// Everything the tick loop needs.
pub(super) struct Loop<'a> {
    pub(super) args: &'a PlantArgs,
    pub(super) bundle: &'a LoadedBundle<8, 3>,
    pub(super) run: &'a Run,
    pub(super) ports: &'a PlantPorts<8, 3>,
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
    pub(super) trace: Vec<StateSample<8, 3>>,
    pub(super) faults: Vec<Fault>,
    /// A controller rejoined: the next command it sends resumes closed-loop control.
    pub(super) resume_pending: bool,
    /// Tick of the last command applied in this episode.
    pub(super) last_applied: Option<u64>,
    pub(super) episode: u32,
    pub(super) inject: InjectPlan,
    /// Look for restarted peers every this many ticks while one is missing.
    pub(super) pump_every: u64,
}

impl Loop<'_> {
    /// One episode; returns the plant error that ended it early, if any.
    pub(super) fn episode(
        &mut self,
        plant: &mut PlankBlockPlant<'_>,
        k_global: &mut u64,
    ) -> Result<Option<PlantError>> {
        let realtime = self.args.pacing == Pacing::Realtime;
        let mut sample = plant.initial_sample();
        let mut base = monotonic_ns() + self.period_ns;
        let mut k = 0u64;
        self.last_applied = None;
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
            if realtime {
                self.await_deadline(&mut base, k);
            }
            let last = plant.finished();
            self.publish(&mut sample, *k_global, last)?;
            *k_global += 1;
            if last {
                return Ok(None);
            }
            let (got, mut extra) = self.await_command(k, sample.sent_ns, realtime)?;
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
            let next = match got {
                Got::Command(c, received) if c.phase == phase::REFUSED => {
                    self.c.refused += 1;
                    plant.step(None, received, extra)
                }
                Got::Command(c, received) => {
                    self.last_applied = Some(c.tick);
                    plant.step(Some(&c), received, extra)
                }
                // A rejoined controller has not answered yet: what the plant
                // held is the dead controller's last command; stay on feedforward.
                Got::Missed if self.resume_pending => {
                    self.c.missed += 1;
                    plant.step(None, 0, flags::MISSED)
                }
                Got::Missed => {
                    self.c.missed += 1;
                    plant.step_on_bus(0, flags::MISSED)
                }
                // No controller: the extended feedforward mubar alone.
                Got::ControllerDead => plant.step(None, 0, extra),
            };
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
            k += 1;
        }
    }
}
