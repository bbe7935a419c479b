//! The launcher's children: started with a parent-death signal, each reaped
//! by its own waiter thread, stopped (SIGTERM, then SIGKILL after a grace
//! period) when one fails, on Ctrl-C, or when the guard is dropped; the
//! run's iceoryx2 files are removed once all are gone. No orphans, no stale
//! shared memory.

use refspread::transport::{Role, remove_run_files, stop_requested};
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
    /// Its exit code, or `128 + signal`.
    pub code: i32,
}

fn code_of(s: ExitStatus) -> i32 {
    s.code().unwrap_or_else(|| 128 + s.signal().unwrap_or(0))
}

/// Running children of one run.
pub struct Children {
    run_id: String,
    pids: Vec<(Role, i32)>,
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
            waiters: vec![],
            rx,
            tx,
            ended: vec![],
            grace: Duration::from_secs(3),
        }
    }

    /// Start `cmd` as `role`. The child gets SIGTERM if the launcher dies.
    pub fn spawn(&mut self, role: Role, mut cmd: Command) -> std::io::Result<()> {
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
        self.pids.push((role, pid));
        let tx = self.tx.clone();
        self.waiters.push(std::thread::spawn(move || {
            let code = child.wait().map(code_of).unwrap_or(-1);
            let _ = tx.send(Ended { role, code });
        }));
        Ok(())
    }

    /// Every child started so far, with its pid (also those that ended).
    pub fn pids(&self) -> &[(Role, i32)] {
        &self.pids
    }

    fn running(&self) -> Vec<(Role, i32)> {
        self.pids
            .iter()
            .copied()
            .filter(|(r, _)| !self.ended.iter().any(|e| e.role == *r))
            .collect()
    }

    fn signal(&self, sig: i32, only: Option<Role>) {
        for (role, pid) in self.running() {
            if only.is_none_or(|r| r == role) {
                // SAFETY: kill has no memory effects; the pid is our unreaped child.
                unsafe { libc::kill(pid, sig) };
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

    /// Wait for every child; the first failure or a Ctrl-C stops the others.
    pub fn wait(&mut self) -> Waited {
        while !self.running().is_empty() {
            match self.rx.recv_timeout(Duration::from_millis(100)) {
                Ok(e) => {
                    self.ended.push(e);
                    if e.code != 0 {
                        self.stop_all();
                        if stop_requested() {
                            // Ctrl-C in a terminal reaches every process at once.
                            return Waited::Interrupted(self.ended.clone());
                        }
                        return Waited::Failed(e, self.ended.clone());
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    if stop_requested() {
                        self.stop_all();
                        return Waited::Interrupted(self.ended.clone());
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
