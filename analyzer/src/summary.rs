//! The analyzer's end-of-run summary.

use crate::{Counters, Hop, Latency, Percentiles, TraceRow};
use std::collections::BTreeMap;

/// What a run showed.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Ticks analysed.
    pub ticks: u64,
    /// What arrived.
    pub counters: Counters,
    /// Latency percentiles per hop [us].
    pub latency_us: BTreeMap<&'static str, Percentiles>,
    /// `|e_R|` at the last tick.
    pub e_r_final: f64,
    /// `|e_R|` at 1.2, 1.8 and 3.0 s (nearest ticks).
    pub e_r_at: BTreeMap<String, f64>,
    /// `|e_R - eps z|` at 1.2, 1.8 and 3.0 s.
    pub prediction_error_at: BTreeMap<String, f64>,
    /// Largest `|e_R - eps z|` after the last nominal event completed.
    pub prediction_error_max_after_impact: f64,
    /// `max |e_C| / max |e_R|` over the run: above 1 when the Euclidean error peaks (3.2).
    pub peak_ratio_euclid_over_rs: f64,
    /// When each nominal event was completed by the plant (NaN if it was not).
    pub final_impact_times: Vec<f64>,
    /// Times the local model was re-initialized from the current error.
    pub reinitialized: u32,
}

fn at(trace: &[TraceRow], t: f64, f: impl Fn(&TraceRow) -> f64) -> f64 {
    trace
        .iter()
        .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()))
        .filter(|r| (r.t - t).abs() < 0.5e-3 + 1e-12)
        .map_or(f64::NAN, f)
}

impl Summary {
    /// Summarize a trace.
    pub fn new(
        trace: &[TraceRow],
        counters: &Counters,
        latency: &Latency,
        final_impacts: &[f64],
        reinitialized: u32,
    ) -> Self {
        let latency_us = Hop::ALL
            .iter()
            .map(|h| (h.key(), latency.percentiles(*h)))
            .collect();
        let done = final_impacts
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let max_rs = trace
            .iter()
            .filter(|r| !r.unspecified)
            .map(|r| r.e_r)
            .fold(0.0, f64::max);
        let max_euclid = trace.iter().map(|r| r.e_euclid).fold(0.0, f64::max);
        let times = [1.2, 1.8, 3.0];
        Self {
            ticks: trace.len() as u64,
            counters: *counters,
            latency_us,
            e_r_final: trace.last().map_or(f64::NAN, |r| r.e_r),
            e_r_at: times
                .iter()
                .map(|&t| (format!("{t:.1}"), at(trace, t, |r| r.e_r)))
                .collect(),
            prediction_error_at: times
                .iter()
                .map(|&t| (format!("{t:.1}"), at(trace, t, |r| r.prediction_error)))
                .collect(),
            prediction_error_max_after_impact: trace
                .iter()
                .filter(|r| r.t > done && r.prediction_error.is_finite())
                .map(|r| r.prediction_error)
                .fold(f64::NAN, f64::max),
            peak_ratio_euclid_over_rs: if max_rs > 0.0 {
                max_euclid / max_rs
            } else {
                f64::NAN
            },
            final_impact_times: final_impacts.to_vec(),
            reinitialized,
        }
    }
}
