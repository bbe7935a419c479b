//! Publishing sample k: flow control on a lagging analyzer (lockstep), the
//! test-only injection of bad samples, and, once its command came (off the
//! round trip), the trace record and the analyzer's wake-up.

use super::tick::Loop;
use refspread::transport::Result;
use refspread::wire::inject::Inject;
use refspread::wire::{SCHEMA_VERSION, StateSample, monotonic_ns};
use std::time::{Duration, Instant};

impl<const NX: usize, const NU: usize> Loop<'_, NX, NU> {
    /// Lockstep runs longer than the analyzer's buffer: wait until the
    /// analyzer has caught up enough that the next samples fit.
    pub(super) fn pace_on_analyzer(&mut self) -> Result<()> {
        let Some(pid) = self.analyzer else {
            return Ok(());
        };
        if let Some(a) = self.ports.analyzer_progress()? {
            self.analyzed = self.analyzed.max(a);
        }
        let high = self.limits.flow_high_water();
        if self.c.samples.saturating_sub(self.analyzed) < high {
            return Ok(());
        }
        self.c.flow_waits += 1;
        let started = Instant::now();
        self.ports.notify_analyzer()?;
        loop {
            self.ports.wait_analyzer(Duration::from_millis(10))?;
            if let Some(a) = self.ports.analyzer_progress()? {
                self.analyzed = self.analyzed.max(a);
            }
            if self.c.samples.saturating_sub(self.analyzed) <= high / 2 {
                return Ok(());
            }
            if !self.analyzer_alive(pid) {
                let k = self.trace.last().map_or(0, |s| s.tick);
                self.analyzer_died(pid, k);
                return Ok(());
            }
            let waited = started.elapsed();
            if waited.as_secs_f64() > self.args.silence_timeout {
                refspread::say!(
                    "plant: run {}: the analyzer (pid {pid}) does not keep up; carrying on without waiting for it",
                    self.run.id(),
                );
                self.flow = false;
                return Ok(());
            }
        }
    }

    pub(super) fn inject(&self, sample: &StateSample<NX, NU>) -> Result<()> {
        for kind in self.inject.at(self.episode, sample.tick) {
            let mut bad = *sample;
            match kind {
                Inject::NonFinite => bad.x[0] = f64::NAN,
                Inject::Schema => bad.schema = SCHEMA_VERSION + 1,
                Inject::Duplicate => {}
                Inject::OutOfOrder => bad.tick -= 3,
            }
            self.ports.publish(&bad)?;
        }
        Ok(())
    }

    /// Publish sample k and wake the controller: only what stands between
    /// the sample and its command. The rest of the sample's bookkeeping is
    /// [`Self::record`], after the command came (on one CPU with the
    /// controller, whatever the plant does before it blocks is round trip).
    pub(super) fn publish(
        &mut self,
        sample: &mut StateSample<NX, NU>,
        k_global: u64,
        last: bool,
    ) -> Result<()> {
        if self.flow && k_global.is_multiple_of(self.limits.flow_check_every()) {
            self.pace_on_analyzer()?;
        }
        sample.episode = self.episode;
        sample.sent_ns = monotonic_ns();
        let reached = self.ports.publish(sample)?;
        if !self.inject.is_empty() {
            self.inject(sample)?;
        }
        self.c.samples += 1;
        if reached < 2 {
            self.c.short += 1;
        }
        let listeners = self.ports.notify_controller()?;
        if listeners == 0
            && !last
            && let Some(pid) = self.controller
            && self.controller_dead(pid)
        {
            self.controller_died(pid, sample.tick);
        }
        Ok(())
    }

    /// The published sample's bookkeeping that its round trip need not wait
    /// for: the trace record (the run digest is folded from it when the
    /// episode's rows are written, [`super::report::Records::episode`]), and (every
    /// [`refspread::transport::Limits::wake_every`] ticks and at the last) the
    /// analyzer's wake-up. Called once per published sample, in order.
    pub(super) fn record(
        &mut self,
        sample: &StateSample<NX, NU>,
        k_global: u64,
        last: bool,
    ) -> Result<()> {
        if self.trace.len() < self.trace.capacity() {
            self.trace.push(*sample);
        }
        if (k_global.is_multiple_of(self.limits.wake_every) || last)
            && let Some(pid) = self.analyzer
            && self.ports.notify_analyzer()? == 0
            && !self.analyzer_alive(pid)
        {
            self.analyzer_died(pid, sample.tick);
        }
        Ok(())
    }
}
