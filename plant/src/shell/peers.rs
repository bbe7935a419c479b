//! Watching the peers: a dead controller or analyzer is noticed and said
//! in one line, a restarted one is taken back (docs/reliability.md).

use super::report::Fault;
use super::tick::Loop;
use refspread::transport::{Result, Role};
use refspread::wire::{hello_state, monotonic_ns, role};

/// Realtime: a live controller whose commands have not come for this many
/// ticks is silent (a cut path: no socket closes, and zenoh declares the
/// peer gone only after its lease, 10 s). The plant then stops holding the
/// last command's feedback, computed from a state that many periods old,
/// and runs on the extended feedforward (flag `FALLBACK`) until a command
/// comes again, as for a dead controller (docs/reliability.md).
pub(super) const SILENT_TICKS: u64 = 10;

impl<const NX: usize, const NU: usize> Loop<'_, NX, NU> {
    pub(super) fn fault(&mut self, event: &str, pid: u32, tick: u64) {
        self.faults.push(Fault {
            event: event.into(),
            pid,
            episode: self.episode,
            tick,
            at_ns: monotonic_ns(),
            command_sent_ns: None,
        });
    }

    /// [`Self::fault`], said in one line: `who (pid P) happened at episode E
    /// tick K` and what the plant does about it.
    pub(super) fn fault_said(
        &mut self,
        event: &str,
        pid: u32,
        k: u64,
        who: &str,
        happened: &str,
        then: &str,
    ) {
        self.fault(event, pid, k);
        refspread::say!(
            "plant: run {}: {who} (pid {pid}) {happened} at episode {} tick {k}{then}",
            self.run.id(),
            self.episode
        );
    }

    /// Is the controller (pid) gone? Cheap (iceoryx2: `kill(pid, 0)` +
    /// /proc, a few microseconds; no node-registry walk on the tick path;
    /// zenoh: its liveliness token).
    pub(super) fn controller_dead(&self, pid: u32) -> bool {
        !self.endpoint.alive(self.run, Role::Controller, pid)
    }

    /// Is the analyzer (pid) still there? As cheap as [`Self::controller_dead`].
    pub(super) fn analyzer_alive(&self, pid: u32) -> bool {
        self.endpoint.alive(self.run, Role::Analyzer, pid)
    }

    /// While a peer is missing: take the Hellos of restarted peers.
    pub(super) fn watch_for_peers(&mut self, k: u64) -> Result<()> {
        if self.controller.is_some() && self.analyzer.is_some() {
            return Ok(());
        }
        for h in self.hs.newcomers()? {
            if h.state != hello_state::READY || !self.hs.alive(h.role, h.pid) {
                continue;
            }
            if h.role == role::CONTROLLER && self.controller.is_none() {
                self.controller = Some(h.pid);
                self.resume_pending = true;
                self.fault_said(
                    "controller_rejoined",
                    h.pid,
                    k,
                    "a controller",
                    "joined",
                    "; closed-loop control resumes with its first command",
                );
            } else if h.role == role::ANALYZER && self.analyzer.is_none() {
                self.analyzer = Some(h.pid);
                self.fault_said("analyzer_rejoined", h.pid, k, "an analyzer", "joined", "");
            }
        }
        Ok(())
    }

    /// Realtime: tick `k` passed without its command. After
    /// [`SILENT_TICKS`] ticks without a command the controller is silent:
    /// event `controller_silent`, feedforward from this tick on, and its
    /// next command resumes closed loop (`closed_loop_resumed`).
    pub(super) fn command_missed(&mut self, k: u64) {
        let Some(pid) = self.controller else {
            return;
        };
        let since = self.last_applied.map_or(k + 1, |l| k - l);
        if self.resume_pending || since < SILENT_TICKS {
            return;
        }
        self.resume_pending = true;
        self.fault_said(
            "controller_silent",
            pid,
            k,
            "the controller",
            &format!("sent no command for {since} ticks"),
            "; running on the extended feedforward (flag FALLBACK) until its next command",
        );
    }

    pub(super) fn controller_died(&mut self, pid: u32, k: u64) {
        self.controller = None;
        self.resume_pending = false;
        self.fault_said(
            "controller_died",
            pid,
            k,
            "the controller",
            "died",
            "; running on the extended feedforward (flag FALLBACK) until a controller rejoins",
        );
    }

    pub(super) fn analyzer_died(&mut self, pid: u32, k: u64) {
        self.analyzer = None;
        // A restarted analyzer counts its progress from zero: stop pacing on it.
        self.flow = false;
        self.fault_said(
            "analyzer_died",
            pid,
            k,
            "the analyzer",
            "died",
            "; carrying on without it",
        );
    }
}
