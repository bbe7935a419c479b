//! The Bundle: everything a reference defines, computed once by
//! `refspread prepare` and archived with rkyv into a file that the plant,
//! controller and analyzer memory-map and validate, so they never recompute
//! or disagree (ARCHITECTURE.md).
//!
//! Contents, all on the control-tick grid `t_k = t0 + k h` (`h = 1/rate`):
//! for every reference segment `(i, mode)` the extended reference
//! `alphabar(t_k)`, feedforward `mubar(t_k)` and feedback gain `K(t_k)`; a
//! dense feedforward table (value and rate, cubic Hermite, knots at most
//! 1 ms apart) that the plant's drive evaluates between ticks; the jump
//! gains of every nominal event (individual gains with their a-vectors, and
//! sequence gains); and, per tick, the state-transition matrices `Phi`,
//! `Gamma` of the local model (split at a nominal event inside the tick).
//!
//! Schema 2 (from 1): every per-tick table is one flat vector of rows that
//! holds what a process reads at a tick side by side, the local model's
//! transitions are one such table plus the few split ticks (1 had five small
//! vectors per tick, half of them the identity and zero, and a vector per
//! quantity per segment), and the checksum is XXH3-64 (1 was FNV-1a).

mod build;
mod error;
mod file;
mod sealed;
mod view;

pub use build::{BuildOptions, build};
pub use error::BundleError;
pub use file::{TRAILER_LEN, TRAILER_MAGIC, bundle_file_name, content_hash};
pub use view::{BundleFile, BundleHeader, LoadedBundle, LocalTick, RELEASE_EVERY};

use rkyv::{Archive, Deserialize, Serialize};

#[cfg(test)]
mod tests;

/// Bumped whenever the Bundle's layout or meaning changes.
pub const BUNDLE_SCHEMA: u32 = 2;

/// A nominal event.
#[derive(Debug, Clone, PartialEq, Archive, Serialize, Deserialize)]
pub struct EventRecord {
    /// `tau_i`.
    pub tau: f64,
    /// `sigma_0(i)` bitmask.
    pub before: u32,
    /// `sigma_c(i)` bitmask.
    pub after: u32,
}

/// One reference segment `(i, mode)`. Its tables are rows, one per tick
/// (or knot), with everything a process reads at that tick side by side:
/// a process walking the ticks reads one stream of pages per table.
#[derive(Debug, Clone, PartialEq, Archive, Serialize, Deserialize)]
pub struct SegmentRecord {
    /// Macro counter `i`.
    pub macro_index: u32,
    /// Mode bitmask.
    pub mode: u32,
    /// Whether the rows carry `K(t_k)` (segments of the unspecified modes
    /// have no feedback).
    pub has_gain: bool,
    /// Per tick `k = 0..=N`: `alphabar(t_k)` (`NX`), `mubar(t_k)` (`NU`) and,
    /// with feedback, `K(t_k)` (`NU x NX` row-major).
    pub ticks: Vec<f64>,
    /// Per dense knot `t0 + j dt_ff`, `j = 0..=M`: the feedforward value
    /// (`NU`) and rate (`NU`).
    pub ff: Vec<f64>,
}

impl SegmentRecord {
    /// Numbers in one tick row: `alphabar`, `mubar` and, with feedback, `K`.
    pub const fn tick_row(nx: usize, nu: usize, has_gain: bool) -> usize {
        nx + nu + if has_gain { nu * nx } else { 0 }
    }
    /// Numbers in one feedforward knot: value and rate.
    pub const fn knot_row(nu: usize) -> usize {
        2 * nu
    }
}

/// An individual jump gain (4.46)/(B.25).
#[derive(Debug, Clone, PartialEq, Archive, Serialize, Deserialize)]
pub struct GainRecord {
    /// `sigma_{k-1}` bitmask.
    pub from: u32,
    /// Guard closed (0-based).
    pub guard: u32,
    /// `sigma_k` bitmask.
    pub to: u32,
    /// `NX x NX` row-major.
    pub gain: Vec<f64>,
    /// `gamma_dot`.
    pub gamma_dot: f64,
    /// The a-vector (4.39).
    pub a: Vec<f64>,
}

/// A sequence gain (4.49).
#[derive(Debug, Clone, PartialEq, Archive, Serialize, Deserialize)]
pub struct SequenceRecord {
    /// `sigma_0 .. sigma_c` bitmasks.
    pub modes: Vec<u32>,
    /// `NX x NX` row-major.
    pub gain: Vec<f64>,
}

/// Jump gains of one nominal event.
#[derive(Debug, Clone, PartialEq, Archive, Serialize, Deserialize)]
pub struct JumpRecord {
    /// Individual gains of the lattice.
    pub individual: Vec<GainRecord>,
    /// Sequence gains.
    pub sequences: Vec<SequenceRecord>,
}

/// The local model's transitions on the tick grid: one row per tick,
/// `Phi` (`NX x NX` row-major) then `Gamma` (`NX x NU`), so a process
/// reading them tick after tick walks one table front to back.
///
/// Over tick `k` the local model flows with the row's `(Phi, Gamma)` over
/// `[t_k, split]`, then jumps at the nominal event inside the tick (if any),
/// then flows with the split's `(phi, gamma)` over `[split, t_{k+1}]`.
/// Without an event `split = t_{k+1}`. This is the local model (4.31) on the
/// tick grid.
#[derive(Debug, Clone, PartialEq, Archive, Serialize, Deserialize)]
pub struct LocalTable {
    /// `(Phi, Gamma)` of every tick's first part.
    pub ticks: Vec<f64>,
    /// The ticks with a nominal event inside, by increasing tick.
    pub splits: Vec<SplitRecord>,
}

impl LocalTable {
    /// Numbers in one tick row: `Phi` and `Gamma`.
    pub const fn tick_row(nx: usize, nu: usize) -> usize {
        nx * nx + nx * nu
    }
}

/// A tick with a nominal event inside: the flow after the event.
#[derive(Debug, Clone, PartialEq, Archive, Serialize, Deserialize)]
pub struct SplitRecord {
    /// The tick `k`.
    pub tick: u32,
    /// The 1-based nominal event inside `(t_k, t_{k+1}]`.
    pub event: u32,
    /// `Phi` over `[tau_event, t_{k+1}]`, `NX x NX`.
    pub phi: Vec<f64>,
    /// `Gamma` over `[tau_event, t_{k+1}]`, `NX x NU`.
    pub gamma: Vec<f64>,
}

/// The archived root.
#[derive(Debug, Clone, PartialEq, Archive, Serialize, Deserialize)]
pub struct Bundle {
    /// [`BUNDLE_SCHEMA`].
    pub schema: u32,
    /// Hash of the scenario it was built from.
    pub scenario_hash: u64,
    /// The fully resolved scenario, as JSON.
    pub scenario_json: String,
    /// Name of the mechanical system.
    pub model: String,
    /// State dimension.
    pub nx: u32,
    /// Input dimension.
    pub nu: u32,
    /// Number of guards.
    pub nc: u32,
    /// `t0`.
    pub t0: f64,
    /// `tf`.
    pub tf: f64,
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Number of ticks `N` (samples at `k = 0..=N`).
    pub ticks: u32,
    /// Spacing of the dense feedforward knots [s].
    pub ff_dt: f64,
    /// Nominal events.
    pub events: Vec<EventRecord>,
    /// Reference segments.
    pub segments: Vec<SegmentRecord>,
    /// Jump gains, one per nominal event.
    pub jumps: Vec<JumpRecord>,
    /// Local-model transitions of the `N` ticks.
    pub local: LocalTable,
}
