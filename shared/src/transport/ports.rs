//! The run's services and each role's ports, with every limit explicit.
//!
//! | service (`refspread/<run>/...`) | pattern | writer | readers |
//! |---|---|---|---|
//! | `state` | pub-sub [`StateSample`] | plant | controller (buffer 8), analyzer (buffer [`Limits::analyzer_buffer`]) |
//! | `command` | pub-sub [`Command`] | controller | plant (buffer 8), analyzer (buffer [`Limits::analyzer_buffer`]) |
//! | `report` | pub-sub [`Report`] | analyzer, every tick while a viewer is subscribed | optional live viewers |
//! | `progress` | pub-sub `u64` (samples taken) | analyzer, after each batch | plant (lockstep flow control) |
//! | `state` | event | plant, every tick | controller |
//! | `command` | event | controller, every command | plant |
//! | `analyzer` | event | plant, every [`Limits::wake_every`] ticks and at the last | analyzer |
//! | `report` | event | analyzer, after each batch (with its `progress`) | plant, optional live viewers |
//!
//! Settings, the same in every process (an opener asking for more than the
//! creator allowed fails, so they are derived from the plant's Hello):
//! safe overflow **off** (a full reader buffer never silently loses its
//! oldest sample), history 0, publishers use [`BackpressureStrategy::DiscardData`]
//! (a sender never blocks on a slow or dead reader; the sample is dropped
//! for that reader only and `send` reports one reader fewer). Payloads are
//! written in place into a loaned shared-memory chunk (`loan_uninit` +
//! `write_payload`): no serialization.
//!
//! Wake-ups are iceoryx2 events waited on with `Listener::timed_wait`, which
//! drains what it wakes on (a WaitSet must be drained by hand or it spins at
//! 100 % CPU, `/work/iox-report.md` §3). The analyzer is woken in batches:
//! waking it on every tick cost 20-48 % CPU and shifted the loop's median.

use super::link::{AnalyzerLink, ControllerLink, PlantLink};
use super::run::Run;
use super::service::Ipc;
use super::{Result, TransportError, stop_requested};
use crate::wire::{Command, Report, StateSample};
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use std::fmt::Debug;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// How the plant paces the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Pacing {
    /// The plant waits for tick k's command before integrating tick k: as
    /// fast as possible, deterministic (bit-identical to the in-process run).
    Lockstep,
    /// Ticks at the control rate on absolute `CLOCK_MONOTONIC` deadlines; a
    /// command later than one period is missed and the plant holds the last.
    Realtime,
}

impl Pacing {
    /// The [`crate::wire::pacing`] constant.
    pub fn wire(self) -> u32 {
        match self {
            Pacing::Lockstep => crate::wire::pacing::LOCKSTEP,
            Pacing::Realtime => crate::wire::pacing::REALTIME,
        }
    }

    /// From a [`crate::wire::pacing`] constant.
    pub fn from_wire(v: u32) -> Option<Pacing> {
        [Pacing::Lockstep, Pacing::Realtime]
            .into_iter()
            .find(|p| p.wire() == v)
    }

    /// The spin budget of [`set_wait_spin_us`] for a plant or controller
    /// whose `--wait-spin-us` is not given [us]. Lockstep: 20. The plant
    /// waits for a command the controller is computing, the controller for a
    /// sample the plant is integrating, and under `--pin auto` they share a
    /// CPU: a waiter that polls and yields hands it to its peer without a
    /// futex sleep and wake-up. Measured (BENCHMARKS.md, session H): `--max`
    /// round trip p90 16 -> 10 us, p99 ~21 -> ~19 us, and less CPU per round
    /// trip; budgets of 5 to 50 us gave the same. Realtime: 0 (block at
    /// once). A yield on a CPU shared with a busy process gives that process
    /// a whole time slice: with three busy loops beside it, a realtime plant
    /// without a controller that yielded while it waited for a restarted
    /// one's command ticked every 2.7-4.8 ms instead of every 1 ms; and the
    /// controller's next sample is a period away.
    pub fn default_wait_spin_us(self) -> f64 {
        match self {
            Pacing::Lockstep => 20.0,
            Pacing::Realtime => 0.0,
        }
    }

    /// The spin budget of a process given `--wait-spin-us` `given` [us]: it,
    /// or [`Pacing::default_wait_spin_us`].
    pub fn wait_spin_us(self, given: Option<f64>) -> f64 {
        given.unwrap_or(self.default_wait_spin_us())
    }

    /// `"lockstep"` or `"realtime"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Pacing::Lockstep => "lockstep",
            Pacing::Realtime => "realtime",
        }
    }
}

impl std::fmt::Display for Pacing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Pacing {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "lockstep" => Ok(Pacing::Lockstep),
            "realtime" => Ok(Pacing::Realtime),
            _ => Err(format!(
                "unknown pacing {s:?} (expected lockstep or realtime)"
            )),
        }
    }
}

/// Buffer sizes and wake-up batching of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// The analyzer's buffer on `state` and `command` (and the services'
    /// `subscriber_max_buffer_size`).
    pub analyzer_buffer: usize,
    /// The controller's buffer on `state` and the plant's on `command`.
    pub link_buffer: usize,
    /// The plant wakes the analyzer every this many ticks (and at the last).
    pub wake_every: u64,
    /// Lockstep runs longer than the analyzer's buffer: the plant never runs
    /// more than the buffer ahead of the analyzer's progress (checked every
    /// [`Limits::flow_check_every`] ticks), so the analyzer loses nothing.
    pub flow_control: bool,
    /// The run's pacing (zenoh: a realtime plant's samples may be dropped).
    pub pacing: Pacing,
}

/// Longest lockstep buffer (2 MiB of samples per reader); longer lockstep
/// runs are paced by the plant on the analyzer's progress (the `progress`
/// stream: the samples it has taken).
const LOCKSTEP_BUFFER_MAX: usize = 8192;

impl Limits {
    /// Limits for `episodes` episodes of `ticks` ticks at `rate_hz`.
    ///
    /// Realtime: the analyzer's buffer holds 0.5 s of ticks (at least 1024):
    /// it survives a 250 ms VM stall with margin; a sample that finds it full
    /// is dropped for the analyzer only, and counted. Lockstep has no rate:
    /// the buffer holds the whole run up to 8192 samples, and longer runs
    /// are flow-controlled (a lockstep run is the reference the science is
    /// checked against, so the analyzer must not lose a sample). The analyzer
    /// is woken every ~5 ms of ticks (realtime) or every 64 ticks (lockstep).
    pub fn new(pacing: Pacing, rate_hz: f64, ticks: u32, episodes: u32) -> Limits {
        let samples = (ticks as usize + 1) * episodes.max(1) as usize;
        let (analyzer_buffer, wake_every) = match pacing {
            // Slack beyond the run for refused extra messages (bad input is counted, not fatal).
            Pacing::Lockstep => ((samples + 64).min(LOCKSTEP_BUFFER_MAX), 64),
            Pacing::Realtime => {
                let half_second = (rate_hz * 0.5).ceil() as usize;
                (
                    half_second.max(1024).min(samples.max(16)),
                    ((rate_hz * 5e-3).round() as u64).max(1),
                )
            }
        };
        let analyzer_buffer = analyzer_buffer.max(16);
        Limits {
            analyzer_buffer,
            link_buffer: 8,
            wake_every,
            flow_control: pacing == Pacing::Lockstep && samples > analyzer_buffer,
            pacing,
        }
    }

    /// How often a flow-controlled plant looks at the analyzer's progress.
    pub fn flow_check_every(&self) -> u64 {
        self.wake_every.min(self.analyzer_buffer as u64 / 4).max(1)
    }

    /// A flow-controlled plant waits when this many samples are unanalyzed.
    pub fn flow_high_water(&self) -> u64 {
        (self.analyzer_buffer as u64)
            .saturating_sub(2 * self.flow_check_every())
            .max(1)
    }
}

const MAX_PUBLISHERS: usize = 2;
const MAX_SUBSCRIBERS: usize = 4;
const MAX_NODES: usize = 8;
const MAX_EVENT_PORTS: usize = 4;
/// The largest event id of an event service. Every notification carries
/// the default id 0, and a listener's every wait drains each id up to this
/// one (`CountingBitSet::reset_all` of iceoryx2-cal, one atomic swap per
/// id): with iceoryx2's default of 255 that was 256 swaps per wait, and
/// per lockstep tick 6.8 k of the controller's 18.3 k instructions and
/// 2.2 k of the plant's 18.3 k (callgrind over 6002 ticks; BENCHMARKS.md).
const EVENT_ID_MAX: usize = 0;

type PubSub<T> = publish_subscribe::PortFactory<Ipc, T, ()>;
type EventService = event::PortFactory<Ipc>;

fn pubsub<T: Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    run: &Run,
    leaf: &str,
    buffer: usize,
) -> Result<PubSub<T>> {
    let name = run.service_name(leaf)?;
    node.service_builder(&name)
        .publish_subscribe::<T>()
        .enable_safe_overflow(false)
        .history_size(0)
        .subscriber_max_buffer_size(buffer)
        .subscriber_max_borrowed_samples(2)
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| TransportError::iceoryx(format!("open service {name}"), e))
}

fn event_service(node: &Node<Ipc>, run: &Run, leaf: &str) -> Result<EventService> {
    let name = run.service_name(leaf)?;
    node.service_builder(&name)
        .event()
        .max_notifiers(MAX_EVENT_PORTS)
        .max_listeners(MAX_EVENT_PORTS)
        .max_nodes(MAX_NODES)
        .event_id_max_value(EVENT_ID_MAX)
        .open_or_create()
        .map_err(|e| TransportError::iceoryx(format!("open event service {name}"), e))
}

fn publisher<T: Debug + ZeroCopySend + 'static>(
    s: &PubSub<T>,
    what: &str,
) -> Result<Publisher<Ipc, T, ()>> {
    s.publisher_builder()
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .max_loaned_samples(2)
        .create()
        .map_err(|e| TransportError::iceoryx(format!("create publisher on {what}"), e))
}

fn subscriber<T: Debug + ZeroCopySend + 'static>(
    s: &PubSub<T>,
    buffer: usize,
    what: &str,
) -> Result<Subscriber<Ipc, T, ()>> {
    s.subscriber_builder()
        .buffer_size(buffer)
        .create()
        .map_err(|e| TransportError::iceoryx(format!("create subscriber on {what}"), e))
}

fn notifier(s: &EventService, what: &str) -> Result<Notifier<Ipc>> {
    s.notifier_builder()
        .create()
        .map_err(|e| TransportError::iceoryx(format!("create notifier on {what}"), e))
}

fn listener(s: &EventService, what: &str) -> Result<Listener<Ipc>> {
    s.listener_builder()
        .create()
        .map_err(|e| TransportError::iceoryx(format!("create listener on {what}"), e))
}

/// Write `value` in place into a loaned chunk and send it; returns the
/// number of readers it reached.
fn publish<T: Debug + ZeroCopySend + Copy + 'static>(
    p: &Publisher<Ipc, T, ()>,
    value: T,
    what: &str,
) -> Result<usize> {
    let chunk = p
        .loan_uninit()
        .map_err(|e| TransportError::iceoryx(format!("loan on {what}"), e))?;
    chunk
        .write_payload(value)
        .send()
        .map_err(|e| TransportError::iceoryx(format!("send on {what}"), e))
}

fn take<T: Debug + ZeroCopySend + Copy + 'static>(
    s: &Subscriber<Ipc, T, ()>,
    what: &str,
) -> Result<Option<T>> {
    match s.receive() {
        Ok(Some(sample)) => Ok(Some(*sample)),
        Ok(None) => Ok(None),
        Err(e) => Err(TransportError::iceoryx(format!("receive on {what}"), e)),
    }
}

fn notify(n: &Notifier<Ipc>, what: &str) -> Result<usize> {
    n.notify()
        .map_err(|e| TransportError::iceoryx(format!("notify on {what}"), e))
}

/// What a wait returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Something was notified (and the notifications were drained).
    Notified,
    /// The timeout passed (or a signal that is not a stop request arrived).
    Quiet,
}

/// This process's spin budget before an event wait blocks [ns] (0: block at once).
static WAIT_SPIN_NS: AtomicU64 = AtomicU64::new(0);

/// Set the spin budget of every [`wait_on`] of this process: poll the
/// listener (`try_wait`) for up to `us` microseconds, then block on the
/// event. 0 (the default) blocks at once. Measured with `refspread latency
/// --wait-spin-us` (BENCHMARKS.md): spinning only pays when the waker runs on
/// another CPU that is not needed by the spinner's peers.
pub fn set_wait_spin_us(us: f64) {
    let ns = if us.is_finite() && us > 0.0 {
        (us * 1e3) as u64
    } else {
        0
    };
    WAIT_SPIN_NS.store(ns, Ordering::Relaxed);
}

/// The spin budget set by [`set_wait_spin_us`] [ns].
pub fn wait_spin_ns() -> u64 {
    WAIT_SPIN_NS.load(Ordering::Relaxed)
}

fn wait_error(e: ListenerWaitError, what: &str) -> Result<Wake> {
    match e {
        ListenerWaitError::InterruptSignal => {
            if stop_requested() {
                Err(TransportError::Terminated)
            } else {
                Ok(Wake::Quiet)
            }
        }
        e => Err(TransportError::iceoryx(format!("wait on {what}"), e)),
    }
}

/// The bounded spin of [`set_wait_spin_us`] before a blocking wait: poll
/// `l` without blocking, yielding between polls, for up to the budget.
/// Returns the wake if the spin ended the wait, and the timeout left.
fn spin(l: &Listener<Ipc>, timeout: Duration, what: &str) -> Result<(Option<Wake>, Duration)> {
    let spin = wait_spin_ns().min(timeout.as_nanos() as u64);
    if spin == 0 {
        return Ok((None, timeout));
    }
    let start = crate::wire::monotonic_ns();
    loop {
        match l.try_wait(|_| {}) {
            Ok(0) => {}
            Ok(_) => return Ok((Some(Wake::Notified), timeout)),
            Err(e) => return wait_error(e, what).map(|w| (Some(w), timeout)),
        }
        let spent = crate::wire::monotonic_ns().saturating_sub(start);
        if spent >= spin {
            let left = timeout.saturating_sub(Duration::from_nanos(spent));
            return Ok((left.is_zero().then_some(Wake::Quiet), left));
        }
        // Yield rather than spin on the CPU: the peer that will notify
        // may be runnable on this very CPU (plant and controller share
        // one under `--pin auto`); with nothing else runnable here
        // sched_yield returns at once and this is a plain poll.
        std::thread::yield_now();
    }
}

/// Block on `l` for at most `timeout`, draining what is pending. SIGINT or
/// SIGTERM gives [`TransportError::Terminated`]. With a spin budget
/// ([`set_wait_spin_us`]) the listener is polled without blocking for up to
/// that long first (bounded spin-then-block): a notification that comes
/// within the budget is taken without a sleep/wake-up of the thread.
pub fn wait_on(l: &Listener<Ipc>, timeout: Duration, what: &str) -> Result<Wake> {
    if stop_requested() {
        return Err(TransportError::Terminated);
    }
    let (done, timeout) = spin(l, timeout, what)?;
    if let Some(w) = done {
        return Ok(w);
    }
    match l.timed_wait(|_| {}, timeout) {
        Ok(0) => Ok(Wake::Quiet),
        Ok(_) => Ok(Wake::Notified),
        Err(e) => wait_error(e, what),
    }
}

/// Every service of a run.
pub struct Services<const NX: usize, const NU: usize> {
    state: PubSub<StateSample<NX, NU>>,
    command: PubSub<Command<NX, NU>>,
    report: PubSub<Report>,
    progress: PubSub<u64>,
    state_ev: EventService,
    command_ev: EventService,
    analyzer_ev: EventService,
    report_ev: EventService,
}

impl<const NX: usize, const NU: usize> Services<NX, NU> {
    /// Open (or create) every service of `run` with `limits`.
    pub fn open(node: &Node<Ipc>, run: &Run, limits: &Limits) -> Result<Self> {
        let b = limits.analyzer_buffer;
        Ok(Self {
            state: pubsub(node, run, "state", b)?,
            command: pubsub(node, run, "command", b)?,
            report: pubsub(node, run, "report", b)?,
            progress: pubsub(node, run, "progress", b)?,
            state_ev: event_service(node, run, "state")?,
            command_ev: event_service(node, run, "command")?,
            analyzer_ev: event_service(node, run, "analyzer")?,
            report_ev: event_service(node, run, "report")?,
        })
    }

    /// Who is connected right now.
    pub fn connections(&self) -> Connections {
        Connections {
            state_subscribers: self.state.dynamic_config().number_of_subscribers(),
            command_publishers: self.command.dynamic_config().number_of_publishers(),
            command_subscribers: self.command.dynamic_config().number_of_subscribers(),
            state_listeners: self.state_ev.dynamic_config().number_of_listeners(),
            command_notifiers: self.command_ev.dynamic_config().number_of_notifiers(),
            analyzer_listeners: self.analyzer_ev.dynamic_config().number_of_listeners(),
            progress_publishers: self.progress.dynamic_config().number_of_publishers(),
        }
    }
}

/// Port counts of a run's services (`dynamic_config`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Connections {
    /// Subscribers of `state` (controller, analyzer).
    pub state_subscribers: usize,
    /// Publishers of `command` (controller).
    pub command_publishers: usize,
    /// Subscribers of `command` (plant, analyzer).
    pub command_subscribers: usize,
    /// Listeners of the `state` event (controller).
    pub state_listeners: usize,
    /// Notifiers of the `command` event (controller).
    pub command_notifiers: usize,
    /// Listeners of the `analyzer` event (analyzer).
    pub analyzer_listeners: usize,
    /// Publishers of `progress` (analyzer).
    pub progress_publishers: usize,
}

impl Connections {
    /// What the plant still lacks before tick 0 (empty: everyone is connected).
    pub fn missing_for_plant(&self) -> Vec<&'static str> {
        let mut m = vec![];
        if self.state_subscribers < 2 {
            m.push("state subscribers (controller + analyzer)");
        }
        if self.command_publishers < 1 {
            m.push("command publisher (controller)");
        }
        if self.command_subscribers < 2 {
            m.push("command subscribers (plant + analyzer)");
        }
        if self.state_listeners < 1 {
            m.push("state listener (controller)");
        }
        if self.command_notifiers < 1 {
            m.push("command notifier (controller)");
        }
        if self.analyzer_listeners < 1 {
            m.push("analyzer listener (analyzer)");
        }
        if self.progress_publishers < 1 {
            m.push("progress publisher (analyzer)");
        }
        m
    }
}

/// The plant's ports.
pub struct PlantPorts<const NX: usize, const NU: usize> {
    services: Services<NX, NU>,
    state: Publisher<Ipc, StateSample<NX, NU>, ()>,
    command: Subscriber<Ipc, Command<NX, NU>, ()>,
    to_controller: Notifier<Ipc>,
    to_analyzer: Notifier<Ipc>,
    from_controller: Listener<Ipc>,
    progress: Subscriber<Ipc, u64, ()>,
    from_analyzer: Listener<Ipc>,
}

impl<const NX: usize, const NU: usize> PlantPorts<NX, NU> {
    /// Open the plant's ports.
    pub fn open(node: &Node<Ipc>, run: &Run, limits: &Limits) -> Result<Self> {
        let services = Services::open(node, run, limits)?;
        Ok(Self {
            state: publisher(&services.state, "state")?,
            command: subscriber(&services.command, limits.link_buffer, "command")?,
            to_controller: notifier(&services.state_ev, "state event")?,
            to_analyzer: notifier(&services.analyzer_ev, "analyzer event")?,
            from_controller: listener(&services.command_ev, "command event")?,
            progress: subscriber(&services.progress, limits.analyzer_buffer, "progress")?,
            from_analyzer: listener(&services.report_ev, "report event")?,
            services,
        })
    }

    /// Who is connected.
    pub fn connections(&self) -> Connections {
        self.services.connections()
    }

    /// Drain the analyzer's `progress` (one per batch); returns the largest
    /// (the samples it has taken), if any came.
    pub fn analyzer_progress(&self) -> Result<Option<u64>> {
        let mut best = None;
        while let Some(a) = take(&self.progress, "progress")? {
            best = best.max(Some(a));
        }
        Ok(best)
    }

    /// Wait for the analyzer's batch notification.
    pub fn wait_analyzer(&self, timeout: Duration) -> Result<Wake> {
        wait_on(&self.from_analyzer, timeout, "report event")
    }

    /// Publish a sample (zero-copy); returns the readers it reached.
    pub fn publish(&self, s: &StateSample<NX, NU>) -> Result<usize> {
        publish(&self.state, *s, "state")
    }

    /// Wake the controller; returns the listeners reached (0: it is gone).
    pub fn notify_controller(&self) -> Result<usize> {
        notify(&self.to_controller, "state event")
    }

    /// Wake the analyzer; returns the listeners reached.
    pub fn notify_analyzer(&self) -> Result<usize> {
        notify(&self.to_analyzer, "analyzer event")
    }

    /// The next command, if one is queued.
    pub fn receive_command(&self) -> Result<Option<Command<NX, NU>>> {
        take(&self.command, "command")
    }

    /// Wait for the controller's notification, at most `timeout`: precise to
    /// the timer slack (the futex wait's timeout is an hrtimer, see
    /// [`super::futex_event`]), so realtime's bound needs no wait of its own.
    pub fn wait_command(&self, timeout: Duration) -> Result<Wake> {
        wait_on(&self.from_controller, timeout, "command event")
    }
}

/// The controller's ports.
pub struct ControllerPorts<const NX: usize, const NU: usize> {
    services: Services<NX, NU>,
    state: Subscriber<Ipc, StateSample<NX, NU>, ()>,
    command: Publisher<Ipc, Command<NX, NU>, ()>,
    to_plant: Notifier<Ipc>,
    from_plant: Listener<Ipc>,
}

impl<const NX: usize, const NU: usize> ControllerPorts<NX, NU> {
    /// Open the controller's ports.
    pub fn open(node: &Node<Ipc>, run: &Run, limits: &Limits) -> Result<Self> {
        let services = Services::open(node, run, limits)?;
        Ok(Self {
            state: subscriber(&services.state, limits.link_buffer, "state")?,
            command: publisher(&services.command, "command")?,
            to_plant: notifier(&services.command_ev, "command event")?,
            from_plant: listener(&services.state_ev, "state event")?,
            services,
        })
    }

    /// Who is connected.
    pub fn connections(&self) -> Connections {
        self.services.connections()
    }

    /// The next sample, if one is queued.
    pub fn receive_state(&self) -> Result<Option<StateSample<NX, NU>>> {
        take(&self.state, "state")
    }

    /// Publish a command (zero-copy); returns the readers it reached.
    pub fn publish(&self, c: &Command<NX, NU>) -> Result<usize> {
        publish(&self.command, *c, "command")
    }

    /// Wake the plant; returns the listeners reached (0: it is gone).
    pub fn notify_plant(&self) -> Result<usize> {
        notify(&self.to_plant, "command event")
    }

    /// Wait for the plant's notification.
    pub fn wait_state(&self, timeout: Duration) -> Result<Wake> {
        wait_on(&self.from_plant, timeout, "state event")
    }
}

/// The analyzer's ports.
pub struct AnalyzerPorts<const NX: usize, const NU: usize> {
    services: Services<NX, NU>,
    state: Subscriber<Ipc, StateSample<NX, NU>, ()>,
    command: Subscriber<Ipc, Command<NX, NU>, ()>,
    report: Publisher<Ipc, Report, ()>,
    progress: Publisher<Ipc, u64, ()>,
    report_ev: Notifier<Ipc>,
    from_plant: Listener<Ipc>,
}

impl<const NX: usize, const NU: usize> AnalyzerPorts<NX, NU> {
    /// Open the analyzer's ports.
    pub fn open(node: &Node<Ipc>, run: &Run, limits: &Limits) -> Result<Self> {
        let services = Services::open(node, run, limits)?;
        Ok(Self {
            state: subscriber(&services.state, limits.analyzer_buffer, "state")?,
            command: subscriber(&services.command, limits.analyzer_buffer, "command")?,
            report: publisher(&services.report, "report")?,
            progress: publisher(&services.progress, "progress")?,
            report_ev: notifier(&services.report_ev, "report event")?,
            from_plant: listener(&services.analyzer_ev, "analyzer event")?,
            services,
        })
    }

    /// Who is connected.
    pub fn connections(&self) -> Connections {
        self.services.connections()
    }

    /// The next sample, if one is queued.
    pub fn receive_state(&self) -> Result<Option<StateSample<NX, NU>>> {
        take(&self.state, "state")
    }

    /// The next command, if one is queued.
    pub fn receive_command(&self) -> Result<Option<Command<NX, NU>>> {
        take(&self.command, "command")
    }

    /// Publish a report (zero-copy) if a viewer is subscribed; returns the
    /// readers it reached (0, without a loan, when none is: the plant reads
    /// `progress`, and a report no one reads cost a loan and a send per tick).
    pub fn publish_report(&self, r: &Report) -> Result<usize> {
        if self
            .services
            .report
            .dynamic_config()
            .number_of_subscribers()
            == 0
        {
            return Ok(0);
        }
        publish(&self.report, *r, "report")
    }

    /// After a batch: publish the progress (`analyzed`, the samples taken so
    /// far) and wake its readers; returns the listeners reached.
    pub fn end_batch(&self, analyzed: u64) -> Result<usize> {
        publish(&self.progress, analyzed, "progress")?;
        notify(&self.report_ev, "report event")
    }

    /// Wait for the plant's batch notification.
    pub fn wait_batch(&self, timeout: Duration) -> Result<Wake> {
        wait_on(&self.from_plant, timeout, "analyzer event")
    }
}

/// A live viewer's port: the analyzer's per-tick [`Report`]s, which it
/// publishes only while a viewer is subscribed ([`AnalyzerPorts::publish_report`]).
pub struct ViewerPorts {
    reports: Subscriber<Ipc, Report, ()>,
}

impl ViewerPorts {
    /// Subscribe to `run`'s reports, keeping up to `buffer` unread ones (a
    /// full buffer drops the newest for this viewer only).
    pub fn open(node: &Node<Ipc>, run: &Run, limits: &Limits, buffer: usize) -> Result<Self> {
        let service = pubsub::<Report>(node, run, "report", limits.analyzer_buffer)?;
        Ok(Self {
            reports: subscriber(&service, buffer, "report")?,
        })
    }

    /// The next report, if one is queued.
    pub fn receive_report(&self) -> Result<Option<Report>> {
        take(&self.reports, "report")
    }
}

impl<const NX: usize, const NU: usize> PlantLink<NX, NU> for PlantPorts<NX, NU> {
    fn missing(&self) -> Vec<&'static str> {
        self.connections().missing_for_plant()
    }
    fn publish(&self, s: &StateSample<NX, NU>) -> Result<usize> {
        PlantPorts::publish(self, s)
    }
    fn notify_controller(&self) -> Result<usize> {
        PlantPorts::notify_controller(self)
    }
    fn notify_analyzer(&self) -> Result<usize> {
        PlantPorts::notify_analyzer(self)
    }
    fn receive_command(&self) -> Result<Option<Command<NX, NU>>> {
        PlantPorts::receive_command(self)
    }
    fn wait_command(&self, timeout: Duration) -> Result<Wake> {
        PlantPorts::wait_command(self, timeout)
    }
    fn analyzer_progress(&self) -> Result<Option<u64>> {
        PlantPorts::analyzer_progress(self)
    }
    fn wait_analyzer(&self, timeout: Duration) -> Result<Wake> {
        PlantPorts::wait_analyzer(self, timeout)
    }
}

impl<const NX: usize, const NU: usize> ControllerLink<NX, NU> for ControllerPorts<NX, NU> {
    fn receive_state(&self) -> Result<Option<StateSample<NX, NU>>> {
        ControllerPorts::receive_state(self)
    }
    fn publish(&self, c: &Command<NX, NU>) -> Result<usize> {
        ControllerPorts::publish(self, c)
    }
    fn notify_plant(&self) -> Result<usize> {
        ControllerPorts::notify_plant(self)
    }
    fn wait_state(&self, timeout: Duration) -> Result<Wake> {
        ControllerPorts::wait_state(self, timeout)
    }
}

impl<const NX: usize, const NU: usize> AnalyzerLink<NX, NU> for AnalyzerPorts<NX, NU> {
    fn receive_state(&self) -> Result<Option<StateSample<NX, NU>>> {
        AnalyzerPorts::receive_state(self)
    }
    fn receive_command(&self) -> Result<Option<Command<NX, NU>>> {
        AnalyzerPorts::receive_command(self)
    }
    fn publish_report(&self, r: &Report) -> Result<usize> {
        AnalyzerPorts::publish_report(self, r)
    }
    fn end_batch(&self, analyzed: u64) -> Result<usize> {
        AnalyzerPorts::end_batch(self, analyzed)
    }
    fn wait_batch(&self, timeout: Duration) -> Result<Wake> {
        AnalyzerPorts::wait_batch(self, timeout)
    }
}
