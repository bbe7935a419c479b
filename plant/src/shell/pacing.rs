//! Pacing: the realtime deadlines, and waiting for command k (lockstep as
//! long as the controller lives, realtime until the deadline).

use super::tick::{Got, Loop};
use refspread::transport::{
    Result, TransportError, Wake, sleep_until_ns, stop_requested, wait_until_ns,
};
use refspread::wire::{Command, WireError, flags, monotonic_ns, phase};
use std::time::{Duration, Instant};

/// The shortest clock spin that the plant integrates in
/// ([`Loop::sleep_to_spin_window`]). A sleep here wakes 25-30 us late (p50),
/// 36-59 us at p99 (`refspread latency --rate 1000 --pacing realtime
/// --spin-us 0`, `timer_only`); a realtime tick's integration takes 4-8 us
/// (p50) and 8-16 us (p99) on the plank-block, 19 / 26 us on the tripod
/// (`plant_integration_us` of `refspread run --pacing realtime --json`):
/// 75 us leaves room for it after most wake-ups.
pub(super) const INTEGRATE_IN_SPIN_MIN_NS: u64 = 75_000;

/// A realtime tick's spin window: from `spin_ns` before its deadline to
/// the deadline [ns, `CLOCK_MONOTONIC`].
#[derive(Clone, Copy)]
pub(super) struct SpinWindow {
    opens: u64,
    deadline: u64,
}

impl<const NX: usize, const NU: usize> Loop<'_, NX, NU> {
    /// The queued command for tick `k`; refuses (and counts) malformed,
    /// duplicate and out-of-order commands and skips episode markers. A
    /// command for a tick that is over (realtime) is kept to act late at its
    /// arrival (`--apply-at arrival`), or dropped as stale (`tick-start`).
    pub(super) fn take_command(&mut self, k: u64) -> Result<Option<Command<NX, NU>>> {
        while let Some(c) = self.ports.receive_command()? {
            if c.phase == phase::EPISODE_END {
                continue;
            }
            if let Err(e) = c.check() {
                self.c.rejects.count(&e);
                continue;
            }
            if c.tick == k {
                return Ok(Some(c));
            }
            match self.last_applied {
                Some(l) if c.tick == l => self.c.rejects.count(&WireError::Duplicate(c.tick)),
                Some(l) if c.tick < l => self.c.rejects.count(&WireError::OutOfOrder {
                    got: c.tick,
                    expected: k,
                }),
                _ if c.tick > k => self.c.rejects.count(&WireError::OutOfOrder {
                    got: c.tick,
                    expected: k,
                }),
                // Realtime at the arrival: it still acts, late (the bus
                // drops it if a newer one came first).
                _ if self.keeps_late_commands() => {
                    self.last_applied = Some(c.tick);
                    self.late_commands.push((c, monotonic_ns()));
                }
                _ => self.c.stale += 1,
            }
        }
        Ok(None)
    }

    /// Wait for command `k`: lockstep as long as the controller lives
    /// (checking it every period, so its death is seen within about one
    /// period, not after a long liveness poll), realtime until `bound_ns`.
    pub(super) fn wait_command(
        &mut self,
        k: u64,
        pid: u32,
        bound_ns: Option<u64>,
    ) -> Result<Got<NX, NU>> {
        let started = Instant::now();
        let poll = Duration::from_nanos(self.period_ns.max(100_000));
        loop {
            if let Some(c) = self.take_command(k)? {
                return Ok(Got::Command(c, monotonic_ns()));
            }
            if stop_requested() {
                return Err(TransportError::Terminated);
            }
            let now = monotonic_ns();
            let timeout = match bound_ns {
                Some(b) if now >= b => {
                    return Ok(if self.controller_dead(pid) {
                        Got::ControllerDead
                    } else {
                        Got::Missed
                    });
                }
                Some(b) => Duration::from_nanos(b - now),
                // A stalled but live controller (e.g. SIGSTOP): check every
                // 10 ms after 100 ms, every 50 ms after 1 s (~0.2 % CPU).
                None if started.elapsed() > Duration::from_secs(1) => {
                    poll.max(Duration::from_millis(50))
                }
                None if started.elapsed() > Duration::from_millis(100) => {
                    poll.max(Duration::from_millis(10))
                }
                None => poll,
            };
            let w = self.ports.wait_command(timeout)?;
            if w == Wake::Quiet && bound_ns.is_none() {
                if self.controller_dead(pid) {
                    return Ok(Got::ControllerDead);
                }
                let silent = started.elapsed();
                if silent.as_secs_f64() > self.args.silence_timeout {
                    return Err(TransportError::Timeout(format!(
                        "plant: run {}: the controller (pid {pid}) is alive but has not answered tick {k} for {:.0} s (--silence-timeout)",
                        self.run.id(),
                        silent.as_secs_f64()
                    )));
                }
            }
        }
    }

    /// No controller known: a command for tick `k` until `bound_ns`, if one comes.
    pub(super) fn wait_any_command(
        &mut self,
        k: u64,
        bound_ns: u64,
    ) -> Result<Option<(Command<NX, NU>, u64)>> {
        loop {
            if let Some(c) = self.take_command(k)? {
                return Ok(Some((c, monotonic_ns())));
            }
            let now = monotonic_ns();
            if now >= bound_ns {
                return Ok(None);
            }
            self.ports
                .wait_command(Duration::from_nanos(bound_ns - now))?;
        }
    }

    /// Realtime: sleep until tick `k`'s spin window opens (`spin_ns` before
    /// its deadline `base + k h`), so that the integration of tick k-1 runs
    /// in time the plant spins on the clock anyway: its CPU is no longer
    /// added to the spin's (BENCHMARKS.md, issue 17 session I).
    /// Only with a spin of at least [`INTEGRATE_IN_SPIN_MIN_NS`] (`None`
    /// otherwise): a shorter one (at 4 kHz and above the spin is capped at a
    /// quarter period) has no room after the sleep's wake-up, and the plant
    /// integrates at once.
    pub(super) fn sleep_to_spin_window(&self, base: u64, k: u64) -> Option<SpinWindow> {
        if self.spin_ns < INTEGRATE_IN_SPIN_MIN_NS {
            return None;
        }
        let deadline = base + k * self.period_ns;
        let opens = deadline.saturating_sub(self.spin_ns);
        if monotonic_ns() < opens {
            sleep_until_ns(opens, stop_requested);
        }
        Some(SpinWindow { opens, deadline })
    }

    /// Book an integration that started at `started_ns`: its duration, and
    /// whether it ran inside tick k's spin window (began after the window
    /// opened, ended by the deadline).
    pub(super) fn integrated(&mut self, started_ns: u64, window: Option<SpinWindow>) {
        let ended = monotonic_ns();
        self.integration
            .record(ended.saturating_sub(started_ns).max(1))
            .ok();
        if let Some(w) = window
            && started_ns >= w.opens
            && ended <= w.deadline
        {
            self.c.in_spin_window += 1;
        }
    }

    /// Realtime: sleep (then spin) until tick `k`'s deadline `base + k h`;
    /// returns it. A plant more than one period behind (a VM stall)
    /// re-anchors `base` (the deadline is then now) and counts an overrun
    /// instead of skipping ticks.
    pub(super) fn await_deadline(&mut self, base: &mut u64, k: u64) -> u64 {
        let deadline = *base + k * self.period_ns;
        let now = monotonic_ns();
        if now > deadline + self.period_ns {
            self.c.overruns += 1;
            self.c.slip_ns += now - deadline;
            *base += now - deadline;
            self.lateness.record(now - deadline).ok();
            now
        } else {
            let woke = wait_until_ns(deadline, self.spin_ns, stop_requested);
            self.lateness
                .record(woke.saturating_sub(deadline).max(1))
                .ok();
            deadline
        }
    }

    /// Wait for command `k` of the sample published at `sent_ns`; returns
    /// what came and the flags it adds to the next sample (`MISSED` when a
    /// realtime deadline passed with the controller dead).
    ///
    /// Realtime (`deadline_ns`, tick k's deadline): the waits end on the
    /// deadline grid, not one period after the send. A send is late by the
    /// wake-up and a missed tick's integration follows the wait, so a bound
    /// of `sent_ns + h` made every missed tick start the next one later
    /// still: with the controller silent the plant drifted ~1 ms per 15-20
    /// ticks and counted an overrun each time (48-53 in 1 s of a SIGSTOPped
    /// controller).
    pub(super) fn await_command(
        &mut self,
        k: u64,
        sent_ns: u64,
        deadline_ns: Option<u64>,
    ) -> Result<(Got<NX, NU>, u32)> {
        let realtime = deadline_ns.is_some();
        let mut extra = 0;
        let got = match self.controller {
            // No controller: wait for a restarted one's answer, else
            // feedforward. Lockstep: one period (what keeps the plant at the
            // control rate, so that a restart can catch up with the run).
            // Realtime: half a period (a restarted controller answers in
            // ~0.2 ms), so the tick is integrated before the next deadline;
            // a full period would publish every tick late by the
            // integration time and the plant would fall behind its rate.
            None => match self.wait_any_command(
                k,
                match deadline_ns {
                    Some(d) => d + self.period_ns / 2,
                    None => sent_ns + self.period_ns,
                },
            )? {
                Some((c, received)) => {
                    self.watch_for_peers(k)?;
                    Got::Command(c, received)
                }
                None => Got::ControllerDead,
            },
            Some(pid) => {
                let bound = deadline_ns.map(|d| d + self.period_ns);
                let g = self.wait_command(k, pid, bound)?;
                if matches!(g, Got::ControllerDead) {
                    self.controller_died(pid, k);
                    if realtime {
                        // This tick's deadline passed without its command.
                        self.c.missed += 1;
                        extra |= flags::MISSED;
                    }
                }
                g
            }
        };
        Ok((got, extra))
    }
}
