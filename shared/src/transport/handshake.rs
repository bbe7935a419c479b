//! The handshake: every process announces a [`Hello`] on
//! `refspread/<run>/hello` and wakes the others through the `hello` event.
//!
//! How it works:
//! 1. Each process opens the hello service (its settings do not depend on
//!    the Bundle, so a mismatching peer can still be told why it is refused),
//!    publishes its Hello and notifies.
//! 2. A sample reaches only the subscribers that exist when it is sent, and
//!    the processes start in any order; so whenever a process sees a sender it
//!    had not seen, it sends its own Hello again (the newcomer's subscriber
//!    exists by then) and notifies. Every wait also re-checks once a second.
//! 3. The controller and the analyzer wait for the plant's Hello and compare
//!    it with their own Bundle: schema, version, scenario hash, Bundle
//!    content hash, rate and tick count must agree, or they refuse with one
//!    line naming both values. The plant's Hello tells them the pacing and
//!    the number of episodes, from which everyone derives the same
//!    [`super::Limits`]; then they open their data ports and announce
//!    [`hello_state::READY`].
//! 4. The plant waits (bounded) until both peers are READY **and** the data
//!    services show every publisher, subscriber and listener it needs
//!    (`dynamic_config`), so nothing of tick 0 is lost.

use super::run::{Role, Run};
use super::service::Ipc;
use super::{Pacing, Result, TransportError, stop_requested, wait_on};
use crate::bundle::LoadedBundle;
use crate::wire::{Hello, SCHEMA_VERSION, hello_state, role};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// What a process runs: the identity its Hello carries.
#[derive(Debug, Clone, PartialEq)]
pub struct Identity {
    /// The scenario's hash.
    pub scenario_hash: u64,
    /// The Bundle's content hash.
    pub bundle_hash: u64,
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Ticks per episode.
    pub ticks: u32,
    /// Where the Bundle came from (for messages).
    pub bundle_path: String,
}

impl Identity {
    /// The identity of a loaded Bundle.
    pub fn of<const NX: usize, const NU: usize>(b: &LoadedBundle<NX, NU>) -> Identity {
        Identity {
            scenario_hash: b.scenario_hash(),
            bundle_hash: b.content_hash(),
            rate_hz: b.rate_hz(),
            ticks: b.ticks(),
            bundle_path: b.path().to_owned(),
        }
    }

    /// This process's Hello.
    ///
    /// **Test-only hook:** `REFSPREAD_TEST_SCHEMA` replaces the wire schema
    /// version it announces, so that the handshake's refusal of a peer of
    /// another schema can be tested without a second build.
    pub fn hello(&self, role: Role, pacing: Pacing, episodes: u32) -> Hello {
        let schema = std::env::var("REFSPREAD_TEST_SCHEMA")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(SCHEMA_VERSION);
        Hello {
            schema,
            role: role.wire(),
            pid: std::process::id(),
            state: hello_state::JOINED,
            scenario_hash: self.scenario_hash,
            bundle_hash: self.bundle_hash,
            rate_hz: self.rate_hz,
            ticks: self.ticks,
            pacing: pacing.wire(),
            episodes,
            reserved: 0,
            version: Hello::version_field(),
        }
    }
}

/// Why `theirs` cannot run with `own`: one line naming both values, or Ok.
pub fn compare(own: &Hello, own_bundle: &str, theirs: &Hello) -> std::result::Result<(), String> {
    let me = role::name(own.role);
    let them = role::name(theirs.role);
    let pid = theirs.pid;
    let differ = |what: &str, mine: String, other: String| {
        Err(format!(
            "{me} refuses the {them} (pid {pid}): {what} differs: {them} {other}, {me} {mine} \
             (Bundle {own_bundle}); start every process of a run with the same build and the same Bundle"
        ))
    };
    if theirs.schema != own.schema {
        return differ(
            "wire schema version",
            own.schema.to_string(),
            theirs.schema.to_string(),
        );
    }
    if theirs.version != own.version {
        return differ("refspread version", own.version_str(), theirs.version_str());
    }
    if theirs.scenario_hash != own.scenario_hash {
        return differ(
            "scenario hash",
            format!("{:016x}", own.scenario_hash),
            format!("{:016x}", theirs.scenario_hash),
        );
    }
    if theirs.bundle_hash != own.bundle_hash {
        return differ(
            "Bundle content hash",
            format!("{:016x}", own.bundle_hash),
            format!("{:016x}", theirs.bundle_hash),
        );
    }
    if theirs.rate_hz.to_bits() != own.rate_hz.to_bits() || theirs.ticks != own.ticks {
        return differ(
            "rate/ticks",
            format!("{} Hz/{}", own.rate_hz, own.ticks),
            format!("{} Hz/{}", theirs.rate_hz, theirs.ticks),
        );
    }
    Ok(())
}

/// The plant's peers, as they announced themselves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peers {
    /// The controller's Hello.
    pub controller: Hello,
    /// The analyzer's Hello.
    pub analyzer: Hello,
}

/// Where Hellos travel: iceoryx2's hello service on this host
/// ([`IceoryxHellos`]), or a zenoh key across hosts (`ZenohHellos`). The
/// handshake's logic (who waits for whom, what is compared) is the same
/// over both.
pub trait HelloBus {
    /// Publish `h` and wake the others.
    fn send(&mut self, h: &Hello) -> Result<()>;
    /// The next Hello that came, if any.
    fn receive(&mut self) -> Result<Option<Hello>>;
    /// Reach subscribers that joined since the last send (iceoryx2 connects lazily).
    fn refresh(&mut self) {}
    /// Block until a Hello may have come, at most `timeout`.
    fn wait(&mut self, timeout: Duration) -> Result<()>;
    /// Is the process `pid` of `role` (a [`role`] constant) there?
    fn alive(&self, role: u32, pid: u32) -> bool;
    /// How often a wait re-checks.
    fn recheck(&self) -> Duration {
        RECHECK
    }
    /// Hellos sent before a peer was connected are lost (no history): the
    /// own Hello is sent again after every wait.
    fn lossy(&self) -> bool {
        false
    }
}

/// The iceoryx2 hello service: history 1 (a newcomer gets the latest
/// Hello of every sender), woken through the `hello` event.
pub struct IceoryxHellos {
    publisher: Publisher<Ipc, Hello, ()>,
    subscriber: Subscriber<Ipc, Hello, ()>,
    notifier: Notifier<Ipc>,
    listener: Listener<Ipc>,
}

impl HelloBus for IceoryxHellos {
    fn send(&mut self, h: &Hello) -> Result<()> {
        let err = |e| TransportError::iceoryx("announce Hello", e);
        self.publisher
            .loan_uninit()
            .map_err(|e| err(format!("{e:?}")))?
            .write_payload(*h)
            .send()
            .map_err(|e| err(format!("{e:?}")))?;
        self.notifier.notify().map_err(|e| err(format!("{e:?}")))?;
        Ok(())
    }

    fn receive(&mut self) -> Result<Option<Hello>> {
        match self.subscriber.receive() {
            Ok(s) => Ok(s.map(|s| *s)),
            Err(e) => Err(TransportError::iceoryx("receive Hello", e)),
        }
    }

    fn refresh(&mut self) {
        let _ = self.publisher.update_connections();
    }

    fn wait(&mut self, timeout: Duration) -> Result<()> {
        wait_on(&self.listener, timeout, "hello event").map(|_| ())
    }

    fn alive(&self, _role: u32, pid: u32) -> bool {
        super::process_alive(pid)
    }
}

/// This process's side of the handshake.
pub struct Handshake {
    run_id: String,
    own: Hello,
    own_bundle: String,
    bus: Box<dyn HelloBus>,
    seen: Vec<(u32, u32)>,
    warned: Vec<u32>,
}

/// Waits also wake this often to re-deliver and re-check (notifications do the real work).
const RECHECK: Duration = Duration::from_secs(1);

fn open_error(run: &Run, what: &str, e: impl std::fmt::Debug) -> TransportError {
    let detail = format!("{e:?}");
    if detail.contains("IncompatibleTypes") || detail.contains("DoesNotSupportRequested") {
        TransportError::Refused(format!(
            "the {what} of run {} was created by an incompatible refspread build ({detail}): \
             start every process of a run with the same build",
            run.id()
        ))
    } else {
        TransportError::iceoryx(format!("open {what} of run {}", run.id()), detail)
    }
}

impl Handshake {
    /// Open the hello service; `own` is this process's Hello.
    pub fn open(node: &Node<Ipc>, run: &Run, own: Hello, own_bundle: &str) -> Result<Self> {
        let name = run.service_name("hello")?;
        let ps = node
            .service_builder(&name)
            .publish_subscribe::<Hello>()
            // Latest wins: an old Hello is worth nothing once a newer one came.
            .enable_safe_overflow(true)
            .history_size(1)
            .subscriber_max_buffer_size(16)
            .max_publishers(8)
            .max_subscribers(8)
            .max_nodes(16)
            .open_or_create()
            .map_err(|e| open_error(run, "hello service", e))?;
        let ev = node
            .service_builder(&name)
            .event()
            .max_notifiers(8)
            .max_listeners(8)
            .max_nodes(16)
            .open_or_create()
            .map_err(|e| open_error(run, "hello event", e))?;
        let what = |e| TransportError::iceoryx(format!("hello ports of run {}", run.id()), e);
        let bus = IceoryxHellos {
            subscriber: ps
                .subscriber_builder()
                .buffer_size(16)
                .create()
                .map_err(|e| what(format!("{e:?}")))?,
            publisher: ps
                .publisher_builder()
                .create()
                .map_err(|e| what(format!("{e:?}")))?,
            notifier: ev
                .notifier_builder()
                .create()
                .map_err(|e| what(format!("{e:?}")))?,
            listener: ev
                .listener_builder()
                .create()
                .map_err(|e| what(format!("{e:?}")))?,
        };
        Ok(Self::over(Box::new(bus), run.id(), own, own_bundle))
    }

    /// The handshake of run `run_id` over `bus`; `own` is this process's Hello.
    pub fn over(bus: Box<dyn HelloBus>, run_id: &str, own: Hello, own_bundle: &str) -> Self {
        Self {
            run_id: run_id.to_owned(),
            own,
            own_bundle: own_bundle.to_owned(),
            bus,
            seen: vec![],
            warned: vec![],
        }
    }

    /// This process's Hello.
    pub fn own(&self) -> &Hello {
        &self.own
    }

    /// Publish this process's Hello with `state` and wake the others.
    pub fn announce(&mut self, state: u32) -> Result<()> {
        self.own.state = state;
        self.bus.send(&self.own)
    }

    /// Deliver our Hello to new subscribers, collect the others'.
    fn pump(&mut self) -> Result<Vec<Hello>> {
        self.bus.refresh();
        let mut got = vec![];
        let mut fresh = false;
        while let Some(h) = self.bus.receive()? {
            if h.pid == self.own.pid && h.role == self.own.role {
                continue;
            }
            if !self.seen.contains(&(h.role, h.pid)) {
                self.seen.push((h.role, h.pid));
                fresh = true;
            }
            got.push(h);
        }
        if fresh {
            self.announce(self.own.state)?;
        }
        Ok(got)
    }

    fn wait(&mut self, deadline: Instant) -> Result<()> {
        let left = deadline.saturating_duration_since(Instant::now());
        self.bus.wait(left.min(self.bus.recheck()))?;
        if self.bus.lossy() {
            self.announce(self.own.state)?;
        }
        Ok(())
    }

    /// Is the process `pid` of `role` (a [`role`] constant) there, as the bus sees it?
    pub fn alive(&self, role: u32, pid: u32) -> bool {
        self.bus.alive(role, pid)
    }

    /// Controller/analyzer: announce, then wait for the plant's Hello and
    /// check it against ours ([`compare`]); a mismatch is refused.
    pub fn await_plant(&mut self, timeout: Duration) -> Result<Hello> {
        let me = role::name(self.own.role);
        let deadline = Instant::now() + timeout;
        self.announce(hello_state::JOINED)?;
        loop {
            if stop_requested() {
                return Err(TransportError::Terminated);
            }
            for h in self.pump()? {
                // A dead plant's last Hello may linger in the history.
                if h.role == role::PLANT && self.bus.alive(h.role, h.pid) {
                    compare(&self.own, &self.own_bundle, &h).map_err(TransportError::Refused)?;
                    return Ok(h);
                }
            }
            if Instant::now() >= deadline {
                return Err(TransportError::Timeout(format!(
                    "{me}: run {}: no plant joined within {:.0} s; start `refspread plant --run-id {} --bundle {}`",
                    self.run_id,
                    timeout.as_secs_f64(),
                    self.run_id,
                    self.own_bundle
                )));
            }
            self.wait(deadline)?;
        }
    }

    /// During a run: matching Hellos that arrived since the last call (a
    /// controller or analyzer restarted mid-run announces itself here; the
    /// newcomer is also sent our Hello again). A mismatching sender is
    /// reported once on stderr and left out. Cheap (a few receives): the
    /// plant calls it once per tick while a peer is missing.
    pub fn newcomers(&mut self) -> Result<Vec<Hello>> {
        let me = role::name(self.own.role);
        let mut out = vec![];
        for h in self.pump()? {
            match compare(&self.own, &self.own_bundle, &h) {
                Ok(()) => out.push(h),
                Err(msg) => {
                    if !self.warned.contains(&h.pid) {
                        self.warned.push(h.pid);
                        crate::say!("{me}: run {}: ignoring: {msg}", self.run_id);
                    }
                }
            }
        }
        Ok(out)
    }

    /// Plant: wait until the controller and the analyzer are READY with
    /// matching Hellos and `missing()` (the data ports not yet connected) is
    /// empty. A peer with another Bundle is reported once and ignored (it
    /// refuses the run itself); a matching one may still come.
    pub fn await_peers(
        &mut self,
        timeout: Duration,
        mut missing: impl FnMut() -> Vec<&'static str>,
    ) -> Result<Peers> {
        let deadline = Instant::now() + timeout;
        let mut controller: Option<Hello> = None;
        let mut analyzer: Option<Hello> = None;
        self.announce(hello_state::READY)?;
        loop {
            if stop_requested() {
                return Err(TransportError::Terminated);
            }
            for h in self.pump()? {
                if let Err(msg) = compare(&self.own, &self.own_bundle, &h) {
                    if !self.warned.contains(&h.pid) {
                        self.warned.push(h.pid);
                        crate::say!("plant: run {}: ignoring: {msg}", self.run_id);
                    }
                    continue;
                }
                match h.role {
                    role::CONTROLLER => controller = Some(h),
                    role::ANALYZER => analyzer = Some(h),
                    _ => {}
                }
            }
            let ready = |h: &Option<Hello>| h.is_some_and(|h| h.state == hello_state::READY);
            let mut lacking: Vec<String> = vec![];
            if !ready(&controller) {
                lacking.push(format!(
                    "the controller (start `refspread controller --run-id {} --bundle {}`)",
                    self.run_id, self.own_bundle
                ));
            }
            if !ready(&analyzer) {
                lacking.push(format!(
                    "the analyzer (start `refspread analyzer --run-id {} --bundle {}`)",
                    self.run_id, self.own_bundle
                ));
            }
            if lacking.is_empty() {
                let m = missing();
                if m.is_empty() {
                    return Ok(Peers {
                        controller: controller.expect("ready"),
                        analyzer: analyzer.expect("ready"),
                    });
                }
                lacking.push(format!("connections: {}", m.join(", ")));
            }
            if Instant::now() >= deadline {
                return Err(TransportError::Timeout(format!(
                    "plant: run {}: gave up after {:.0} s waiting for {}",
                    self.run_id,
                    timeout.as_secs_f64(),
                    lacking.join("; ")
                )));
            }
            self.wait(deadline)?;
        }
    }
}
