//! What the plant process writes: `plant.json` ([`PlantReport`]) and the
//! rows of `plant-trace.csv`.

use hdrhistogram::Histogram;
use refspread::transport::{Result, TickAllocations, TransportError};
use refspread::wire::{Rejects, StateSample};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::timing::{TIMING_HEADER, TickTiming, timing_row};

/// Percentiles in microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Micros {
    /// Values recorded.
    pub count: u64,
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Maximum.
    pub max: f64,
}

impl Micros {
    pub(super) fn of(h: &Histogram<u64>) -> Micros {
        let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
        Micros {
            count: h.len(),
            p50: us(0.5),
            p90: us(0.9),
            p99: us(0.99),
            p999: us(0.999),
            max: h.max() as f64 / 1000.0,
        }
    }
}

/// What the plant did (`plant.json`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct PlantReport {
    /// The run.
    pub run_id: String,
    /// `lockstep` or `realtime`.
    pub pacing: String,
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Ticks per episode (samples `0..=ticks`).
    pub ticks_per_episode: u32,
    /// Episodes asked for.
    pub episodes_requested: u32,
    /// Episodes that reached their last tick.
    pub episodes_completed: u32,
    /// Samples published (all episodes).
    pub samples: u64,
    /// Commands that arrived after 0.2 period (realtime).
    pub late: u64,
    /// Ticks whose command did not arrive within one period (realtime): the last command was held.
    pub missed: u64,
    /// Ticks that held the previous command's feedback.
    pub held: u64,
    /// Ticks run on feedforward only.
    pub fallback: u64,
    /// Commands the plant refused: malformed (schema, non-finite), duplicate or out-of-order
    /// ticks (never applied; the plant waited on for the valid one).
    pub rejected: u64,
    /// `rejected` by reason.
    pub rejected_by_reason: Rejects,
    /// Faults seen (a peer died or rejoined) and when the plant acted on them.
    pub faults: Vec<Fault>,
    /// Samples the controller refused (it answered "refused": feedforward only).
    pub refused_by_controller: u64,
    /// Commands that came after their tick was over (realtime).
    pub stale_commands: u64,
    /// Publications that reached fewer than the two readers.
    pub short_deliveries: u64,
    /// Lockstep: times the plant waited for the analyzer to catch up (flow control).
    pub flow_waits: u64,
    /// Realtime: times the plant was more than one period behind and re-anchored its schedule.
    pub overruns: u64,
    /// Realtime: total schedule slip from overruns [ms].
    pub slip_ms: f64,
    /// Wall time from tick 0 to the end [s].
    pub wall_s: f64,
    /// Sample published -> its command received, as the plant saw it [us].
    pub round_trip_us: Micros,
    /// Realtime: publication time minus deadline [us].
    pub wake_lateness_us: Micros,
    /// Each tick's integration (`Plant::step_on_bus` / `step_fallback`) [us].
    pub integration_us: Micros,
    /// Realtime: integrations that ran inside their tick's spin window
    /// (between `--spin-us` before the deadline and the deadline), in time
    /// the plant would otherwise spin; 0 with a spin under 75 us.
    pub integrated_in_spin_window: u64,
    /// FNV-1a over every sample's science digest, in order.
    pub digest: String,
    /// CPU time of the process (user + system) [s].
    pub cpu_s: f64,
    /// CPU time of the tick loop [s]: each episode from tick 0 to its last
    /// sample, the trace files between episodes left out ([`LoopCpu`]).
    ///
    /// [`LoopCpu`]: refspread::transport::LoopCpu
    pub loop_cpu_s: f64,
    /// The spin budget of its event waits [us] (`--wait-spin-us`, or the pacing's default).
    pub wait_spin_us: f64,
    /// Peak resident set of the process [KiB].
    pub max_rss_kib: u64,
    /// Heap allocations per tick of the tick loop from episode 2 on; null
    /// for a single episode.
    pub allocations_per_tick: TickAllocations,
    /// The Bundle the run used.
    pub bundle: String,
    /// `rs` or `classic`.
    pub controller: String,
    /// Where commands acted: `arrival` (realtime: the measured arrival) or `tick-start`.
    pub apply_at: String,
    /// The simulated delay (`--inject`), if any.
    pub inject: Option<String>,
    /// Commands the simulated loss (`--loss`) dropped.
    pub lost_commands: u64,
    /// The actuator limits (`--saturation`), if any.
    pub saturation: Option<Vec<f64>>,
    /// Ticks in which the actuator limits clipped the input.
    pub saturated: u64,
    /// Why the run stopped early, if it did.
    pub error: Option<String>,
    /// Files written.
    pub files: Vec<String>,
    /// `--perturb-seed`: every episode's initial perturbation.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub perturbations: Vec<serde_json::Value>,
}

pub(super) fn hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("valid histogram bounds")
}

/// The trace file's columns before the state.
const TRACE_COLUMNS: &str = "episode,tick,t,flags,mode,macro_index,micro_index,n_events,command_tick,digest,sent_ns,command_received_ns";

/// The trace file's header for a system with these generalized
/// coordinates and `nu` inputs: [`TRACE_COLUMNS`], the state `(q, qdot)`
/// by the coordinates' names (`x_l`, then its rate `xdot_l`; `phi`,
/// `phidot`), then the inputs `u1..`.
pub fn trace_header(coordinates: &[&str], nu: usize) -> String {
    let rate = |c: &&str| match c.split_once('_') {
        Some((name, sub)) => format!("{name}dot_{sub}"),
        None => format!("{c}dot"),
    };
    let mut h = TRACE_COLUMNS.to_owned();
    let names = coordinates.iter().map(|c| c.to_string());
    let rates = coordinates.iter().map(rate);
    for c in names.chain(rates).chain((1..=nu).map(|i| format!("u{i}"))) {
        h.push(',');
        h.push_str(&c);
    }
    h
}

/// Whether `line` is a trace file's header (of any system).
pub fn is_trace_header(line: &str) -> bool {
    line.strip_prefix(TRACE_COLUMNS)
        .is_some_and(|rest| rest.starts_with(','))
}

/// One `plant-trace.csv` row (`refspread replay` formats its own samples
/// with it to name the first field that differs).
pub fn trace_row<const NX: usize, const NU: usize>(
    episode: u32,
    s: &StateSample<NX, NU>,
) -> String {
    row_with_digest(episode, s, s.science_digest())
}

/// [`trace_row`] with the sample's science digest `d` computed once.
fn row_with_digest<const NX: usize, const NU: usize>(
    episode: u32,
    s: &StateSample<NX, NU>,
    d: u64,
) -> String {
    let mut row = format!(
        "{episode},{},{:.9},{},{},{},{},{},{},{:016x},{},{}",
        s.tick,
        s.t,
        s.flags,
        s.mode,
        s.macro_index,
        s.micro_index,
        s.n_events,
        s.command_tick as i64,
        d,
        s.sent_ns,
        s.command_received_ns
    );
    for v in s.x.iter().chain(&s.u_applied) {
        row.push_str(&format!(",{v:e}"));
    }
    row
}

/// A fault the plant saw, or its end (`plant.json` `faults`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Fault {
    /// `controller_died`, `controller_silent`, `controller_rejoined`, `closed_loop_resumed`,
    /// `analyzer_died`, `analyzer_rejoined`.
    pub event: String,
    /// The peer's process id.
    pub pid: u32,
    /// Episode (1-based) and tick at which the plant acted on it.
    pub episode: u32,
    /// Tick.
    pub tick: u64,
    /// When the plant noticed it (`CLOCK_MONOTONIC` ns, comparable with the
    /// trace's stamps and with a test's clock).
    pub at_ns: u64,
    /// `closed_loop_resumed`: when the restarted controller published its first command.
    pub command_sent_ns: Option<u64>,
}

/// FNV-1a step of the run digest: fold one sample's science digest into `h`.
fn fold_digest(h: u64, d: u64) -> u64 {
    d.to_le_bytes().iter().fold(h, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The per-tick files: `plant-trace.csv` (every sample) and `timing.csv`
/// (what every tick experienced), one episode after another.
pub(super) struct Records {
    trace: BufWriter<std::fs::File>,
    timing: BufWriter<std::fs::File>,
    /// `plant-trace.csv`, `timing.csv`.
    pub(super) paths: [PathBuf; 2],
}

impl Records {
    /// Create both files in `out` with their headers.
    pub(super) fn create(out: &Path, header: &str) -> Result<Records> {
        let paths = [out.join("plant-trace.csv"), out.join("timing.csv")];
        let open = |p: &Path, header: &str| -> Result<BufWriter<std::fs::File>> {
            let mut w = BufWriter::new(std::fs::File::create(p).map_err(|e| {
                TransportError::Other(format!("plant: cannot write {}: {e}", p.display()))
            })?);
            writeln!(w, "{header}").map_err(|e| Self::error(p, e))?;
            Ok(w)
        };
        Ok(Records {
            trace: open(&paths[0], header)?,
            timing: open(&paths[1], TIMING_HEADER)?,
            paths,
        })
    }

    fn error(p: &Path, e: std::io::Error) -> TransportError {
        TransportError::Other(format!("plant: {}: {e}", p.display()))
    }

    /// Append episode `ep`'s samples and tick timings, and fold the samples'
    /// science digests into the run digest `digest`, in order (each computed
    /// once, for its row and the run: not in the tick loop).
    pub(super) fn episode<const NX: usize, const NU: usize>(
        &mut self,
        ep: u32,
        samples: &[StateSample<NX, NU>],
        timing: &[TickTiming],
        digest: &mut u64,
    ) -> Result<()> {
        for s in samples {
            let d = s.science_digest();
            *digest = fold_digest(*digest, d);
            writeln!(self.trace, "{}", row_with_digest(ep, s, d))
                .map_err(|e| Self::error(&self.paths[0], e))?;
        }
        for (k, t) in timing.iter().enumerate() {
            writeln!(self.timing, "{}", timing_row(ep, k as u64, t))
                .map_err(|e| Self::error(&self.paths[1], e))?;
        }
        Ok(())
    }

    /// Flush both files.
    pub(super) fn flush(&mut self) -> Result<()> {
        self.trace
            .flush()
            .map_err(|e| Self::error(&self.paths[0], e))?;
        self.timing
            .flush()
            .map_err(|e| Self::error(&self.paths[1], e))
    }
}
