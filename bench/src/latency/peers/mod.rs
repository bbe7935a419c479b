//! The peers of `refspread latency`: the ring's plant, controller and
//! analyzer loops ([`super::ring`]) over other transports, with the same
//! payload bytes, topology, batching, pacing and flow control as the raw
//! iceoryx2 ring, so that the rows compare transports and nothing else.
//!
//! Every transport is a [`Wire`]: one message to one node, and the next
//! message for this node, with or without a wait. [`WireLink`] speaks the
//! ring's protocol over any wire:
//!
//! | message | from -> to | bytes |
//! |---|---|---|
//! | sample k | plant -> controller | one `StateSample<NX, NU>`, as is |
//! | command k | controller -> plant | one `Command<NX, NU>`, as is |
//! | sample batch | plant -> analyzer, every [`Limits::wake_every`] ticks and at the last | 8-byte header (`S`, count), then the samples |
//! | command batch | controller -> analyzer, every `wake_every` commands and at the end | 8-byte header (`C`, count), then the commands |
//! | progress | analyzer -> plant, after each batch | the samples it has taken, a `u64` (for lockstep flow control) |
//!
//! The plant tells a command from a progress message by its length (a
//! command is longer than 8 bytes for every system).

mod socket;
mod zenoh;

pub use socket::SocketWire;
pub use zenoh::ZenohWire;

use super::link::{Item, NodeLink, Result, RingAnalyzer, RingController, RingPlant};
use crate::error::CliError;
use refspread::transport::{Limits, Plain, Role, bytes_of, from_bytes, run_root};
use refspread::wire::{Command, StateSample};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// What carries the ring's messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Transport {
    /// The pipeline's iceoryx2 port sets (the `raw_ring` row).
    Iceoryx2,
    /// Unix datagram sockets.
    Uds,
    /// UDP over loopback.
    Udp,
    /// zenoh, peer mode, no router, one session per process, over TCP on loopback.
    Zenoh,
    /// The same with the payloads in zenoh's shared memory.
    ZenohShm,
}

impl Transport {
    /// Every transport, in the order `latency` runs them.
    pub const ALL: [Transport; 5] = [
        Transport::Iceoryx2,
        Transport::Uds,
        Transport::Udp,
        Transport::Zenoh,
        Transport::ZenohShm,
    ];

    /// The name on the command line and the row's key in `latency --json`
    /// (`raw_ring` for iceoryx2).
    pub fn as_str(self) -> &'static str {
        match self {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::Uds => "uds",
            Transport::Udp => "udp",
            Transport::Zenoh => "zenoh",
            Transport::ZenohShm => "zenoh_shm",
        }
    }
}

impl std::fmt::Display for Transport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Transport {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Transport::ALL
            .into_iter()
            .find(|t| t.as_str() == s)
            .ok_or_else(|| {
                format!("unknown transport {s:?} (expected iceoryx2, uds, udp, zenoh or zenoh_shm)")
            })
    }
}

/// How long [`Wire::recv`] may wait.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wait {
    /// Not at all.
    No,
    /// Up to this long; the timeout may come late (lockstep has no deadline).
    For(Duration),
    /// Up to this long, to the microsecond (realtime's bound).
    Deadline(Duration),
}

/// What became of a message [`Wire::send`] sent.
#[must_use]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sent {
    /// Handed to the transport.
    Delivered,
    /// The receiver has gone (its socket is closed): the message is lost.
    /// Whether that is an error is the sender's call: a command to a plant
    /// that has ended its run is lost as on a bus, a sample to a controller
    /// that has gone is not.
    Refused,
}

/// One node's end of a transport.
pub trait Wire {
    /// Send one message to the node of `to`.
    fn send(&mut self, to: Role, bytes: &[u8]) -> Result<Sent>;
    /// The next message for this node, copied into `buf`: its length, or
    /// `None` if none came within `wait`.
    fn recv(&mut self, buf: &mut [u8], wait: Wait) -> Result<Option<usize>>;
    /// The nodes this one sends to that it cannot reach yet.
    fn missing(&mut self) -> Result<Vec<String>>;
    /// Bytes a receiver queues before the transport drops messages, or
    /// `None` where a full receiver holds the sender back instead.
    fn lossy_queue_bytes(&self) -> Option<usize>;
}

/// The roles `role` sends to in the ring.
fn destinations(role: Role) -> Vec<Role> {
    match role {
        Role::Plant => vec![Role::Controller, Role::Analyzer],
        Role::Controller => vec![Role::Plant, Role::Analyzer],
        Role::Analyzer => vec![Role::Plant],
    }
}

/// Where the nodes of run `run_id` publish their addresses (inside the
/// run's root, so [`refspread::transport::remove_run_files`] removes them).
fn address_dir(run_id: &str) -> Result<PathBuf> {
    let dir = run_root(run_id).join("peers");
    std::fs::create_dir_all(&dir)
        .map_err(|e| CliError::internal(format!("latency-node: create {}: {e}", dir.display())))?;
    Ok(dir)
}

/// Publish `role`'s address in `dir` (atomically: a reader sees all of it or nothing).
fn publish_address(dir: &Path, role: Role, addr: &str) -> Result<()> {
    let tmp = dir.join(format!("{}.addr.tmp", role.name()));
    let file = dir.join(format!("{}.addr", role.name()));
    std::fs::write(&tmp, addr)
        .and_then(|()| std::fs::rename(&tmp, &file))
        .map_err(|e| CliError::internal(format!("latency-node: write {}: {e}", file.display())))
}

/// The address `role` published in `dir`, if it has.
fn read_address(dir: &Path, role: Role) -> Option<String> {
    std::fs::read_to_string(dir.join(format!("{}.addr", role.name()))).ok()
}

fn read<T: Plain>(b: &[u8]) -> T {
    from_bytes(b).expect("a message of another size")
}

const BATCH_HEADER: usize = 8;
const SAMPLES: u8 = b'S';
const COMMANDS: u8 = b'C';
/// The largest message (a UDP datagram holds 65 507 bytes).
const MAX_MESSAGE: usize = 65_000;

/// Items of one kind collected for the analyzer, sent as one message.
struct Batch {
    bytes: Vec<u8>,
    item: usize,
    every: usize,
}

impl Batch {
    fn new(kind: u8, item: usize, every: u64) -> Batch {
        let cap = (MAX_MESSAGE - BATCH_HEADER) / item;
        let every = (every as usize).clamp(1, cap);
        let mut bytes = Vec::with_capacity(BATCH_HEADER + cap * item);
        bytes.extend_from_slice(&[kind, 0, 0, 0, 0, 0, 0, 0]);
        Batch { bytes, item, every }
    }

    fn len(&self) -> usize {
        (self.bytes.len() - BATCH_HEADER) / self.item
    }

    /// Add `item`; true when the batch is due (full).
    fn push(&mut self, item: &[u8]) -> bool {
        self.bytes.extend_from_slice(item);
        self.len() >= self.every
    }

    /// Send what is collected (if anything) to the analyzer.
    fn flush(&mut self, wire: &mut dyn Wire) -> Result<Sent> {
        let n = self.len();
        if n == 0 {
            return Ok(Sent::Delivered);
        }
        self.bytes[4..8].copy_from_slice(&(n as u32).to_le_bytes());
        let sent = wire.send(Role::Analyzer, &self.bytes)?;
        self.bytes.truncate(BATCH_HEADER);
        Ok(sent)
    }

    /// The plant's flush: the analyzer ends only after the plant's last
    /// batch, so a refusal means it has died.
    fn flush_from_plant(&mut self, wire: &mut dyn Wire) -> Result<()> {
        match self.flush(wire)? {
            Sent::Delivered => Ok(()),
            Sent::Refused => Err(gone(Role::Analyzer)),
        }
    }

    /// The controller's flush: in realtime the plant does not wait for the
    /// last commands, so the analyzer may have ended at the last sample
    /// before they come; they are then not analysed (its report counts what
    /// it took).
    fn flush_from_controller(&mut self, wire: &mut dyn Wire) -> Result<()> {
        let _lost_if_refused = self.flush(wire)?;
        Ok(())
    }
}

/// The error of a message refused by a node that must still be there.
fn gone(to: Role) -> CliError {
    CliError::internal(format!(
        "latency-node: the {to} has gone (a message to it was refused)"
    ))
}

/// The ring's protocol over a [`Wire`] (see the module doc); one node's link.
pub struct WireLink<const NX: usize, const NU: usize> {
    wire: Box<dyn Wire>,
    buf: Vec<u8>,
    /// Plant: samples for the analyzer; controller: commands for it.
    batch: Batch,
    /// Plant: commands that came while it looked for progress messages.
    commands: VecDeque<Command<NX, NU>>,
    /// Plant: the analyzer's progress.
    progress: Option<u64>,
    /// Bytes of the samples (controller, analyzer) or commands (plant) taken
    /// (the plant's: those `next_command` returned, not those still queued).
    received: u64,
}

impl<const NX: usize, const NU: usize> WireLink<NX, NU> {
    /// Open `role`'s end of `transport` for run `run_id`, waiting at most
    /// `timeout` for the peers it must know before it opens.
    pub fn open(
        transport: Transport,
        role: Role,
        run_id: &str,
        limits: &Limits,
        timeout: Duration,
    ) -> Result<Self> {
        let dir = address_dir(run_id)?;
        let wire: Box<dyn Wire> = match transport {
            Transport::Uds | Transport::Udp => Box::new(SocketWire::open(transport, role, &dir)?),
            Transport::Zenoh | Transport::ZenohShm => Box::new(ZenohWire::open(
                transport == Transport::ZenohShm,
                role,
                run_id,
                &dir,
                timeout,
            )?),
            Transport::Iceoryx2 => {
                return Err(CliError::internal(
                    "latency-node: iceoryx2 runs on the pipeline's port sets, not a wire",
                ));
            }
        };
        let batch = match role {
            Role::Controller => {
                Batch::new(COMMANDS, size_of::<Command<NX, NU>>(), limits.wake_every)
            }
            _ => Batch::new(SAMPLES, size_of::<StateSample<NX, NU>>(), limits.wake_every),
        };
        Ok(WireLink {
            wire,
            buf: vec![0; MAX_MESSAGE],
            batch,
            commands: VecDeque::new(),
            progress: None,
            received: 0,
        })
    }

    /// Plant: take one message (command or progress) within `wait`; false if none came.
    fn take_plant_message(&mut self, wait: Wait) -> Result<bool> {
        let Some(n) = self.wire.recv(&mut self.buf, wait)? else {
            return Ok(false);
        };
        let m = &self.buf[..n];
        if n == size_of::<Command<NX, NU>>() {
            // Its bytes count when the plant takes it (`next_command`).
            self.commands.push_back(read(m));
        } else if n == size_of::<u64>() {
            let a: u64 = read(m);
            self.progress = self.progress.max(Some(a));
        }
        Ok(true)
    }
}

/// Waits of `timeout` from now, as long as time is left.
struct Waits {
    end: Instant,
    deadline: bool,
}

impl Waits {
    fn new(timeout: Duration, deadline: bool) -> Waits {
        Waits {
            end: Instant::now() + timeout,
            deadline,
        }
    }

    /// The next wait, or `None` when the time is up.
    fn next(&self) -> Option<Wait> {
        let left = self.end.saturating_duration_since(Instant::now());
        if left.is_zero() {
            None
        } else if self.deadline {
            Some(Wait::Deadline(left))
        } else {
            Some(Wait::For(left))
        }
    }
}

impl<const NX: usize, const NU: usize> NodeLink for WireLink<NX, NU> {
    fn missing(&mut self) -> Result<Vec<String>> {
        self.wire.missing()
    }

    fn received_bytes(&self) -> Option<u64> {
        Some(self.received)
    }
}

impl<const NX: usize, const NU: usize> RingPlant<NX, NU> for WireLink<NX, NU> {
    fn send_sample(&mut self, s: &StateSample<NX, NU>) -> Result<()> {
        if self.wire.send(Role::Controller, bytes_of(s))? == Sent::Refused {
            return Err(gone(Role::Controller));
        }
        Ok(())
    }

    fn to_analyzer(&mut self, s: &StateSample<NX, NU>, wake: bool) -> Result<()> {
        if self.batch.push(bytes_of(s)) || wake {
            self.batch.flush_from_plant(self.wire.as_mut())?;
        }
        Ok(())
    }

    fn next_command(
        &mut self,
        timeout: Duration,
        deadline: bool,
    ) -> Result<Option<Command<NX, NU>>> {
        let waits = Waits::new(timeout, deadline);
        loop {
            if let Some(c) = self.commands.pop_front() {
                self.received += size_of::<Command<NX, NU>>() as u64;
                return Ok(Some(c));
            }
            let Some(wait) = waits.next() else {
                return Ok(None);
            };
            if !self.take_plant_message(wait)? {
                return Ok(None);
            }
        }
    }

    fn analyzer_progress(&mut self) -> Result<Option<u64>> {
        while self.take_plant_message(Wait::No)? {}
        Ok(self.progress)
    }

    fn flush_analyzer(&mut self) -> Result<()> {
        self.batch.flush_from_plant(self.wire.as_mut())
    }

    fn wait_analyzer(&mut self, timeout: Duration) -> Result<()> {
        self.take_plant_message(Wait::For(timeout))?;
        Ok(())
    }

    fn flow_high_water(&self, limits: &Limits) -> u64 {
        let high = limits.flow_high_water();
        match self.wire.lossy_queue_bytes() {
            None => high,
            // Half of the queue, for the kernel's per-message overhead.
            Some(b) => high.min((b / (2 * size_of::<StateSample<NX, NU>>())) as u64),
        }
    }
}

impl<const NX: usize, const NU: usize> RingController<NX, NU> for WireLink<NX, NU> {
    fn next_sample(&mut self, timeout: Duration) -> Result<Option<StateSample<NX, NU>>> {
        let waits = Waits::new(timeout, false);
        while let Some(wait) = waits.next() {
            match self.wire.recv(&mut self.buf, wait)? {
                None => return Ok(None),
                Some(n) if n == size_of::<StateSample<NX, NU>>() => {
                    self.received += n as u64;
                    return Ok(Some(read(&self.buf[..n])));
                }
                Some(_) => {}
            }
        }
        Ok(None)
    }

    fn send_command(&mut self, c: &Command<NX, NU>) -> Result<()> {
        let b = bytes_of(c);
        // In realtime the plant stops waiting for a late command one period
        // after its sample, and after the last sample it ends: a command it
        // refuses then is lost, as a late command on a bus. A plant that died
        // is seen by its missing samples ("no sample from the plant").
        let _lost_if_refused = self.wire.send(Role::Plant, b)?;
        if self.batch.push(b) {
            self.batch.flush_from_controller(self.wire.as_mut())?;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        self.batch.flush_from_controller(self.wire.as_mut())
    }
}

impl<const NX: usize, const NU: usize> RingAnalyzer<NX, NU> for WireLink<NX, NU> {
    fn next_batch(&mut self, timeout: Duration, f: &mut dyn FnMut(Item<NX, NU>)) -> Result<usize> {
        let Some(n) = self.wire.recv(&mut self.buf, Wait::For(timeout))? else {
            return Ok(0);
        };
        let m = &self.buf[..n];
        if n < BATCH_HEADER {
            return Ok(0);
        }
        let count = u32::from_le_bytes(m[4..8].try_into().expect("4 bytes")) as usize;
        let items = &m[BATCH_HEADER..];
        match m[0] {
            SAMPLES => {
                self.received += items.len() as u64;
                items
                    .chunks_exact(size_of::<StateSample<NX, NU>>())
                    .for_each(|b| f(Item::Sample(read(b))))
            }
            COMMANDS => items
                .chunks_exact(size_of::<Command<NX, NU>>())
                .for_each(|b| f(Item::Command(read(b)))),
            _ => return Ok(0),
        }
        Ok(count)
    }

    fn send_progress(&mut self, analyzed: u64) -> Result<()> {
        // The plant may have ended (it waits, bounded, only for the last
        // batch's), so a progress message may find it gone; the iceoryx2
        // ring likewise ignores a notification that reaches no one.
        let _lost_if_refused = self.wire.send(Role::Plant, bytes_of(&analyzed))?;
        Ok(())
    }
}
