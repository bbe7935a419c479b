//! What a ring node needs from its transport, so that one plant, controller
//! and analyzer loop ([`super::ring`]) measures every system of `refspread
//! latency` with the same pacing, counting and flow control: the pipeline's
//! iceoryx2 port sets (the `raw_ring` row, implemented here) and the peers
//! (Unix and UDP sockets, zenoh: [`super::peers`]). The traits are named
//! `Ring*` to keep them apart from the pipeline's port traits
//! (`refspread::transport::{PlantLink, ControllerLink, AnalyzerLink}`), which
//! the raw ring's port sets implement too.
//!
//! The topology is the pipeline's: sample k goes plant -> controller, command
//! k controller -> plant, and the analyzer is fed both streams in batches
//! (every [`Limits::wake_every`] ticks) and answers each batch with its
//! progress, the samples it has taken (the plant's lockstep flow control), as
//! the pipeline's analyzer does.

use crate::error::CliError;
use refspread::transport::{AnalyzerPorts, ControllerPorts, Limits, PlantPorts, Wake};
use refspread::wire::{Command, StateSample};
use std::time::Duration;

/// Result of the links.
pub type Result<T> = std::result::Result<T, CliError>;

/// What every node's link has.
pub trait NodeLink {
    /// The peers (or ports) this node still lacks before it may send (empty: connected).
    fn missing(&mut self) -> Result<Vec<String>>;
    /// Bytes of the samples or commands this node has taken off the wire, or
    /// `None` where messages are typed shared memory (each is exactly its
    /// type's size).
    fn received_bytes(&self) -> Option<u64> {
        None
    }
}

/// The plant's side of the ring.
pub trait RingPlant<const NX: usize, const NU: usize>: NodeLink {
    /// Send sample `s` to the controller.
    fn send_sample(&mut self, s: &StateSample<NX, NU>) -> Result<()>;
    /// Give the analyzer sample `s` (sent before, once its command came, as
    /// the pipeline's plant does: off the round trip); with `wake`, hand it
    /// everything since the last time (its batch wake-up).
    fn to_analyzer(&mut self, s: &StateSample<NX, NU>, wake: bool) -> Result<()>;
    /// The next command: one already queued, or the first within `timeout`
    /// (`deadline`: honour the timeout to the microsecond, for realtime's
    /// bound; lockstep has none). `None`: nothing came.
    fn next_command(
        &mut self,
        timeout: Duration,
        deadline: bool,
    ) -> Result<Option<Command<NX, NU>>>;
    /// The analyzer's progress: the largest it sent so far (samples taken).
    fn analyzer_progress(&mut self) -> Result<Option<u64>>;
    /// Hand the analyzer what it has not been given yet (before waiting for it).
    fn flush_analyzer(&mut self) -> Result<()>;
    /// Wait at most `timeout` for the analyzer's next progress message.
    fn wait_analyzer(&mut self, timeout: Duration) -> Result<()>;
    /// How far the plant may run ahead of the analyzer in lockstep [samples]
    /// before it waits (what the analyzer's buffer holds without a loss).
    fn flow_high_water(&self, limits: &Limits) -> u64 {
        limits.flow_high_water()
    }
}

/// The controller's side of the ring.
pub trait RingController<const NX: usize, const NU: usize>: NodeLink {
    /// The next sample, waiting at most `timeout`. `None`: nothing came.
    fn next_sample(&mut self, timeout: Duration) -> Result<Option<StateSample<NX, NU>>>;
    /// Send command `c` to the plant (and, in batches, to the analyzer).
    fn send_command(&mut self, c: &Command<NX, NU>) -> Result<()>;
    /// The run ended: hand the analyzer the commands not yet given.
    fn finish(&mut self) -> Result<()>;
}

/// One message the analyzer takes.
#[derive(Debug, Clone, Copy)]
pub enum Item<const NX: usize, const NU: usize> {
    /// A sample of the plant.
    Sample(StateSample<NX, NU>),
    /// A command of the controller.
    Command(Command<NX, NU>),
}

/// The analyzer's side of the ring.
pub trait RingAnalyzer<const NX: usize, const NU: usize>: NodeLink {
    /// Take what has been handed over, waiting at most `timeout` for a batch
    /// if nothing is there; `f` sees every item in order. Returns the items taken.
    fn next_batch(&mut self, timeout: Duration, f: &mut dyn FnMut(Item<NX, NU>)) -> Result<usize>;
    /// Tell the plant how far the analysis is.
    fn send_progress(&mut self, analyzed: u64) -> Result<()>;
}

impl<const NX: usize, const NU: usize> NodeLink for PlantPorts<NX, NU> {
    fn missing(&mut self) -> Result<Vec<String>> {
        Ok(self
            .connections()
            .missing_for_plant()
            .into_iter()
            .map(str::to_owned)
            .collect())
    }
}

impl<const NX: usize, const NU: usize> RingPlant<NX, NU> for PlantPorts<NX, NU> {
    fn send_sample(&mut self, s: &StateSample<NX, NU>) -> Result<()> {
        self.publish(s)?;
        self.notify_controller()?;
        Ok(())
    }

    fn to_analyzer(&mut self, _: &StateSample<NX, NU>, wake: bool) -> Result<()> {
        // The analyzer's subscriber got the sample with the controller's.
        if wake {
            self.notify_analyzer()?;
        }
        Ok(())
    }

    fn next_command(
        &mut self,
        timeout: Duration,
        _deadline: bool,
    ) -> Result<Option<Command<NX, NU>>> {
        if let Some(c) = self.receive_command()? {
            return Ok(Some(c));
        }
        // The plant's own wait (precise: realtime's deadline needs no other).
        self.wait_command(timeout)?;
        Ok(self.receive_command()?)
    }

    fn analyzer_progress(&mut self) -> Result<Option<u64>> {
        Ok(PlantPorts::analyzer_progress(self)?)
    }

    fn flush_analyzer(&mut self) -> Result<()> {
        self.notify_analyzer()?;
        Ok(())
    }

    fn wait_analyzer(&mut self, timeout: Duration) -> Result<()> {
        PlantPorts::wait_analyzer(self, timeout)?;
        Ok(())
    }
}

impl<const NX: usize, const NU: usize> NodeLink for ControllerPorts<NX, NU> {
    fn missing(&mut self) -> Result<Vec<String>> {
        Ok(vec![])
    }
}

impl<const NX: usize, const NU: usize> RingController<NX, NU> for ControllerPorts<NX, NU> {
    fn next_sample(&mut self, timeout: Duration) -> Result<Option<StateSample<NX, NU>>> {
        if let Some(s) = self.receive_state()? {
            return Ok(Some(s));
        }
        self.wait_state(timeout)?;
        Ok(self.receive_state()?)
    }

    fn send_command(&mut self, c: &Command<NX, NU>) -> Result<()> {
        self.publish(c)?;
        self.notify_plant()?;
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        Ok(())
    }
}

impl<const NX: usize, const NU: usize> NodeLink for AnalyzerPorts<NX, NU> {
    fn missing(&mut self) -> Result<Vec<String>> {
        Ok(vec![])
    }
}

impl<const NX: usize, const NU: usize> RingAnalyzer<NX, NU> for AnalyzerPorts<NX, NU> {
    fn next_batch(&mut self, timeout: Duration, f: &mut dyn FnMut(Item<NX, NU>)) -> Result<usize> {
        let mut drain = |ports: &Self| -> Result<usize> {
            let mut n = 0;
            while let Some(s) = ports.receive_state()? {
                f(Item::Sample(s));
                n += 1;
            }
            while let Some(c) = ports.receive_command()? {
                f(Item::Command(c));
                n += 1;
            }
            Ok(n)
        };
        let n = drain(self)?;
        if n > 0 || self.wait_batch(timeout)? == Wake::Quiet {
            return Ok(n);
        }
        drain(self)
    }

    fn send_progress(&mut self, analyzed: u64) -> Result<()> {
        self.end_batch(analyzed)?;
        Ok(())
    }
}
