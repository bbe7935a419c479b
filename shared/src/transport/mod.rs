//! The iceoryx2 transport shared by the plant, controller and analyzer
//! processes (and the launcher): per-run configuration and service names,
//! every port with explicit buffer sizes and overflow behaviour, event
//! waits, the Hello handshake, peer liveness and dead-node cleanup.
//!
//! How a run is put together:
//! 1. [`Run::new`] gives the run its own iceoryx2 world: file prefix
//!    `rs.<run-id>.` and root `/tmp/refspread/<run-id>`, so runs never see
//!    each other and [`remove_run_files`] can always remove what a run left
//!    (even after SIGKILL). Services are `refspread/<run-id>/...`.
//! 2. [`Handshake`]: every process announces a [`crate::wire::Hello`]; the
//!    controller and analyzer refuse a plant with another Bundle, schema or
//!    version; the plant waits (bounded) for both peers and for every port
//!    of the data services ([`ports`]) before tick 0.
//! 3. The role's port set ([`PlantPorts`], [`ControllerPorts`],
//!    [`AnalyzerPorts`]) moves the `#[repr(C)]` payloads of
//!    [`crate::wire`] through loaned shared memory, and blocks on iceoryx2
//!    events ([`wait_on`]); nothing polls or spins except the plant's last
//!    ~100 us before a realtime deadline ([`wait_until_ns`]).
//!    Everything runs on [`Ipc`], iceoryx2's `ipc::Service` with pooled
//!    reference counts, so a loan allocates nothing.
//! 4. SIGINT/SIGTERM set a latched flag ([`stop_requested`]) that every wait
//!    and loop checks, so processes stop cleanly and flush their files.
//!
//! The shells see the transport through [`Endpoint`] and the port traits
//! ([`PlantLink`], [`ControllerLink`], [`AnalyzerLink`]): iceoryx2 (above)
//! on one host, or zenoh over TCP across hosts (`--transport zenoh`,
//! docs/multi-host.md), with the same payloads, handshake and pacing.
//!
//! For the reliability work built on this (issue 7): [`Run::peer`] tells
//! whether a role's process is alive, dead or absent; `notify_*` return the
//! number of listeners reached (a peer that died shows as one fewer at
//! once); [`Run::node`] removes dead nodes' stale resources at start-up and
//! logs it; publishers never block on a dead reader (`DiscardData`).

mod allocations;
mod bundle;
mod clock;
mod error;
mod futex_event;
mod handshake;
mod link;
mod loop_cpu;
mod plain;
mod pooled_rc;
pub mod ports;
mod run;
mod service;
mod signal;
mod timer_floor;
mod zenoh_link;
mod zenoh_ports;

pub use allocations::{CountingAllocator, TickAllocations, thread_allocations};
pub use bundle::{
    BundleVisitor, open_bundle, scenario_from_json, scenario_of, system_of,
    system_scenario_from_json, with_bundle,
};
pub use clock::{
    allowed_cpus, pin_or_say, pin_to_cpu, set_timer_slack_ns, sleep_until_ns, wait_until_ns,
};
pub use error::{EXIT_FAILED, EXIT_REFUSED, EXIT_TERMINATED, Result, TransportError};
pub use handshake::{Handshake, HelloBus, Identity, Peers, compare};
pub use link::{
    AnalyzerLink, ControllerLink, Endpoint, PlantLink, TransportArgs, TransportKind, parse_locator,
};
pub use loop_cpu::{LoopCpu, process_cpu_s};
pub use plain::{Plain, bytes_of, from_bytes};
pub use ports::{
    AnalyzerPorts, Connections, ControllerPorts, Limits, Pacing, PlantPorts, ViewerPorts, Wake,
    set_wait_spin_us, wait_on, wait_spin_ns,
};
pub use run::{
    LastOneOut, MAX_RUN_ID_LEN, NodeInfo, PeerState, RUN_ROOT, Role, Run, SHM_DIR, default_out_dir,
    mark_stopping, process_alive, process_usage, remove_run_files, run_files, run_prefix, run_root,
    validate_run_id,
};
pub use service::Ipc;
pub use signal::{install_signal_handlers, request_stop, stop_requested};
pub use timer_floor::{TimerFloor, timer_floor};
pub use zenoh_link::{ZenohConfig, ZenohPublisher, ZenohSession};
pub use zenoh_ports::{HOLD_MAX, ZenohEndpoint};

/// Start-up of every pipeline process: iceoryx2 logs only errors unless
/// `IOX2_LOG_LEVEL` says otherwise (this silences the "no config file"
/// warning; no config file is needed, every limit is set in code), and
/// SIGINT/SIGTERM are captured ([`stop_requested`]).
pub fn init() {
    use iceoryx2::prelude::{LogLevel, set_log_level_from_env_or};
    set_log_level_from_env_or(LogLevel::Error);
    install_signal_handlers();
}

#[cfg(test)]
mod tests;
