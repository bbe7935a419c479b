//! The launcher's children: started with a parent-death signal, each reaped
//! by its own waiter thread, stopped (SIGTERM, then SIGKILL after a grace
//! period) when one fails, on Ctrl-C, or when the guard is dropped; the
//! run's iceoryx2 files are removed once all are gone. No orphans, no stale
//! shared memory.
//!
//! Signals go through a pidfd taken at spawn, never through the pid: a
//! waiter thread reaps its child as soon as it exits, before the launcher's
//! loop hears of it, and from then on the pid may name another process.

use refspread::transport::{Role, mark_stopping, remove_run_files, stop_requested};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::process::{Command, ExitStatus};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How a child ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ended {
    /// Which process.
    pub role: Role,
    /// Its process id.
    pub pid: i32,
    /// Its exit code, or `128 + signal`.
    pub code: i32,
}

/// What the launcher does when the controller or the analyzer dies while
/// the plant runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Restart {
    /// A death is a failure that stops the run (the latency study's ring and
    /// the soak measure a healthy pipeline: a death there is a finding, not a
    /// fault to mask).
    Never,
    /// Log it and carry on without the process: the plant runs on
    /// feedforward for a dead controller, no science for a dead analyzer
    /// (`run --no-restart`).
    CarryOn,
    /// Restart it, at most this many times per role (`run --max-restarts`).
    UpTo(u32),
}

/// A restart the launcher made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Restarted {
    /// Which process.
    pub role: Role,
    /// The pid that died.
    pub died: i32,
    /// Its exit code, or `128 + signal`.
    pub code: i32,
    /// The new process's pid.
    pub pid: i32,
}

fn describe(code: i32) -> String {
    if code > 128 {
        format!("killed by signal {}", code - 128)
    } else {
        format!("exit code {code}")
    }
}

fn code_of(s: ExitStatus) -> i32 {
    s.code().unwrap_or_else(|| 128 + s.signal().unwrap_or(0))
}

/// A pidfd (pidfd_open(2)) of a child, opened before its waiter thread can
/// reap it: it names that process only, also after its pid is reused.
struct Pidfd(OwnedFd);

impl Pidfd {
    fn open(pid: i32) -> std::io::Result<Self> {
        // SAFETY: pidfd_open reads only its two integer arguments.
        let fd = unsafe { libc::syscall(libc::SYS_pidfd_open, pid, 0) };
        if fd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: a new descriptor that nothing else owns.
        Ok(Self(unsafe { OwnedFd::from_raw_fd(fd as i32) }))
    }

    /// Send `sig`; a process that has exited (reaped or not) gets nothing.
    fn signal(&self, sig: i32) {
        // SAFETY: pidfd_send_signal reads only its arguments; `info` is null.
        unsafe {
            libc::syscall(
                libc::SYS_pidfd_send_signal,
                self.0.as_raw_fd(),
                sig,
                std::ptr::null::<libc::siginfo_t>(),
                0u32,
            )
        };
    }

    /// Whether the process has not exited yet (a pidfd polls readable once it has).
    fn alive(&self) -> bool {
        let mut p = libc::pollfd {
            fd: self.0.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd, no waiting.
        unsafe { libc::poll(&mut p, 1, 0) == 0 }
    }
}

/// Running children of one run.
pub struct Children {
    run_id: String,
    pids: Vec<(Role, i32)>,
    pidfds: Vec<(i32, Pidfd)>,
    commands: Vec<(Role, Box<dyn Fn() -> Command + Send>)>,
    /// Restarts made so far.
    pub restarts: Vec<Restarted>,
    waiters: Vec<JoinHandle<()>>,
    rx: mpsc::Receiver<Ended>,
    tx: mpsc::Sender<Ended>,
    ended: Vec<Ended>,
    /// Grace period between SIGTERM and SIGKILL.
    pub grace: Duration,
}

/// What [`Children::wait`] saw.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Waited {
    /// Every child exited with code 0.
    AllOk,
    /// This child failed first (the others were stopped).
    Failed(Ended, Vec<Ended>),
    /// SIGINT/SIGTERM reached the launcher (the children were stopped).
    Interrupted(Vec<Ended>),
}

impl Children {
    /// No children yet.
    pub fn new(run_id: &str) -> Self {
        let (tx, rx) = mpsc::channel();
        Self {
            run_id: run_id.to_owned(),
            pids: vec![],
            pidfds: vec![],
            commands: vec![],
            restarts: vec![],
            waiters: vec![],
            rx,
            tx,
            ended: vec![],
            grace: Duration::from_secs(3),
        }
    }

    /// Start `make()` as `role`, and again with `make()` for a restart.
    pub fn spawn_role(
        &mut self,
        role: Role,
        make: Box<dyn Fn() -> Command + Send>,
    ) -> std::io::Result<i32> {
        let pid = self.spawn(role, make())?;
        self.commands.push((role, make));
        Ok(pid)
    }

    /// Start `cmd` as `role`. The child gets SIGTERM if the launcher dies.
    pub fn spawn(&mut self, role: Role, mut cmd: Command) -> std::io::Result<i32> {
        // SAFETY: prctl is async-signal-safe and touches no memory of the parent.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(
                    libc::PR_SET_PDEATHSIG,
                    libc::SIGTERM as libc::c_ulong,
                    0,
                    0,
                    0,
                );
                Ok(())
            });
        }
        let mut child = cmd.spawn()?;
        let pid = child.id() as i32;
        let pidfd = match Pidfd::open(pid) {
            Ok(fd) => fd,
            Err(e) => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(e);
            }
        };
        self.pids.push((role, pid));
        self.pidfds.push((pid, pidfd));
        let tx = self.tx.clone();
        self.waiters.push(std::thread::spawn(move || {
            let code = child.wait().map(code_of).unwrap_or(-1);
            let _ = tx.send(Ended { role, pid, code });
        }));
        Ok(pid)
    }

    /// Every child started so far, with its pid (also those that ended).
    pub fn pids(&self) -> &[(Role, i32)] {
        &self.pids
    }

    fn running(&self) -> Vec<(Role, i32)> {
        self.pids
            .iter()
            .copied()
            .filter(|(_, p)| !self.ended.iter().any(|e| e.pid == *p))
            .collect()
    }

    fn plant_running(&self) -> bool {
        self.running()
            .iter()
            .any(|&(r, p)| r == Role::Plant && self.pidfd(p).is_some_and(Pidfd::alive))
    }

    fn pidfd(&self, pid: i32) -> Option<&Pidfd> {
        self.pidfds
            .iter()
            .find(|(p, _)| *p == pid)
            .map(|(_, fd)| fd)
    }

    /// The controller or the analyzer ended badly while the plant runs:
    /// restart it if allowed; true if the run goes on.
    fn survive(&mut self, e: Ended, policy: Restart) -> bool {
        // A death (a signal other than our SIGTERM, which exits 130, or a
        // panic), not a deliberate failure such as a refused Bundle (2) or a
        // handshake timeout (1).
        let died = (e.code > 128 && e.code != 130) || e.code == 101;
        if policy == Restart::Never
            || e.role == Role::Plant
            || !died
            || stop_requested()
            || !self.plant_running()
        {
            return false;
        }
        let id = self.run_id.clone();
        let done = self.restarts.iter().filter(|r| r.role == e.role).count() as u32;
        if let Restart::UpTo(max) = policy
            && done < max
        {
            let Some(make) = self
                .commands
                .iter()
                .find(|(r, _)| *r == e.role)
                .map(|c| c.1())
            else {
                return false;
            };
            match self.spawn(e.role, make) {
                Ok(pid) => {
                    refspread::say!(
                        "refspread run {id}: the {} (pid {}) died ({}); restarted it as pid {pid} (restart {} of at most {})",
                        e.role,
                        e.pid,
                        describe(e.code),
                        done + 1,
                        max
                    );
                    self.restarts.push(Restarted {
                        role: e.role,
                        died: e.pid,
                        code: e.code,
                        pid,
                    });
                }
                Err(err) => refspread::say!(
                    "refspread run {id}: the {} (pid {}) died ({}) and could not be restarted: {err}; the plant carries on without it",
                    e.role,
                    e.pid,
                    describe(e.code)
                ),
            }
        } else {
            refspread::say!(
                "refspread run {id}: the {} (pid {}) died ({}); not restarted ({}); the plant carries on without it",
                e.role,
                e.pid,
                describe(e.code),
                if policy == Restart::CarryOn {
                    "--no-restart"
                } else {
                    "--max-restarts reached"
                }
            );
        }
        true
    }

    fn signal(&self, sig: i32, only: Option<Role>) {
        for (role, pid) in self.running() {
            if only.is_none_or(|r| r == role)
                && let Some(fd) = self.pidfd(pid)
            {
                fd.signal(sig);
            }
        }
    }

    /// Collect exits until `done()` or the deadline.
    fn collect_until(&mut self, deadline: Instant, done: impl Fn(&Self) -> bool) {
        while !done(self) {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            if let Ok(e) = self.rx.recv_timeout(left) {
                self.ended.push(e);
            }
        }
    }

    /// Stop whatever still runs: SIGTERM to the plant first (it paces the
    /// run; the others then see a clean end), then to the rest; SIGKILL what
    /// is left after the grace period.
    pub fn stop_all(&mut self) {
        if self.running().is_empty() {
            return;
        }
        let deadline = Instant::now() + self.grace;
        self.signal(libc::SIGTERM, Some(Role::Plant));
        self.collect_until(deadline, |c| {
            !c.running().iter().any(|(r, _)| *r == Role::Plant)
        });
        self.signal(libc::SIGTERM, None);
        self.collect_until(deadline, |c| c.running().is_empty());
        if !self.running().is_empty() {
            self.signal(libc::SIGKILL, None);
            self.collect_until(Instant::now() + Duration::from_secs(5), |c| {
                c.running().is_empty()
            });
        }
    }

    /// Wait for every child. The death of the controller or the analyzer
    /// while the plant runs is survived (`policy`); any other failure, or
    /// a Ctrl-C, stops the others.
    pub fn wait(&mut self, policy: Restart) -> Waited {
        let mut plant_done: Option<Instant> = None;
        while !self.running().is_empty() {
            match self.rx.recv_timeout(Duration::from_millis(100)) {
                Ok(e) => {
                    self.ended.push(e);
                    if e.role == Role::Plant && e.code == 0 {
                        plant_done = Some(Instant::now());
                    }
                    if e.code != 0 {
                        if self.survive(e, policy) {
                            continue;
                        }
                        if plant_done.is_some() && self.restarts.iter().any(|r| r.pid == e.pid) {
                            // A restart that came too late to join the run.
                            refspread::say!(
                                "refspread run {}: the restarted {} (pid {}) ended with {} after the plant had finished; ignored",
                                self.run_id,
                                e.role,
                                e.pid,
                                describe(e.code)
                            );
                            continue;
                        }
                        self.stop_all();
                        if stop_requested() {
                            // Ctrl-C in a terminal reaches every process at once.
                            return Waited::Interrupted(self.ended.clone());
                        }
                        // The plant's failure is the cause when it failed too.
                        let first = self
                            .ended
                            .iter()
                            .copied()
                            .find(|x| x.role == Role::Plant && x.code != 0)
                            .unwrap_or(e);
                        return Waited::Failed(first, self.ended.clone());
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    if stop_requested() {
                        // A stop request reaches every child, as Ctrl-C in a
                        // terminal does. The mark comes first: a controller or
                        // analyzer that finds the plant gone before its own
                        // SIGTERM (the launcher may be preempted between the
                        // signals) then reports the stop, not a dead plant.
                        if let Err(e) = mark_stopping(&self.run_id) {
                            refspread::say!(
                                "refspread run {}: could not mark the run as stopping: {e}",
                                self.run_id
                            );
                        }
                        self.signal(libc::SIGTERM, None);
                        self.stop_all();
                        return Waited::Interrupted(self.ended.clone());
                    }
                    if plant_done.is_some_and(|t| t.elapsed() > self.grace) {
                        // A restarted process still waiting for a plant that is done.
                        for (role, pid) in self.running() {
                            if self.restarts.iter().any(|r| r.pid == pid) {
                                if let Some(fd) = self.pidfd(pid) {
                                    fd.signal(libc::SIGTERM);
                                }
                                refspread::say!(
                                    "refspread run {}: stopping the restarted {role} (pid {pid}): the plant has finished",
                                    self.run_id
                                );
                            }
                        }
                        plant_done = None;
                    }
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
        }
        Waited::AllOk
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        self.stop_all();
        for w in self.waiters.drain(..) {
            let _ = w.join();
        }
        remove_run_files(&self.run_id);
    }
}
