//! What the process shells see of the transport: per role a port trait
//! ([`PlantLink`], [`ControllerLink`], [`AnalyzerLink`]), the handshake and
//! peer liveness, behind one [`Endpoint`] per process, over iceoryx2 (shared
//! memory, one host: [`super::PlantPorts`] and its siblings) or zenoh (TCP,
//! several hosts: `super::zenoh_ports`), chosen with `--transport`.
//!
//! The payloads, the handshake's checks and the lockstep/realtime semantics
//! are the same over both. What differs is where a wake-up comes from (an
//! iceoryx2 event, or the zenoh message itself) and how a peer's death is
//! seen (its pid, or its zenoh liveliness token: a process that ends or
//! whose link breaks loses its token).

use super::handshake::Handshake;
use super::ports::{AnalyzerPorts, ControllerPorts, Limits, Pacing, PlantPorts, Wake};
use super::run::{PeerState, Role, Run};
use super::service::Ipc;
use super::zenoh_ports::ZenohEndpoint;
use super::{Result, TransportError, process_alive};
use crate::wire::{Command, Hello, Report, StateSample};
use iceoryx2::prelude::Node;
use std::time::Duration;

/// The plant's ports.
pub trait PlantLink<const NX: usize, const NU: usize> {
    /// What the plant still lacks before tick 0 (empty: everyone is connected).
    fn missing(&self) -> Vec<&'static str>;
    /// Publish a sample; returns the readers it reached.
    fn publish(&self, s: &StateSample<NX, NU>) -> Result<usize>;
    /// Wake the controller; returns the listeners reached (0: it is gone).
    fn notify_controller(&self) -> Result<usize>;
    /// Wake the analyzer; returns the listeners reached.
    fn notify_analyzer(&self) -> Result<usize>;
    /// The next command, if one is queued.
    fn receive_command(&self) -> Result<Option<Command<NX, NU>>>;
    /// Wait for a command, at most `timeout`.
    fn wait_command(&self, timeout: Duration) -> Result<Wake>;
    /// Drain the analyzer's progress messages; the largest (samples it has taken), if any came.
    fn analyzer_progress(&self) -> Result<Option<u64>>;
    /// Wait for the analyzer's batch notification.
    fn wait_analyzer(&self, timeout: Duration) -> Result<Wake>;
}

/// The controller's ports.
pub trait ControllerLink<const NX: usize, const NU: usize> {
    /// The next sample, if one is queued.
    fn receive_state(&self) -> Result<Option<StateSample<NX, NU>>>;
    /// Publish a command; returns the readers it reached.
    fn publish(&self, c: &Command<NX, NU>) -> Result<usize>;
    /// Wake the plant; returns the listeners reached (0: it is gone).
    fn notify_plant(&self) -> Result<usize>;
    /// Wait for a sample, at most `timeout`.
    fn wait_state(&self, timeout: Duration) -> Result<Wake>;
}

/// The analyzer's ports.
pub trait AnalyzerLink<const NX: usize, const NU: usize> {
    /// The next sample, if one is queued.
    fn receive_state(&self) -> Result<Option<StateSample<NX, NU>>>;
    /// The next command, if one is queued.
    fn receive_command(&self) -> Result<Option<Command<NX, NU>>>;
    /// Publish a tick's report for live viewers (none may be there).
    fn publish_report(&self, r: &Report) -> Result<usize>;
    /// After a batch: publish the progress (`analyzed`, samples taken so far)
    /// for the plant's flow control, and wake its readers.
    fn end_batch(&self, analyzed: u64) -> Result<usize>;
    /// Wait for the plant's batch, at most `timeout`.
    fn wait_batch(&self, timeout: Duration) -> Result<Wake>;
}

/// Which transport a process uses (`--transport`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum TransportKind {
    /// iceoryx2 shared memory: the three processes on one host.
    #[default]
    Iceoryx2,
    /// zenoh over TCP (peer mode, no router): processes on several hosts.
    Zenoh,
}

impl TransportKind {
    /// `"iceoryx2"` or `"zenoh"`.
    pub fn as_str(self) -> &'static str {
        match self {
            TransportKind::Iceoryx2 => "iceoryx2",
            TransportKind::Zenoh => "zenoh",
        }
    }
}

impl std::str::FromStr for TransportKind {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "iceoryx2" => Ok(TransportKind::Iceoryx2),
            "zenoh" => Ok(TransportKind::Zenoh),
            _ => Err(format!(
                "unknown transport {s:?} (expected iceoryx2 or zenoh)"
            )),
        }
    }
}

/// Check a zenoh locator `tcp/HOST:PORT` (the only link this build has);
/// returns it unchanged.
pub fn parse_locator(s: &str) -> std::result::Result<String, String> {
    let bad = |why: &str| {
        Err(format!(
            "malformed locator {s:?}: {why} (expected tcp/HOST:PORT, e.g. tcp/192.168.1.10:7447)"
        ))
    };
    let Some(addr) = s.strip_prefix("tcp/") else {
        return bad("this build speaks only tcp/");
    };
    let Some((host, port)) = addr.rsplit_once(':') else {
        return bad("no port");
    };
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host.is_empty() || host.contains('/') || host.contains(' ') {
        return bad("no host");
    }
    match port.parse::<u16>() {
        Ok(p) if p > 0 => Ok(s.to_owned()),
        _ => bad("the port must be 1-65535"),
    }
}

/// `--transport`, `--listen`, `--connect`: how a process reaches its peers.
#[derive(Debug, Clone, Default, PartialEq, Eq, clap::Args)]
pub struct TransportArgs {
    /// `iceoryx2` (zero-copy shared memory; all three processes on this host) or `zenoh` (TCP,
    /// peer mode without a router: the processes may run on different hosts; docs/multi-host.md).
    #[arg(long, default_value = "iceoryx2", value_name = "iceoryx2|zenoh")]
    pub transport: TransportKind,
    /// zenoh: listen for peers on this locator, e.g. `tcp/0.0.0.0:7447` (repeatable).
    #[arg(long, value_name = "LOCATOR", value_parser = parse_locator)]
    pub listen: Vec<String>,
    /// zenoh: connect to a peer listening on this locator, e.g. `tcp/HOST:7447` (repeatable).
    #[arg(long, value_name = "LOCATOR", value_parser = parse_locator)]
    pub connect: Vec<String>,
}

impl TransportArgs {
    /// The flags that give these arguments to a process.
    pub fn to_args(&self) -> Vec<String> {
        let mut v = vec!["--transport".to_owned(), self.transport.as_str().to_owned()];
        for l in &self.listen {
            v.extend(["--listen".to_owned(), l.clone()]);
        }
        for c in &self.connect {
            v.extend(["--connect".to_owned(), c.clone()]);
        }
        v
    }

    /// Locators are for zenoh only: refuse them with iceoryx2.
    pub fn check(&self) -> Result<()> {
        if self.transport == TransportKind::Iceoryx2
            && !(self.listen.is_empty() && self.connect.is_empty())
        {
            return Err(TransportError::Refused(
                "--listen/--connect are zenoh locators: add --transport zenoh".into(),
            ));
        }
        Ok(())
    }
}

/// One process's end of the run's transport.
pub enum Endpoint {
    /// This process's iceoryx2 node.
    Iceoryx2(Node<Ipc>),
    /// This process's zenoh session, liveliness token and view of the peers' tokens.
    Zenoh(ZenohEndpoint),
}

impl Endpoint {
    /// Join `run` as `role` over the transport `t` names.
    pub fn open(run: &Run, role: Role, t: &TransportArgs) -> Result<Endpoint> {
        t.check()?;
        Ok(match t.transport {
            TransportKind::Iceoryx2 => Endpoint::Iceoryx2(run.node(role)?),
            TransportKind::Zenoh => Endpoint::Zenoh(ZenohEndpoint::open(run, role, t)?),
        })
    }

    /// The handshake, with `own` as this process's Hello.
    pub fn handshake(&self, run: &Run, own: Hello, own_bundle: &str) -> Result<Handshake> {
        match self {
            Endpoint::Iceoryx2(node) => Handshake::open(node, run, own, own_bundle),
            Endpoint::Zenoh(z) => z.handshake(own, own_bundle),
        }
    }

    /// The plant's ports.
    pub fn plant_ports<const NX: usize, const NU: usize>(
        &self,
        run: &Run,
        limits: &Limits,
    ) -> Result<Box<dyn PlantLink<NX, NU>>> {
        Ok(match self {
            Endpoint::Iceoryx2(node) => Box::new(PlantPorts::<NX, NU>::open(node, run, limits)?),
            Endpoint::Zenoh(z) => {
                Box::new(z.plant_ports::<NX, NU>(limits.pacing == Pacing::Realtime)?)
            }
        })
    }

    /// The controller's ports.
    pub fn controller_ports<const NX: usize, const NU: usize>(
        &self,
        run: &Run,
        limits: &Limits,
    ) -> Result<Box<dyn ControllerLink<NX, NU>>> {
        Ok(match self {
            Endpoint::Iceoryx2(node) => {
                Box::new(ControllerPorts::<NX, NU>::open(node, run, limits)?)
            }
            Endpoint::Zenoh(z) => Box::new(z.controller_ports::<NX, NU>()?),
        })
    }

    /// The analyzer's ports.
    pub fn analyzer_ports<const NX: usize, const NU: usize>(
        &self,
        run: &Run,
        limits: &Limits,
    ) -> Result<Box<dyn AnalyzerLink<NX, NU>>> {
        Ok(match self {
            Endpoint::Iceoryx2(node) => Box::new(AnalyzerPorts::<NX, NU>::open(node, run, limits)?),
            Endpoint::Zenoh(z) => Box::new(z.analyzer_ports::<NX, NU>()?),
        })
    }

    /// Is the process `pid` of `role` (from its Hello) still there? iceoryx2:
    /// `kill(pid, 0)` (a few microseconds, fit for every timeout); a plant
    /// found gone is looked up in the node registry too ([`Run::peer_by_pid`]).
    /// zenoh: its liveliness token is seen (a lookup in a set the session's
    /// thread keeps up to date).
    pub fn alive(&self, run: &Run, role: Role, pid: u32) -> bool {
        match self {
            Endpoint::Iceoryx2(_) if role == Role::Plant => {
                matches!(run.peer_by_pid(role, pid), PeerState::Alive(_))
            }
            Endpoint::Iceoryx2(_) => process_alive(pid),
            Endpoint::Zenoh(z) => z.alive(role.wire(), pid),
        }
    }
}
