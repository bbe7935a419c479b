//! Building a Bundle from a prepared model and reference.

use super::{
    BUNDLE_SCHEMA, Bundle, EventRecord, GainRecord, JumpRecord, LocalTable, SegmentRecord,
    SequenceRecord, SplitRecord,
};
use crate::control::GainSchedule;
use crate::homogenization::{EventGains, TickTransition, grid_transitions, transition};
use crate::hybrid::{HybridModel, Mode};
use crate::model::MechanicalSystem;
use crate::reference::{ExtendedReference, SegmentKey};
use nalgebra::{SMatrix, SVector};

/// What to build the Bundle for.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildOptions {
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Scenario hash (see `Scenario::hash64`).
    pub scenario_hash: u64,
    /// The resolved scenario as JSON.
    pub scenario_json: String,
    /// Name of the model.
    pub model: String,
}

fn flat<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>, out: &mut Vec<f64>) {
    for r in 0..R {
        for c in 0..C {
            out.push(m[(r, c)]);
        }
    }
}

/// `m` row-major, in a vector of its own.
fn flattened<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Vec<f64> {
    let mut v = Vec::with_capacity(R * C);
    flat(m, &mut v);
    v
}

impl LocalTable {
    /// Append the row of a tick: `(Phi, Gamma)` over `[t_k, split]`.
    fn push<const NX: usize, const NU: usize>(&mut self, t: &TickTransition<NX, NU>) {
        flat(&t.phi, &mut self.ticks);
        flat(&t.gamma, &mut self.ticks);
    }
}

/// One segment's feedforward as the Bundle tabulates it: `mubar` at the
/// ticks, and `(mubar, d/dt mubar)` rows at the knots of the dense table.
struct Feedforward<const NU: usize> {
    at_ticks: Vec<SVector<f64, NU>>,
    knots: Vec<f64>,
}

/// `mubar` at tick `k` from the dense table's `knots` when knot `k` is that
/// tick: with one knot per tick (`per_ms = 1`, rates of 1 kHz and above)
/// the knot spacing is the tick's and their times are the same numbers.
fn knot_input<const NU: usize>(knots: &[f64], k: u32, per_ms: f64) -> Option<SVector<f64, NU>> {
    let row = SegmentRecord::knot_row(NU);
    (per_ms == 1.0).then(|| SVector::from_column_slice(&knots[k as usize * row..][..NU]))
}

/// The tick grid: `N` intervals of `1/rate` covering `[t0, tf]`.
pub(crate) fn tick_count(t0: f64, tf: f64, rate_hz: f64) -> u32 {
    ((tf - t0) * rate_hz + 1e-9).floor() as u32
}

/// Build the Bundle of `reference` for `model`, with `gains` and the jump gains of every nominal event.
pub fn build<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    model: &HybridModel<S, NQ, NX, NC, NU>,
    reference: &ExtendedReference<NX, NU>,
    gains: &dyn GainSchedule<NX, NU>,
    jumps: &[EventGains<NX>],
    options: &BuildOptions,
) -> Bundle
where
    S: MechanicalSystem<NQ, NC, NU> + Sync,
{
    let (t0, tf) = (reference.t0, reference.tf);
    let n = tick_count(t0, tf, options.rate_hz);
    let h = 1.0 / options.rate_hz;
    let tick = |k: u32| t0 + k as f64 * h;
    let per_ms = (h / 1e-3).ceil().max(1.0);
    let ff_dt = h / per_ms;
    let m = (n as f64 * per_ms).round() as u32;

    // The per-segment tables and the local-model transitions below are
    // independent: the tables are built on a second thread while this one
    // integrates the transitions (the same arithmetic either way, so the
    // Bundle is bit-identical; Bundle preparation 105 -> see BENCHMARKS.md).
    let build_segments = || -> Vec<SegmentRecord> {
        let keys = reference.keys();
        let segment = |key| reference.segment(key).expect("listed key");
        // The feedforward rows of every segment that has its own
        // (`Segment::input_source`: the others' are the same values).
        let feedforwards: Vec<(SegmentKey, Feedforward<NU>)> = keys
            .iter()
            .filter(|&&key| segment(key).input_source().is_none())
            .map(|&key| {
                let seg = segment(key);
                let mut knots = Vec::with_capacity((m as usize + 1) * SegmentRecord::knot_row(NU));
                for j in 0..=m {
                    let t = t0 + j as f64 * ff_dt;
                    knots.extend(seg.input(t).iter());
                    knots.extend(seg.input_rate(t).iter());
                }
                let at_ticks = (0..=n)
                    .map(|k| knot_input(&knots, k, per_ms).unwrap_or_else(|| seg.input(tick(k))))
                    .collect();
                (key, Feedforward { at_ticks, knots })
            })
            .collect();
        keys.into_iter()
            .map(|key| {
                let seg = segment(key);
                let source = seg.input_source().unwrap_or(key);
                let (_, ff) = feedforwards
                    .iter()
                    .find(|(k, _)| *k == source)
                    .expect("the source of a shared feedforward is a segment of the reference");
                let has_gain = gains.gain(key, t0, &seg.state(t0)).is_some();
                let row = SegmentRecord::tick_row(NX, NU, has_gain);
                let mut rec = SegmentRecord {
                    macro_index: key.macro_index,
                    mode: key.mode.0,
                    has_gain,
                    ticks: Vec::with_capacity((n as usize + 1) * row),
                    ff: ff.knots.clone(),
                };
                for (k, u) in (0..=n).zip(&ff.at_ticks) {
                    let t = tick(k);
                    let a = seg.state(t);
                    rec.ticks.extend(a.iter());
                    rec.ticks.extend(u.iter());
                    if has_gain {
                        let g = gains
                            .gain(key, t, &a)
                            .expect("a feedback segment has a gain at every tick");
                        flat(&g, &mut rec.ticks);
                    }
                }
                rec
            })
            .collect()
    };

    let jump_records = jumps
        .iter()
        .map(|g| JumpRecord {
            individual: g
                .individual
                .iter()
                .map(|ig| GainRecord {
                    from: ig.from.0,
                    guard: ig.guard as u32,
                    to: ig.to.0,
                    gain: flattened(&ig.gain),
                    gamma_dot: ig.gamma_dot,
                    a: ig.a.iter().copied().collect(),
                })
                .collect(),
            sequences: g
                .sequences
                .iter()
                .map(|sg| SequenceRecord {
                    modes: sg.sequence.0.iter().map(|m| m.0).collect(),
                    gain: flattened(&sg.gain),
                })
                .collect(),
        })
        .collect();

    // Local-model transitions per tick. The local model flows on segment
    // (i, after_i) between nominal events i and i+1; a tick containing an
    // event is split there. Runs of ticks on one segment share nodes.
    let events = &reference.events;
    let first = events.first().map_or(Mode::FREE, |e| e.before);
    let key_after = |done: usize| SegmentKey {
        macro_index: done as u32,
        mode: if done == 0 {
            first
        } else {
            events[done - 1].after
        },
    };
    let event_tick = |e: &crate::reference::NominalEvent| {
        ((e.tau - t0) * options.rate_hz - 1e-9).ceil().max(1.0) as u32 - 1
    };
    std::thread::scope(|scope| {
        let segments_thread = scope.spawn(build_segments);
        let mut local = LocalTable {
            ticks: Vec::with_capacity(n as usize * LocalTable::tick_row(NX, NU)),
            splits: Vec::new(),
        };
        let mut k = 0u32;
        for done in 0..=events.len() {
            let key = key_after(done);
            let end = events.get(done).map_or(n, |e| event_tick(e).min(n));
            for t in grid_transitions(model, reference, key, tick(k), h, (end - k) as usize) {
                local.push(&t);
            }
            k = end;
            if let Some(e) = events.get(done).filter(|_| k < n) {
                let pa = transition(model, reference, key, tick(k), e.tau);
                let pb = transition(model, reference, key_after(done + 1), e.tau, tick(k + 1));
                local.push(&pa);
                local.splits.push(SplitRecord {
                    tick: k,
                    event: (done + 1) as u32,
                    phi: flattened(&pb.phi),
                    gamma: flattened(&pb.gamma),
                });
                k += 1;
            }
        }

        let segments = segments_thread
            .join()
            .expect("the segment tables' thread panicked");
        Bundle {
            schema: BUNDLE_SCHEMA,
            scenario_hash: options.scenario_hash,
            scenario_json: options.scenario_json.clone(),
            model: options.model.clone(),
            nx: NX as u32,
            nu: NU as u32,
            nc: NC as u32,
            t0,
            tf,
            rate_hz: options.rate_hz,
            ticks: n,
            ff_dt,
            events: events
                .iter()
                .map(|e| EventRecord {
                    tau: e.tau,
                    before: e.before.0,
                    after: e.after.0,
                })
                .collect(),
            segments,
            jumps: jump_records,
            local,
        }
    })
}
