//! The run's ports, handshake and liveness over zenoh (`--transport zenoh`):
//! the plant on one host, the controller and the analyzer on another.
//!
//! | key (`refspread/<run>/...`) | writer | readers |
//! |---|---|---|
//! | `z/state` | plant | controller, analyzer |
//! | `z/command` | controller | plant, analyzer |
//! | `z/report` | analyzer, every tick while a viewer subscribes | optional live viewers |
//! | `z/progress` | analyzer, after each batch | plant (lockstep flow control) |
//! | `z/hello` | everyone | everyone |
//! | `alive/<role>/<pid>` | a liveliness token per process | everyone |
//!
//! Messages are the `#[repr(C)]` payloads of [`crate::wire`] as bytes (the
//! bytes iceoryx2 moves), reliable and in order per writer; the message is
//! its own wake-up (the `notify_*` calls only report whether the peer is
//! there). Each process's subscriptions deliver into one inbox per concern
//! (ports, handshake), which a wait blocks on; what it is not waiting for is
//! kept in order for the next receive. A peer is alive while its liveliness
//! token is seen: a process that ends, or whose link breaks, loses it (at
//! once when its socket closes; after zenoh's lease when the path is cut).
//!
//! Ordering across writers: the analyzer gets sample k from the plant and
//! command k-1 from the controller over two paths, so the command may come
//! second. Its ports hold sample k back until command k-1 has come (or the
//! sample says none will: `FALLBACK`/`MISSED`, or [`HOLD_MAX`] passed), so
//! it sees the order iceoryx2 gives it.

use super::handshake::{Handshake, HelloBus};
use super::link::{AnalyzerLink, ControllerLink, PlantLink, TransportArgs};
use super::plain::{Plain, bytes_of, from_bytes};
use super::ports::Wake;
use super::run::{Role, Run};
use super::zenoh_link::{ZenohConfig, ZenohPublisher, ZenohSession};
use super::{Result, TransportError, stop_requested};
use crate::wire::{Command, Hello, Report, StateSample, flags, monotonic_ns, phase, role};
use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn read<T: Plain>(b: &[u8]) -> Option<T> {
    from_bytes(b)
}

const STATE: u8 = 0;
const COMMAND: u8 = 1;
const PROGRESS: u8 = 2;
const HELLO: u8 = 3;

/// Longest a sample waits at the analyzer for the command before it.
pub const HOLD_MAX: Duration = Duration::from_millis(20);

/// Waits are cut into slices this long to see SIGINT/SIGTERM.
const STOP_CHECK: Duration = Duration::from_millis(20);

/// The handshake re-sends its Hello this often until the peers answered.
const HELLO_RECHECK: Duration = Duration::from_millis(100);

/// The processes whose liveliness tokens are seen: (role, pid).
type Alive = Arc<Mutex<Vec<(u32, u32)>>>;

/// Messages of one tag with their arrival time (`CLOCK_MONOTONIC` ns), oldest first.
type Queue = VecDeque<(u64, Vec<u8>)>;

/// One inbox of tagged messages and, per tag, what came but was not taken yet.
struct Mailbox {
    rx: Receiver<(u8, Vec<u8>)>,
    queues: RefCell<[Queue; 4]>,
    /// The commands filed so far (analyzer: see [`CommandOrder`]).
    order: RefCell<CommandOrder>,
    /// Size of a command message, when [`Self::order`] is kept (else 0).
    command_size: usize,
}

impl Mailbox {
    /// Subscribe to every `(key, tag)` into a new inbox.
    fn open(session: &ZenohSession, keys: &[(String, u8)]) -> Result<Mailbox> {
        let (tx, rx): (Sender<(u8, Vec<u8>)>, _) = channel();
        for (key, tag) in keys {
            session.subscribe_tagged(key, *tag, &tx)?;
        }
        Ok(Mailbox {
            rx,
            queues: RefCell::new(Default::default()),
            order: RefCell::new(CommandOrder::default()),
            command_size: 0,
        })
    }

    /// Keep [`Self::order`] of the commands (of `size` bytes) as they are filed.
    fn ordering_commands(mut self, size: usize) -> Mailbox {
        self.command_size = size;
        self
    }

    fn file(&self, (tag, bytes): (u8, Vec<u8>)) {
        if tag == COMMAND && self.command_size > 0 {
            self.order
                .borrow_mut()
                .saw_command(&bytes, self.command_size);
        }
        if let Some(q) = self.queues.borrow_mut().get_mut(tag as usize) {
            q.push_back((monotonic_ns(), bytes));
        }
    }

    /// Move what the inbox holds into the queues.
    fn drain(&self) {
        while let Ok(m) = self.rx.try_recv() {
            self.file(m);
        }
    }

    fn pop(&self, tag: u8) -> Option<Vec<u8>> {
        self.drain();
        self.queues.borrow_mut()[tag as usize]
            .pop_front()
            .map(|(_, b)| b)
    }

    /// Wait until `ready()` holds (checked after every message), at most
    /// `timeout`, re-checking at least every `recheck`.
    fn wait(&self, timeout: Duration, recheck: Duration, ready: impl Fn() -> bool) -> Result<Wake> {
        let deadline = Instant::now() + timeout;
        loop {
            if stop_requested() {
                return Err(TransportError::Terminated);
            }
            self.drain();
            if ready() {
                return Ok(Wake::Notified);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(Wake::Quiet);
            }
            if let Ok(m) = self.rx.recv_timeout(left.min(STOP_CHECK).min(recheck)) {
                self.file(m);
            }
        }
    }

    fn has(&self, tag: u8) -> bool {
        !self.queues.borrow()[tag as usize].is_empty()
    }
}

/// This process's zenoh session, its liveliness token and the peers' tokens.
pub struct ZenohEndpoint {
    session: Rc<ZenohSession>,
    run_id: String,
    alive: Alive,
    _token: zenoh::liveliness::LivelinessToken,
}

/// A port in use or an address this host does not have: one line, before zenoh tries.
fn check_listen(locator: &str) -> Result<()> {
    let addr = locator.trim_start_matches("tcp/");
    match std::net::TcpListener::bind(addr) {
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::AddrInUse => Err(TransportError::Refused(
            format!("--listen {locator}: the port is in use; choose another port"),
        )),
        Err(e) => Err(TransportError::Refused(format!(
            "--listen {locator}: cannot listen there: {e}"
        ))),
    }
}

impl ZenohEndpoint {
    /// Open the session with `t`'s locators, declare this process's
    /// liveliness token and follow the run's tokens.
    pub fn open(run: &Run, role: Role, t: &TransportArgs) -> Result<ZenohEndpoint> {
        for l in &t.listen {
            check_listen(l)?;
        }
        let session = Rc::new(ZenohSession::open(&ZenohConfig {
            listen: t.listen.clone(),
            connect: t.connect.clone(),
            shm: false,
        })?);
        let alive: Alive = Arc::default();
        let prefix = format!("refspread/{}/alive/", run.id());
        let seen = alive.clone();
        let strip = prefix.clone();
        session.watch_alive(&format!("{prefix}**"), move |key, present| {
            let Some((r, pid)) = key.strip_prefix(&strip).and_then(|k| k.split_once('/')) else {
                return;
            };
            let (Ok(r), Ok(pid)) = (r.parse::<u32>(), pid.parse::<u32>()) else {
                return;
            };
            let mut set = seen.lock().unwrap_or_else(|p| p.into_inner());
            set.retain(|&x| x != (r, pid));
            if present {
                set.push((r, pid));
            }
        })?;
        let token =
            session.declare_alive(&format!("{prefix}{}/{}", role.wire(), std::process::id()))?;
        Ok(ZenohEndpoint {
            session,
            run_id: run.id().to_owned(),
            alive,
            _token: token,
        })
    }

    fn key(&self, leaf: &str) -> String {
        format!("refspread/{}/z/{leaf}", self.run_id)
    }

    /// Is a process `pid` of `role` (a [`role`] constant) seen?
    pub fn alive(&self, role: u32, pid: u32) -> bool {
        self.alive
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .contains(&(role, pid))
    }

    /// How many processes of `role` are seen.
    fn count(alive: &Alive, role: u32) -> usize {
        alive
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .iter()
            .filter(|(r, _)| *r == role)
            .count()
    }

    /// The handshake over the `z/hello` key.
    pub fn handshake(&self, own: Hello, own_bundle: &str) -> Result<Handshake> {
        let bus = ZenohHellos {
            session: self.session.clone(),
            publisher: self.session.publisher(&self.key("hello"))?,
            inbox: Mailbox::open(&self.session, &[(self.key("hello"), HELLO)])?,
            alive: self.alive.clone(),
        };
        Ok(Handshake::over(
            Box::new(bus),
            &self.run_id,
            own,
            own_bundle,
        ))
    }

    /// The plant's ports; a `realtime` plant's samples are dropped rather
    /// than wait when the path is stuck ([`ZenohSession::dropping_publisher`]),
    /// a lockstep plant's are never lost.
    pub fn plant_ports<const NX: usize, const NU: usize>(
        &self,
        realtime: bool,
    ) -> Result<ZenohPlantPorts<NX, NU>> {
        let state = self.key("state");
        Ok(ZenohPlantPorts {
            inbox: Mailbox::open(
                &self.session,
                &[
                    (self.key("command"), COMMAND),
                    (self.key("progress"), PROGRESS),
                ],
            )?,
            state: if realtime {
                self.session.dropping_publisher(&state)?
            } else {
                self.session.publisher(&state)?
            },
            session: self.session.clone(),
            alive: self.alive.clone(),
            _payload: std::marker::PhantomData,
        })
    }

    /// The controller's ports.
    pub fn controller_ports<const NX: usize, const NU: usize>(
        &self,
    ) -> Result<ZenohControllerPorts<NX, NU>> {
        Ok(ZenohControllerPorts {
            inbox: Mailbox::open(&self.session, &[(self.key("state"), STATE)])?,
            command: self.session.publisher(&self.key("command"))?,
            session: self.session.clone(),
            alive: self.alive.clone(),
            _payload: std::marker::PhantomData,
        })
    }

    /// The analyzer's ports.
    pub fn analyzer_ports<const NX: usize, const NU: usize>(
        &self,
    ) -> Result<ZenohAnalyzerPorts<NX, NU>> {
        Ok(ZenohAnalyzerPorts {
            inbox: Mailbox::open(
                &self.session,
                &[(self.key("state"), STATE), (self.key("command"), COMMAND)],
            )?
            .ordering_commands(size_of::<Command<NX, NU>>()),
            report: self.session.watched_publisher(&self.key("report"))?,
            progress: self.session.publisher(&self.key("progress"))?,
            session: self.session.clone(),
            _payload: std::marker::PhantomData,
        })
    }
}

/// The handshake's messages over zenoh.
struct ZenohHellos {
    session: Rc<ZenohSession>,
    publisher: ZenohPublisher,
    inbox: Mailbox,
    alive: Alive,
}

impl HelloBus for ZenohHellos {
    fn send(&mut self, h: &Hello) -> Result<()> {
        self.session.put(&self.publisher, bytes_of(h))
    }

    fn receive(&mut self) -> Result<Option<Hello>> {
        while let Some(b) = self.inbox.pop(HELLO) {
            if let Some(h) = read::<Hello>(&b) {
                return Ok(Some(h));
            }
        }
        Ok(None)
    }

    fn wait(&mut self, timeout: Duration) -> Result<()> {
        let inbox = &self.inbox;
        inbox
            .wait(timeout, timeout, || inbox.has(HELLO))
            .map(|_| ())
    }

    fn alive(&self, role: u32, pid: u32) -> bool {
        self.alive
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .contains(&(role, pid))
    }

    fn recheck(&self) -> Duration {
        HELLO_RECHECK
    }

    fn lossy(&self) -> bool {
        true
    }
}

/// Take the next message of `tag` that decodes as a `T`.
fn take<T: Plain>(inbox: &Mailbox, tag: u8) -> Option<T> {
    while let Some(b) = inbox.pop(tag) {
        if let Some(v) = read::<T>(&b) {
            return Some(v);
        }
    }
    None
}

/// The plant's ports over zenoh.
pub struct ZenohPlantPorts<const NX: usize, const NU: usize> {
    session: Rc<ZenohSession>,
    state: ZenohPublisher,
    inbox: Mailbox,
    alive: Alive,
    _payload: std::marker::PhantomData<Command<NX, NU>>,
}

impl<const NX: usize, const NU: usize> PlantLink<NX, NU> for ZenohPlantPorts<NX, NU> {
    fn missing(&self) -> Vec<&'static str> {
        if self.state.matched().unwrap_or(false) {
            vec![]
        } else {
            vec!["state subscribers (controller + analyzer)"]
        }
    }

    fn publish(&self, s: &StateSample<NX, NU>) -> Result<usize> {
        self.session.put(&self.state, bytes_of(s))?;
        Ok(ZenohEndpoint::count(&self.alive, role::CONTROLLER)
            + ZenohEndpoint::count(&self.alive, role::ANALYZER))
    }

    fn notify_controller(&self) -> Result<usize> {
        Ok(ZenohEndpoint::count(&self.alive, role::CONTROLLER))
    }

    fn notify_analyzer(&self) -> Result<usize> {
        Ok(ZenohEndpoint::count(&self.alive, role::ANALYZER))
    }

    fn receive_command(&self) -> Result<Option<Command<NX, NU>>> {
        Ok(take(&self.inbox, COMMAND))
    }

    fn wait_command(&self, timeout: Duration) -> Result<Wake> {
        self.inbox
            .wait(timeout, timeout, || self.inbox.has(COMMAND))
    }

    fn analyzer_progress(&self) -> Result<Option<u64>> {
        let mut best = None;
        while let Some(a) = take::<u64>(&self.inbox, PROGRESS) {
            best = best.max(Some(a));
        }
        Ok(best)
    }

    fn wait_analyzer(&self, timeout: Duration) -> Result<Wake> {
        self.inbox
            .wait(timeout, timeout, || self.inbox.has(PROGRESS))
    }
}

/// The controller's ports over zenoh.
pub struct ZenohControllerPorts<const NX: usize, const NU: usize> {
    session: Rc<ZenohSession>,
    command: ZenohPublisher,
    inbox: Mailbox,
    alive: Alive,
    _payload: std::marker::PhantomData<Command<NX, NU>>,
}

impl<const NX: usize, const NU: usize> ControllerLink<NX, NU> for ZenohControllerPorts<NX, NU> {
    fn receive_state(&self) -> Result<Option<StateSample<NX, NU>>> {
        Ok(take(&self.inbox, STATE))
    }

    fn publish(&self, c: &Command<NX, NU>) -> Result<usize> {
        self.session.put(&self.command, bytes_of(c))?;
        Ok(ZenohEndpoint::count(&self.alive, role::PLANT)
            + ZenohEndpoint::count(&self.alive, role::ANALYZER))
    }

    fn notify_plant(&self) -> Result<usize> {
        Ok(ZenohEndpoint::count(&self.alive, role::PLANT))
    }

    fn wait_state(&self, timeout: Duration) -> Result<Wake> {
        self.inbox.wait(timeout, timeout, || self.inbox.has(STATE))
    }
}

/// The commands the analyzer's inbox has taken: episode markers and the
/// last tick since the last marker, so that a sample can tell whether the
/// command before it has come.
#[derive(Debug, Default, Clone, Copy)]
struct CommandOrder {
    /// The episode of the first sample seen (a restarted analyzer joins mid-run).
    first_episode: Option<u32>,
    /// Episode markers seen.
    markers: u32,
    /// Tick of the last command since the last marker.
    last_tick: Option<u64>,
}

// `saw_command` reads these two fields from the bytes of any `Command<NX, NU>`.
const _: () = assert!(
    std::mem::offset_of!(Command<1, 1>, phase) == 4
        && std::mem::offset_of!(Command<1, 1>, tick) == 8
);

impl CommandOrder {
    fn saw_command(&mut self, c: &[u8], nx_nu_size: usize) {
        if c.len() != nx_nu_size {
            return;
        }
        // phase (u32 at offset 4) and tick (u64 at offset 8) of a Command.
        let phase = u32::from_ne_bytes(c[4..8].try_into().expect("4 bytes"));
        let tick = u64::from_ne_bytes(c[8..16].try_into().expect("8 bytes"));
        if phase == phase::EPISODE_END {
            self.markers += 1;
            self.last_tick = None;
        } else {
            self.last_tick = Some(self.last_tick.map_or(tick, |t| t.max(tick)));
        }
    }

    /// Has the command for the tick before `s` come (or will none come)?
    fn ready<const NX: usize, const NU: usize>(&mut self, s: &StateSample<NX, NU>) -> bool {
        let first = *self.first_episode.get_or_insert(s.episode.max(1));
        if s.tick == 0 || s.flags & (flags::FALLBACK | flags::MISSED) != 0 {
            return true;
        }
        let cmd_episode = first + self.markers;
        let episode = s.episode.max(1);
        cmd_episode > episode
            || (cmd_episode == episode && self.last_tick.is_some_and(|t| t + 1 >= s.tick))
    }
}

/// The analyzer's ports over zenoh.
pub struct ZenohAnalyzerPorts<const NX: usize, const NU: usize> {
    session: Rc<ZenohSession>,
    report: ZenohPublisher,
    progress: ZenohPublisher,
    inbox: Mailbox,
    _payload: std::marker::PhantomData<Command<NX, NU>>,
}

impl<const NX: usize, const NU: usize> ZenohAnalyzerPorts<NX, NU> {
    /// Is the oldest sample ready to be taken: its command came, or it has
    /// waited [`HOLD_MAX`]?
    fn sample_ready(&self) -> bool {
        self.inbox.drain();
        let queues = self.inbox.queues.borrow();
        let Some((arrived, b)) = queues[STATE as usize].front() else {
            return false;
        };
        let Some(s) = read::<StateSample<NX, NU>>(b) else {
            return true;
        };
        self.inbox.order.borrow_mut().ready(&s)
            || monotonic_ns().saturating_sub(*arrived) >= HOLD_MAX.as_nanos() as u64
    }
}

impl<const NX: usize, const NU: usize> AnalyzerLink<NX, NU> for ZenohAnalyzerPorts<NX, NU> {
    fn receive_state(&self) -> Result<Option<StateSample<NX, NU>>> {
        if !self.sample_ready() {
            return Ok(None);
        }
        Ok(take(&self.inbox, STATE))
    }

    fn receive_command(&self) -> Result<Option<Command<NX, NU>>> {
        Ok(take(&self.inbox, COMMAND))
    }

    fn publish_report(&self, r: &Report) -> Result<usize> {
        // As over iceoryx2: a report goes out only while a viewer is there.
        if !self.report.has_readers() {
            return Ok(0);
        }
        self.session.put(&self.report, bytes_of(r))?;
        Ok(1)
    }

    fn end_batch(&self, analyzed: u64) -> Result<usize> {
        self.session.put(&self.progress, bytes_of(&analyzed))?;
        Ok(1)
    }

    fn wait_batch(&self, timeout: Duration) -> Result<Wake> {
        // Re-check every 2 ms while a sample is held back for its command.
        self.inbox.wait(timeout, Duration::from_millis(2), || {
            self.sample_ready() || self.inbox.has(COMMAND)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn command(phase: u32, tick: u64) -> Vec<u8> {
        bytes_of(&Command::<8, 3>::zero(phase, tick, 0)).to_vec()
    }

    fn sample(episode: u32, tick: u64, flags: u32) -> StateSample<8, 3> {
        StateSample {
            episode,
            flags,
            ..StateSample::blank(tick)
        }
    }

    #[test]
    fn a_sample_waits_for_the_command_before_it_in_its_episode_unless_none_will_come() {
        let size = size_of::<Command<8, 3>>();
        let mut o = CommandOrder::default();
        assert!(o.ready(&sample(1, 0, 0)), "tick 0 follows no command");
        assert!(!o.ready(&sample(1, 1, 0)), "command 0 has not come");
        o.saw_command(&command(phase::MEASURABLE, 0), size);
        assert!(o.ready(&sample(1, 1, 0)));
        assert!(!o.ready(&sample(1, 2, 0)));
        assert!(
            o.ready(&sample(1, 2, flags::FALLBACK)),
            "no command was applied"
        );
        assert!(o.ready(&sample(1, 2, flags::MISSED)));
        // A command of another size (another build) is not one.
        o.saw_command(&command(phase::MEASURABLE, 1)[..size - 8], size);
        assert!(!o.ready(&sample(1, 2, 0)));
        // The episode marker: episode 2's samples wait for episode 2's commands.
        o.saw_command(&command(phase::MEASURABLE, 1), size);
        assert!(
            !o.ready(&sample(2, 1, 0)),
            "episode 1's command 1 is not episode 2's"
        );
        o.saw_command(&command(phase::EPISODE_END, 1), size);
        assert!(
            o.ready(&sample(1, 5, 0)),
            "episode 1 is over on the command stream"
        );
        assert!(!o.ready(&sample(2, 1, 0)));
        o.saw_command(&command(phase::MEASURABLE, 0), size);
        assert!(o.ready(&sample(2, 1, 0)));
    }

    #[test]
    fn an_analyzer_that_joins_mid_run_counts_episodes_from_its_first_sample() {
        let size = size_of::<Command<8, 3>>();
        let mut o = CommandOrder::default();
        assert!(!o.ready(&sample(7, 40, 0)));
        o.saw_command(&command(phase::MEASURABLE, 39), size);
        assert!(o.ready(&sample(7, 40, 0)));
    }
}
