//! The analyzer component: runs the closed-loop local model (the positive
//! homogenization, (4.31) with `v = -K z`, (B.51)) tick by tick alongside
//! the plant and measures how well it predicts the plant, and how long the
//! messages took.
//!
//! How it works:
//! 1. `eps z` starts from the measured initial error `x(t0) - alpha(t0)`
//!    (or from the current `e_R` after a restart, [`Analyzer::reinitialize`]).
//! 2. Every tick it advances `eps z` exactly with the Bundle's transition
//!    matrices and a zero-order-hold `v = -K(t_k) eps z`, jumping at `tau`
//!    with the conewise constant gain selected by `eps z(tau-)`.
//! 3. For every plant sample it records the mode-matched `e_R`, the
//!    Euclidean error `e_C = x - alpha`, `|eps z|` and the prediction error
//!    `|e_R - eps z|` (only when plant and local model are in the same phase:
//!    not during the unspecified modes, where the thesis does not expect the
//!    approximation to hold).
//! 4. From the timestamps carried by samples and commands it fills
//!    hdrhistogram histograms of every hop ([`Latency`]).

mod latency;
mod local;
pub mod output;
pub mod shell;
mod summary;
mod trace;

pub use latency::{Hop, Latency, Percentiles};
pub use local::LocalModelRunner;
pub use summary::Summary;
pub use trace::{TraceFile, TraceRow};

use nalgebra::SVector;
use refspread::bundle::LoadedBundle;
use refspread::control::{HybridClock, Phase};
use refspread::hybrid::Mode;
use refspread::reference::SegmentKey;
use refspread::scenario::UnspecifiedStrategy;
use refspread::wire::{Command, Report, SCHEMA_VERSION, StateSample, flags};

/// The phase of sample `s` and its mode-matched error `e_R = x -
/// alphabar(t_k)` (3.16): to the extended reference of the segment of the
/// plant's own mode and macro counter (the reporting key in unspecified
/// modes). The trace's `e_R` is its norm.
pub fn mode_matched_error<const NX: usize, const NU: usize>(
    bundle: &LoadedBundle<NX, NU>,
    s: &StateSample<NX, NU>,
) -> (Phase, SVector<f64, NX>) {
    let phase = HybridClock::phase_of(bundle.events(), s.macro_index, Mode(s.mode));
    let seg = bundle
        .segment(phase.reporting_key())
        .expect("the Bundle has every segment");
    let x = SVector::<f64, NX>::from_row_slice(&s.x);
    (phase, x - bundle.alpha(seg, s.tick))
}

/// Counters of what arrived.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Counters {
    /// Samples received.
    pub samples: u64,
    /// Commands received.
    pub commands: u64,
    /// Samples missing (sequence gaps).
    pub sample_gaps: u64,
    /// Commands missing (sequence gaps).
    pub command_gaps: u64,
    /// Messages refused (schema, non-finite, duplicate).
    pub rejected: u64,
    /// Ticks whose command arrived late (> 0.2 period).
    pub late: u64,
    /// Ticks whose command missed the deadline (> 1 period).
    pub missed: u64,
    /// Ticks run on feedforward only.
    pub fallback: u64,
    /// Ticks in which a held contact pulled.
    pub pulled: u64,
}

/// The analyzer of a system with `NX` states and `NU` inputs.
pub struct Analyzer<'b, const NX: usize, const NU: usize> {
    bundle: &'b LoadedBundle<NX, NU>,
    strategy: UnspecifiedStrategy,
    local: LocalModelRunner<'b, NX, NU>,
    /// Latency histograms.
    pub latency: Latency,
    /// What arrived.
    pub counters: Counters,
    trace: Vec<TraceRow>,
    last_sample: Option<u64>,
    last_command: Option<u64>,
    final_impacts: Vec<f64>,
    reinitialized: u32,
}

impl<'b, const NX: usize, const NU: usize> Analyzer<'b, NX, NU> {
    /// An analyzer; `period_ns` enables coordinated-omission correction of
    /// the round trip (realtime pacing).
    pub fn new(
        bundle: &'b LoadedBundle<NX, NU>,
        period_ns: Option<u64>,
        strategy: UnspecifiedStrategy,
    ) -> Self {
        let n = bundle.ticks() as usize + 1;
        Self {
            bundle,
            strategy,
            local: LocalModelRunner::new(bundle, strategy),
            latency: Latency::new(period_ns),
            counters: Counters::default(),
            trace: Vec::with_capacity(n),
            last_sample: None,
            last_command: None,
            final_impacts: vec![f64::NAN; bundle.events().len()],
            reinitialized: 0,
        }
    }

    /// Start the next episode: everything starts over but the latency
    /// histograms, which carry on ([`Latency::new_episode`]), and the
    /// trace's buffer, which is kept (a new analyzer per episode fragmented
    /// the heap: +1.5 MiB per episode at 10 kHz).
    pub fn next_episode(&mut self) {
        // Every field, so that a new one cannot be forgotten here.
        let Self {
            bundle,
            strategy,
            local,
            latency,
            counters,
            trace,
            last_sample,
            last_command,
            final_impacts,
            reinitialized,
        } = self;
        *local = LocalModelRunner::new(bundle, *strategy);
        latency.new_episode();
        *counters = Counters::default();
        trace.clear();
        (*last_sample, *last_command) = (None, None);
        final_impacts.fill(f64::NAN);
        *reinitialized = 0;
    }

    /// The per-tick trace so far.
    pub fn trace(&self) -> &[TraceRow] {
        &self.trace
    }

    /// How many times the local model was re-initialized after a restart.
    pub fn reinitializations(&self) -> u32 {
        self.reinitialized
    }

    /// Start the local model from the plant's current `e_R` instead of
    /// `x(t0) - alpha(t0)` (after this analyzer joined a running episode).
    pub fn reinitialize(&mut self) {
        self.local.reset();
        self.reinitialized += 1;
    }

    fn nominal_segment(&self, t: f64) -> usize {
        let ev = self.bundle.events();
        let done = ev.iter().take_while(|e| t >= e.tau).count();
        let mode = if done == 0 {
            ev.first().map_or(Mode::FREE, |e| e.before)
        } else {
            ev[done - 1].after
        };
        self.bundle
            .segment(SegmentKey {
                macro_index: done as u32,
                mode,
            })
            .expect("nominal segment")
    }

    /// A command arrived at `received_ns`.
    pub fn on_command(&mut self, c: &Command<NX, NU>, received_ns: u64) {
        if c.check().is_err() || self.last_command.is_some_and(|l| c.tick <= l) {
            self.counters.rejected += 1;
            return;
        }
        if let Some(l) = self.last_command {
            self.counters.command_gaps += c.tick - l - 1;
        }
        self.last_command = Some(c.tick);
        self.counters.commands += 1;
        self.latency.on_command(c, received_ns);
    }

    /// A sample arrived at `received_ns`; returns the tick's report.
    pub fn on_sample(&mut self, s: &StateSample<NX, NU>, received_ns: u64) -> Option<Report> {
        if s.check().is_err() || self.last_sample.is_some_and(|l| s.tick <= l) {
            self.counters.rejected += 1;
            return None;
        }
        if let Some(l) = self.last_sample {
            self.counters.sample_gaps += s.tick - l - 1;
        }
        self.last_sample = Some(s.tick);
        let c = &mut self.counters;
        c.samples += 1;
        for (bit, count) in [
            (flags::LATE, &mut c.late),
            (flags::MISSED, &mut c.missed),
            (flags::FALLBACK, &mut c.fallback),
            (flags::PULLED, &mut c.pulled),
        ] {
            if s.flags & bit != 0 {
                *count += 1;
            }
        }
        self.latency.on_sample(s, received_ns);
        self.note_completions(s);

        let (phase, e_r) = mode_matched_error(self.bundle, s);
        let x = SVector::<f64, NX>::from_row_slice(&s.x);
        let e_euclid = x - self.bundle.alpha(self.nominal_segment(s.t), s.tick);
        let eps_z = self.local.advance_to(s.tick, &e_r);
        let same_phase = matches!(phase, Phase::Measurable { .. })
            && s.macro_index as usize == self.local.events_jumped();
        let prediction_error = if same_phase {
            (e_r - eps_z).norm()
        } else {
            f64::NAN
        };
        let row = TraceRow {
            tick: s.tick,
            t: s.t,
            mode: s.mode,
            flags: s.flags,
            unspecified: matches!(phase, Phase::Unspecified { .. }),
            e_r: e_r.norm(),
            e_euclid: e_euclid.norm(),
            eps_z: eps_z.norm(),
            prediction_error,
            feedback: s.feedback_applied.iter().map(|v| v * v).sum::<f64>().sqrt(),
            min_contact_force: s.min_contact_force,
        };
        if self.trace.len() < self.trace.capacity() {
            self.trace.push(row);
        }
        Some(Report {
            schema: SCHEMA_VERSION,
            mode: s.mode,
            tick: s.tick,
            t: s.t,
            e_r: row.e_r,
            e_euclid: row.e_euclid,
            eps_z: row.eps_z,
            prediction_error,
            round_trip_ns: self.latency.last_round_trip_ns(),
            analyzed: 0,
        })
    }

    fn note_completions(&mut self, s: &StateSample<NX, NU>) {
        for e in &s.events[..s.n_events as usize] {
            for (i, ev) in self.bundle.events().iter().enumerate() {
                if e.mode_after == ev.after.0 && self.final_impacts[i].is_nan() {
                    self.final_impacts[i] = e.t;
                }
            }
        }
    }

    /// The end-of-run summary.
    pub fn summary(&self) -> Summary {
        Summary::new(
            &self.trace,
            &self.counters,
            &self.latency,
            &self.final_impacts,
            self.reinitialized,
        )
    }
}
