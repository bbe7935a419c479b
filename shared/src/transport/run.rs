//! One run: its id, its own iceoryx2 world (prefix and root path), service
//! names, nodes, peer liveness and the removal of its files.

use super::service::Ipc;
use super::{Result, TransportError, stop_requested};
use crate::wire::role;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use std::path::PathBuf;

/// Where runs keep their iceoryx2 files (`<ROOT>/<run-id>`).
pub const RUN_ROOT: &str = "/tmp/refspread";
/// Where iceoryx2 keeps shared memory.
pub const SHM_DIR: &str = "/dev/shm";
/// Longest accepted run id.
pub const MAX_RUN_ID_LEN: usize = 64;

/// A process of the pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// Integrates the hybrid system, paces the run.
    Plant,
    /// Answers every sample with a command.
    Controller,
    /// Runs the local model and measures latencies.
    Analyzer,
}

impl Role {
    /// All roles.
    pub const ALL: [Role; 3] = [Role::Plant, Role::Controller, Role::Analyzer];

    /// The role's name, also its iceoryx2 node name.
    pub fn name(self) -> &'static str {
        role::name(self.wire())
    }

    /// The [`role`] constant.
    pub fn wire(self) -> u32 {
        match self {
            Role::Plant => role::PLANT,
            Role::Controller => role::CONTROLLER,
            Role::Analyzer => role::ANALYZER,
        }
    }

    /// From a [`role`] constant.
    pub fn from_wire(v: u32) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.wire() == v)
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What [`Run::peer`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeerState {
    /// A node of that role is alive (process id).
    Alive(i32),
    /// Only a dead node of that role exists (process id).
    Dead(i32),
    /// No node of that role.
    Absent,
}

/// A node of the run, as listed by iceoryx2.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// The node's name (the role's name for pipeline processes).
    pub name: String,
    /// Its process id (0 if its details are unreadable).
    pub pid: i32,
    /// False when the process died without cleaning up.
    pub alive: bool,
}

/// One run of the pipeline, isolated from every other by its own iceoryx2
/// configuration: every file starts with the prefix `rs.<run-id>.` and lives
/// under `/tmp/refspread/<run-id>` or in `/dev/shm`, so a run's files can
/// always be found and removed ([`remove_run_files`]), and `Node::list`
/// shows only this run's nodes.
pub struct Run {
    id: String,
    config: Config,
}

/// Accept `[A-Za-z0-9_-]{1,64}`: a file-name-safe id whose prefix `rs.<id>.`
/// is never a prefix of another run's (the dot cannot occur in an id).
pub fn validate_run_id(id: &str) -> Result<()> {
    let ok = !id.is_empty()
        && id.len() <= MAX_RUN_ID_LEN
        && id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(TransportError::Refused(format!(
            "run id {id:?} is not valid: use 1 to {MAX_RUN_ID_LEN} letters, digits, '_' or '-'"
        )))
    }
}

/// The iceoryx2 file prefix of run `id`.
pub fn run_prefix(id: &str) -> String {
    format!("rs.{id}.")
}

/// The iceoryx2 root directory of run `id`.
pub fn run_root(id: &str) -> PathBuf {
    PathBuf::from(RUN_ROOT).join(id)
}

/// Remove every iceoryx2 file of run `id` (its root directory and its shared
/// memory); returns how many entries went. Safe to call at any time after
/// the run's processes are gone; idempotent.
pub fn remove_run_files(id: &str) -> usize {
    if validate_run_id(id).is_err() {
        return 0;
    }
    let mut removed = 0;
    let root = run_root(id);
    if root.exists() && std::fs::remove_dir_all(&root).is_ok() {
        removed += 1;
    }
    let prefix = run_prefix(id);
    if let Ok(dir) = std::fs::read_dir(SHM_DIR) {
        for e in dir.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix)
                && std::fs::remove_file(e.path()).is_ok()
            {
                removed += 1;
            }
        }
    }
    removed
}

/// The file in a run's root that says its launcher is stopping it.
const STOPPING: &str = "stopping";

/// Tell run `id`'s processes that the launcher stops them (it was sent
/// SIGINT/SIGTERM). Written before the first process is signalled: a
/// process that then finds a peer gone ([`Run::stopping`]) knows the stop
/// took it, even when its own signal has not come yet (the launcher signals
/// one process after another, and may be preempted in between).
pub fn mark_stopping(id: &str) -> std::io::Result<()> {
    let root = run_root(id);
    std::fs::create_dir_all(&root)?;
    std::fs::write(root.join(STOPPING), b"")
}

/// The run's files that exist now (for tests and diagnostics).
pub fn run_files(id: &str) -> Vec<PathBuf> {
    let mut out = vec![];
    let root = run_root(id);
    if root.exists() {
        out.push(root);
    }
    let prefix = run_prefix(id);
    if let Ok(dir) = std::fs::read_dir(SHM_DIR) {
        for e in dir.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                out.push(e.path());
            }
        }
    }
    out
}

impl Run {
    /// The run `id` (validated with [`validate_run_id`]).
    pub fn new(id: &str) -> Result<Run> {
        validate_run_id(id)?;
        let mut config = Config::default();
        config.global.prefix = FileName::new(run_prefix(id).as_bytes())
            .map_err(|e| TransportError::iceoryx(format!("prefix of run {id}"), e))?;
        let root = run_root(id);
        let root = Path::new(root.to_string_lossy().as_bytes())
            .map_err(|e| TransportError::iceoryx(format!("root path of run {id}"), e))?;
        config.global.set_root_path(&root);
        // Dead nodes are cleaned explicitly by `Run::node`, which says so.
        config.global.node.cleanup_dead_nodes_on_creation = false;
        Ok(Run {
            id: id.to_owned(),
            config,
        })
    }

    /// The run id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// Whether this process is being stopped: a SIGINT/SIGTERM of its own,
    /// or its launcher's stop ([`mark_stopping`]). A peer found gone while
    /// this holds went with the stop and is no fault.
    pub fn stopping(&self) -> bool {
        stop_requested() || run_root(&self.id).join(STOPPING).exists()
    }

    /// The run's iceoryx2 configuration (every process of the run builds the same).
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// `refspread/<run-id>/<leaf>`.
    pub fn service_name(&self, leaf: &str) -> Result<ServiceName> {
        let name = format!("refspread/{}/{leaf}", self.id);
        ServiceName::new(&name).map_err(|e| TransportError::iceoryx(format!("service {name}"), e))
    }

    /// Create this process's node, named after its role, after removing the
    /// stale resources of dead nodes of this run (logged on stderr).
    pub fn node(&self, role: Role) -> Result<Node<Ipc>> {
        self.log_cleanup(role.name(), &self.cleanup_dead_nodes());
        let name = NodeName::new(role.name())
            .map_err(|e| TransportError::iceoryx(format!("node name {role}"), e))?;
        NodeBuilder::new()
            .config(&self.config)
            .name(&name)
            .create::<Ipc>()
            .map_err(|e| {
                TransportError::iceoryx(format!("{role}: create node of run {}", self.id), e)
            })
    }

    /// The run's nodes.
    pub fn nodes(&self) -> Vec<NodeInfo> {
        let mut out = vec![];
        let _ = Node::<Ipc>::list(&self.config, |state| {
            let (details, alive) = match &state {
                NodeState::Alive(v) => (v.details().clone(), true),
                NodeState::Dead(v) => (v.details().clone(), false),
                _ => return CallbackProgression::Continue,
            };
            let (name, pid) = details
                .map(|d| (d.name().as_str().to_owned(), d.process_id().value()))
                .unwrap_or_default();
            out.push(NodeInfo { name, pid, alive });
            CallbackProgression::Continue
        });
        out
    }

    /// Is a process of `role` alive in this run? (Reads the node registry:
    /// ~0.1-1 ms, for slow paths such as a timeout.)
    pub fn peer(&self, role: Role) -> PeerState {
        let nodes = self.nodes();
        let mine: Vec<&NodeInfo> = nodes.iter().filter(|n| n.name == role.name()).collect();
        if let Some(n) = mine.iter().find(|n| n.alive) {
            PeerState::Alive(n.pid)
        } else if let Some(n) = mine.first() {
            PeerState::Dead(n.pid)
        } else {
            PeerState::Absent
        }
    }

    /// Is the process `pid` of `role` (from its Hello) still there? Cheap
    /// (`kill(pid, 0)` and its `/proc` state, a few microseconds): fit for
    /// every timeout. Only a process found gone is looked up in the node
    /// registry, to tell a crash (dead node) from a clean exit.
    pub fn peer_by_pid(&self, role: Role, pid: u32) -> PeerState {
        if process_alive(pid) {
            return PeerState::Alive(pid as i32);
        }
        match self.peer(role) {
            PeerState::Alive(p) if p != pid as i32 => PeerState::Alive(p),
            PeerState::Dead(p) => PeerState::Dead(p),
            _ => PeerState::Absent,
        }
    }

    /// [`Run::cleanup_dead_nodes`], logged on stderr as `who` when it removed anything.
    pub fn cleanup_dead_nodes_logged(&self, who: &str) -> usize {
        let cleaned = self.cleanup_dead_nodes();
        self.log_cleanup(who, &cleaned);
        cleaned.len()
    }

    fn log_cleanup(&self, who: &str, cleaned: &[NodeInfo]) {
        if !cleaned.is_empty() {
            crate::say!(
                "{who}: run {}: removed the stale iceoryx2 resources of {} dead node(s): {}",
                self.id,
                cleaned.len(),
                cleaned
                    .iter()
                    .map(|n| format!("{} (pid {})", n.name, n.pid))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }

    /// Remove the stale resources of this run's dead nodes; returns them.
    pub fn cleanup_dead_nodes(&self) -> Vec<NodeInfo> {
        let mut dead = vec![];
        let _ = Node::<Ipc>::list(&self.config, |state| {
            if let NodeState::Dead(v) = state {
                dead.push(v);
            }
            CallbackProgression::Continue
        });
        let mut cleaned = vec![];
        for v in dead {
            let info = v
                .details()
                .as_ref()
                .map(|d| NodeInfo {
                    name: d.name().as_str().to_owned(),
                    pid: d.process_id().value(),
                    alive: false,
                })
                .unwrap_or(NodeInfo {
                    name: "?".into(),
                    pid: 0,
                    alive: false,
                });
            if v.try_remove_stale_resources().is_ok() {
                cleaned.push(info);
            }
        }
        cleaned
    }

    /// A guard that calls [`Run::remove_files_if_unused`] when dropped:
    /// create it before the node (locals drop in reverse order), so it runs
    /// after the node is gone on every exit path, errors included.
    pub fn remove_files_when_done(&self) -> LastOneOut<'_> {
        LastOneOut(self)
    }

    /// After this process's node is gone: if no node of the run is left,
    /// remove the run's files (the root directory and the shared-memory
    /// management segment iceoryx2 leaves behind). Returns true if it did.
    pub fn remove_files_if_unused(&self) -> bool {
        if self.nodes().iter().any(|n| n.alive) {
            return false;
        }
        let who = format!("pid {} (last process of the run)", std::process::id());
        self.log_cleanup(&who, &self.cleanup_dead_nodes());
        remove_run_files(&self.id);
        true
    }
}

/// This process's CPU time (user + system) [s] and peak resident set [KiB].
///
/// The peak is `VmHWM` of `/proc/self/status`, the high-water mark of this
/// program's own address space. `getrusage`'s `ru_maxrss` survives `execve`:
/// a child started by a launcher that had built a 10 kHz Bundle reported the
/// launcher's ~100 MiB as its own. `ru_maxrss` is only the fallback.
pub fn process_usage() -> (f64, u64) {
    // SAFETY: getrusage fills the plain struct it is given.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
        return (f64::NAN, 0);
    }
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    let hwm = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|st| {
            st.lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        });
    (
        s(ru.ru_utime) + s(ru.ru_stime),
        hwm.unwrap_or(ru.ru_maxrss as u64),
    )
}

/// True while process `pid` exists and is not a zombie. Allocates nothing:
/// the plant calls it in its tick loop when a command is missed.
pub fn process_alive(pid: u32) -> bool {
    use std::io::{Read, Write};
    // SAFETY: signal 0 only checks for existence and permission.
    let exists = unsafe { libc::kill(pid as libc::pid_t, 0) } == 0
        || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM);
    if !exists {
        return false;
    }
    // "pid (comm) S ...": the state follows the last ')'. comm has at most
    // 15 bytes and what follows it up to the state only digits and spaces,
    // so the first 128 bytes hold the state.
    let mut path = [0u8; 32];
    let mut w = &mut path[..];
    let _ = write!(w, "/proc/{pid}/stat");
    let len = 32 - w.len();
    let Ok(path) = std::str::from_utf8(&path[..len]) else {
        return true;
    };
    let mut stat = [0u8; 128];
    let n = match std::fs::File::open(path).and_then(|mut f| f.read(&mut stat)) {
        Ok(n) => n,
        Err(_) => return true,
    };
    let stat = &stat[..n];
    match stat.iter().rposition(|&b| b == b')') {
        Some(i) => stat[i + 1..]
            .iter()
            .find(|b| !b.is_ascii_whitespace())
            .is_none_or(|&state| state != b'Z' && state != b'X'),
        None => true,
    }
}

/// See [`Run::remove_files_when_done`].
pub struct LastOneOut<'a>(&'a Run);

impl Drop for LastOneOut<'_> {
    fn drop(&mut self) {
        self.0.remove_files_if_unused();
    }
}

/// Where a process writes its files when no `--out` is given:
/// `refspread-out/<run-id>` under the working directory.
pub fn default_out_dir(id: &str) -> PathBuf {
    PathBuf::from("refspread-out").join(id)
}
