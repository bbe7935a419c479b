//! Message payloads exchanged by the plant, controller and analyzer
//! processes: `#[repr(C)]`, fixed size, no pointers, ready for iceoryx2's
//! zero-copy publish-subscribe ([`iceoryx2::prelude::ZeroCopySend`]).
//!
//! Data flow per control tick `k` (ARCHITECTURE.md): the plant publishes
//! [`StateSample`] `k`; the controller answers with [`Command`] `k`, whose
//! feedback the plant holds over `[t_k, t_k + h]` (the feedforward is
//! evaluated continuously by the plant's drive, see the plant crate); the
//! analyzer receives both streams. All timestamps are `CLOCK_MONOTONIC`
//! nanoseconds ([`monotonic_ns`]), comparable across processes.
//!
//! The default iceoryx2 type name includes the crate path and the generic
//! dimensions, so processes built from different dimensions or versions
//! cannot open each other's services; [`SCHEMA_VERSION`] additionally
//! travels in every message and in the [`Hello`] handshake.

mod check;
mod clock;
pub mod inject;

pub use check::{Rejects, WireError};
pub use clock::monotonic_ns;

use iceoryx2::prelude::ZeroCopySend;

/// Bumped whenever a payload's meaning or layout changes.
pub const SCHEMA_VERSION: u32 = 3;

/// At most this many events are reported per tick (one nominal event of up
/// to four guards closing one at a time).
pub const MAX_EVENTS_PER_TICK: usize = 4;

/// Flag bits of [`StateSample::flags`].
pub mod flags {
    /// The previous tick ran on feedforward only: no command arrived.
    pub const FALLBACK: u32 = 1 << 0;
    /// The command for the previous tick arrived late (after 0.2 period).
    pub const LATE: u32 = 1 << 1;
    /// The command for the previous tick missed its deadline (after 1 period).
    pub const MISSED: u32 = 1 << 2;
    /// A held contact pulled (negative contact force) during the previous tick (ERRATA).
    pub const PULLED: u32 = 1 << 3;
    /// This is the last sample of the episode (`t = tf`).
    pub const FINAL: u32 = 1 << 4;
    /// The plant left its validity domain; the episode ends with this sample.
    pub const DOMAIN_EXIT: u32 = 1 << 5;
    /// The actuator limits clipped the input during the previous tick.
    pub const SATURATED: u32 = 1 << 6;
}

/// An event located inside a tick.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct TickEvent {
    /// Event time [s].
    pub t: f64,
    /// Guards that closed (bitmask, bit 0 = guard 1).
    pub guards: u32,
    /// Mode entered.
    pub mode_after: u32,
}

impl TickEvent {
    /// An unused slot.
    pub const NONE: TickEvent = TickEvent {
        t: f64::NAN,
        guards: 0,
        mode_after: 0,
    };
}

/// The plant's state at tick `k`, published by the plant.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct StateSample<const NX: usize, const NU: usize> {
    /// [`SCHEMA_VERSION`].
    pub schema: u32,
    /// [`flags`] bits about the tick that ended here.
    pub flags: u32,
    /// Tick index `k` (`t_k = t0 + k h`).
    pub tick: u64,
    /// `t_k` [s].
    pub t: f64,
    /// State `x(t_k)`.
    pub x: [f64; NX],
    /// Mode (bitmask of closed contacts).
    pub mode: u32,
    /// Macro counter `i` of the hybrid time (nominal events initiated).
    pub macro_index: u32,
    /// Micro counter `k` of the hybrid time.
    pub micro_index: u32,
    /// Number of valid entries in `events`.
    pub n_events: u32,
    /// Events inside `(t_{k-1}, t_k]`, in time order.
    pub events: [TickEvent; MAX_EVENTS_PER_TICK],
    /// Total input applied over the previous tick at its start (feedforward + feedback,
    /// within the actuator limits).
    pub u_applied: [f64; NU],
    /// Feedback in force at the end of the previous tick (a delayed command may have
    /// taken over inside it).
    pub feedback_applied: [f64; NU],
    /// Tick of the command in force at the end of the previous tick (`u64::MAX` when none).
    pub command_tick: u64,
    /// Smallest contact force of a closed contact over the previous tick (`+inf` if none).
    pub min_contact_force: f64,
    /// When this sample was published.
    pub sent_ns: u64,
    /// When the plant received the command applied over the previous tick (0 if none).
    pub command_received_ns: u64,
    /// The 1-based episode this sample belongs to (set by the plant process; 0 when unknown).
    /// A controller or analyzer that joins a running run learns from it where the run is.
    /// Not part of the science digest.
    pub episode: u32,
    /// Padding (zero).
    pub reserved: u32,
}

/// The controller's answer to sample `tick`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Command<const NX: usize, const NU: usize> {
    /// [`SCHEMA_VERSION`].
    pub schema: u32,
    /// [`phase`]: measurable period (3.15), unspecified modes (3.18)/(3.19), or a
    /// refusal / episode marker of the pipeline.
    pub phase: u32,
    /// The sample tick this command answers; the plant holds it over `[t_k, t_{k+1}]`.
    pub tick: u64,
    /// Feedback `-K(t_k, i, 1) e_R` (or the frozen/zero value in unspecified modes).
    pub feedback: [f64; NU],
    /// `e_R = x - alphabar(t_k, i, 1)` used (mode-matched; NaN in unspecified modes).
    pub e_r: [f64; NX],
    /// Macro counter of the segment used.
    pub macro_index: u32,
    /// Mode of the segment used.
    pub mode: u32,
    /// When the controller received the sample.
    pub sample_received_ns: u64,
    /// When this command was published.
    pub sent_ns: u64,
}

/// Roles in the pipeline.
pub mod role {
    /// The plant.
    pub const PLANT: u32 = 1;
    /// The controller.
    pub const CONTROLLER: u32 = 2;
    /// The analyzer.
    pub const ANALYZER: u32 = 3;

    /// The role's name (`"plant"`, `"controller"`, `"analyzer"`, `"unknown"`).
    pub fn name(role: u32) -> &'static str {
        match role {
            PLANT => "plant",
            CONTROLLER => "controller",
            ANALYZER => "analyzer",
            _ => "unknown",
        }
    }
}

/// Values of [`Command::phase`].
pub mod phase {
    /// Measurable period (3.15): feedback `-K e_R`.
    pub const MEASURABLE: u32 = 0;
    /// Unspecified modes (3.18)/(3.19).
    pub const UNSPECIFIED: u32 = 1;
    /// The controller refused the sample (schema, non-finite, order): the
    /// plant runs this tick on feedforward only, exactly as if no command had
    /// come, but without waiting for one (lockstep stays deterministic).
    pub const REFUSED: u32 = 2;
    /// Not a command: the controller saw the last sample of an episode
    /// (`tick` is that sample's). Marks the episode boundary in the command
    /// stream for the analyzer; the plant ignores it.
    pub const EPISODE_END: u32 = 3;
}

/// Values of [`Hello::pacing`].
pub mod pacing {
    /// The plant waits for tick k's command before integrating tick k.
    pub const LOCKSTEP: u32 = 0;
    /// Ticks on absolute `CLOCK_MONOTONIC` deadlines at the control rate.
    pub const REALTIME: u32 = 1;
}

/// Values of [`Hello::state`].
pub mod hello_state {
    /// The sender has joined the run and waits for its peers.
    pub const JOINED: u32 = 0;
    /// The sender has created all its data ports and is ready for tick 0.
    pub const READY: u32 = 1;
}

/// Announced by every process at start-up; peers refuse mismatches. The
/// plant's Hello also tells the others how the run is paced.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Hello {
    /// [`SCHEMA_VERSION`] of the sender.
    pub schema: u32,
    /// [`role`] of the sender.
    pub role: u32,
    /// Process id.
    pub pid: u32,
    /// [`hello_state`] of the sender.
    pub state: u32,
    /// Hash of the scenario the sender runs.
    pub scenario_hash: u64,
    /// Hash of the Bundle the sender uses.
    pub bundle_hash: u64,
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Ticks per episode `N` (samples `0..=N`).
    pub ticks: u32,
    /// [`pacing`] (the plant's decides; others send what they were told, or 0).
    pub pacing: u32,
    /// Episodes the plant runs back to back (0 from other roles).
    pub episodes: u32,
    /// Padding (zero).
    pub reserved: u32,
    /// The sender's crate version, NUL-padded ASCII.
    pub version: [u8; 32],
}

impl<const NX: usize, const NU: usize> StateSample<NX, NU> {
    /// A sample of tick `tick` with every number zero (no command applied
    /// yet, no event, no contact force): the payload of the raw-IPC ring and
    /// of tests, which move samples without a plant behind them.
    pub fn blank(tick: u64) -> Self {
        StateSample {
            schema: SCHEMA_VERSION,
            flags: 0,
            tick,
            t: 0.0,
            x: [0.0; NX],
            mode: 0,
            macro_index: 0,
            micro_index: 0,
            n_events: 0,
            events: [TickEvent::NONE; MAX_EVENTS_PER_TICK],
            u_applied: [0.0; NU],
            feedback_applied: [0.0; NU],
            command_tick: u64::MAX,
            min_contact_force: f64::INFINITY,
            sent_ns: 0,
            command_received_ns: 0,
            episode: 1,
            reserved: 0,
        }
    }
}

impl<const NX: usize, const NU: usize> Command<NX, NU> {
    /// A command of `phase` for tick `tick` with zero feedback and zero e_R,
    /// answering a sample received at `sample_received_ns` (not yet sent).
    pub fn zero(phase: u32, tick: u64, sample_received_ns: u64) -> Self {
        Command {
            schema: SCHEMA_VERSION,
            phase,
            tick,
            feedback: [0.0; NU],
            e_r: [0.0; NX],
            macro_index: 0,
            mode: 0,
            sample_received_ns,
            sent_ns: 0,
        }
    }
}

impl Hello {
    /// This build's version string as a fixed-size field.
    ///
    /// **Test-only hook:** `REFSPREAD_TEST_VERSION` replaces the version, so
    /// that an end-to-end test can stand in for a binary of another release
    /// (`tests/pipeline_bad_input.rs`); nothing else reads it.
    pub fn version_field() -> [u8; 32] {
        let mut v = [0u8; 32];
        let own = std::env::var("REFSPREAD_TEST_VERSION")
            .unwrap_or_else(|_| env!("CARGO_PKG_VERSION").to_owned());
        let s = own.as_bytes();
        v[..s.len().min(32)].copy_from_slice(&s[..s.len().min(32)]);
        v
    }

    /// The version as text.
    pub fn version_str(&self) -> String {
        let end = self.version.iter().position(|&b| b == 0).unwrap_or(32);
        String::from_utf8_lossy(&self.version[..end]).into_owned()
    }
}

/// The analyzer's per-tick science report (for live displays and soak runs).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Report {
    /// [`SCHEMA_VERSION`].
    pub schema: u32,
    /// Plant mode at the tick.
    pub mode: u32,
    /// Tick.
    pub tick: u64,
    /// `t_k`.
    pub t: f64,
    /// `|e_R|` (mode-matched).
    pub e_r: f64,
    /// `|e_C|` (Euclidean error).
    pub e_euclid: f64,
    /// `|eps z|` of the closed-loop local model.
    pub eps_z: f64,
    /// `|e_R - eps z|` (NaN while the plant and the local model are in different phases).
    pub prediction_error: f64,
    /// Round trip plant -> controller -> plant of the previous tick [ns] (0 if unknown).
    pub round_trip_ns: u64,
    /// Samples the analyzer has taken from the state stream so far in this
    /// run (set by the analyzer process; a lockstep plant paces itself on it
    /// so that the analyzer's buffer never overflows).
    pub analyzed: u64,
}
