//! What the study measures: per episode from the plant's samples and the
//! analyzer's trace, per grid cell over its episodes, and the latency
//! budget per rate and controller.
//!
//! The error is the mode-matched `|e_R| = |x - alphabar|` (3.16) for both
//! controllers: the distance to the extended reference of the plant's own
//! mode, which is what tracking means after an impact whatever the
//! controller feeds back (the classic controller feeds back the Euclidean
//! error to the non-extended reference, which peaks when the impact times
//! do not match).

use crate::inprocess::Outcome;
use refspread::sim::SimError;
use refspread::wire::{StateSample, flags};
use refspread_plant::PlantError;

/// Length of the window after the first impact in which the peaks of
/// `|e_R|` and `|u|` are taken [s].
pub const PEAK_WINDOW_S: f64 = 0.2;

/// One episode's measurements.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeMetrics {
    /// The plant stayed in its validity domain (on the plank) to `tf`.
    pub reached_tf: bool,
    /// The plant left the validity domain (the block left the plank).
    pub left_domain: bool,
    /// `|e_R|(tf)` (NaN when the episode did not reach `tf`).
    pub e_final: f64,
    /// Time of the first impact (NaN when there was none).
    pub first_impact: f64,
    /// Peak `|e_R|` over `[first impact, first impact + 0.2 s]`.
    pub peak_e: f64,
    /// Peak `|u|` (total input, feedforward plus feedback, at the tick
    /// starts) over the same window.
    pub peak_u: f64,
    /// Smallest contact force of a closed contact over the episode
    /// (`+inf` when no contact closed).
    pub min_contact_force: f64,
    /// Ticks the actuator limits clipped.
    pub saturated_ticks: u64,
}

/// [`EpisodeMetrics`] taken while the episode runs, sample by sample (the
/// study keeps no samples).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeTally {
    first_impact: f64,
    peak_e: f64,
    peak_u: f64,
    min_contact_force: f64,
    saturated_ticks: u64,
    /// `|e_R|` of the last sample.
    last_e: f64,
}

impl Default for EpisodeTally {
    fn default() -> Self {
        EpisodeTally {
            first_impact: f64::NAN,
            peak_e: f64::NAN,
            peak_u: f64::NAN,
            min_contact_force: f64::INFINITY,
            saturated_ticks: 0,
            last_e: f64::NAN,
        }
    }
}

impl EpisodeTally {
    /// The next plant sample and its mode-matched `|e_R|` (3.16).
    pub fn observe<const NX: usize, const NU: usize>(&mut self, s: &StateSample<NX, NU>, e_r: f64) {
        if self.first_impact.is_nan() && s.n_events > 0 {
            self.first_impact = s.events[0].t;
        }
        // Samples before the first impact are before it in time: the window
        // is open from the sample that reports it on.
        if s.t >= self.first_impact && s.t <= self.first_impact + PEAK_WINDOW_S {
            self.peak_e = self.peak_e.max(e_r);
            let u = s.u_applied.iter().map(|v| v * v).sum::<f64>().sqrt();
            self.peak_u = self.peak_u.max(u);
        }
        self.min_contact_force = self.min_contact_force.min(s.min_contact_force);
        if s.flags & flags::SATURATED != 0 {
            self.saturated_ticks += 1;
        }
        self.last_e = e_r;
    }

    /// The episode ended, early with `error` if it did.
    pub fn finish(self, error: Option<&PlantError>) -> EpisodeMetrics {
        let reached_tf = error.is_none();
        EpisodeMetrics {
            reached_tf,
            left_domain: matches!(error, Some(PlantError::Simulation(SimError::Domain { .. }))),
            e_final: if reached_tf { self.last_e } else { f64::NAN },
            first_impact: self.first_impact,
            peak_e: self.peak_e,
            peak_u: self.peak_u,
            min_contact_force: self.min_contact_force,
            saturated_ticks: self.saturated_ticks,
        }
    }
}

impl EpisodeMetrics {
    /// Measure a recorded episode: its samples with the analyzer's `|e_R|`.
    pub fn of<const NX: usize, const NU: usize>(out: &Outcome<NX, NU>) -> Self {
        let mut tally = EpisodeTally::default();
        for (s, r) in out.samples.iter().zip(&out.trace) {
            tally.observe(s, r.e_r);
        }
        tally.finish(out.error.as_ref())
    }

    /// Converged: on the plank to `tf` with `|e_R|(tf) <= below`.
    pub fn converged(&self, below: f64) -> bool {
        self.reached_tf && self.e_final <= below
    }
}

/// A grid cell's summary over its episodes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellMetrics {
    /// Episodes.
    pub episodes: usize,
    /// Fraction converged ([`EpisodeMetrics::converged`]).
    pub success_rate: f64,
    /// p50 of `|e_R|(tf)` over the episodes that reached `tf` (NaN if none did).
    pub e_final_p50: f64,
    /// Largest `|e_R|(tf)` over the episodes that reached `tf`.
    pub e_final_max: f64,
    /// p50 of the peak `|e_R|` after the first impact.
    pub peak_e_p50: f64,
    /// p50 of the peak `|u|` after the first impact.
    pub peak_u_p50: f64,
    /// Smallest contact force over all episodes.
    pub min_contact_force: f64,
    /// Episodes that left the plank.
    pub left_domain: usize,
}

/// The p50 of the finite values (the mean of the two middle ones for an
/// even count); NaN when there are none.
pub fn median(values: impl IntoIterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

impl CellMetrics {
    /// Summarize a cell's episodes.
    pub fn of(episodes: &[EpisodeMetrics], converged_below: f64) -> Self {
        let n = episodes.len();
        let ok = episodes
            .iter()
            .filter(|e| e.converged(converged_below))
            .count();
        CellMetrics {
            episodes: n,
            success_rate: if n == 0 {
                f64::NAN
            } else {
                ok as f64 / n as f64
            },
            e_final_p50: median(episodes.iter().map(|e| e.e_final)),
            e_final_max: episodes
                .iter()
                .map(|e| e.e_final)
                .filter(|x| x.is_finite())
                .fold(f64::NAN, f64::max),
            peak_e_p50: median(episodes.iter().map(|e| e.peak_e)),
            peak_u_p50: median(episodes.iter().map(|e| e.peak_u)),
            min_contact_force: episodes
                .iter()
                .map(|e| e.min_contact_force)
                .fold(f64::INFINITY, f64::min),
            left_domain: episodes.iter().filter(|e| e.left_domain).count(),
        }
    }
}

/// Success rate a delay must reach to be inside the latency budget.
pub const BUDGET_SUCCESS: f64 = 0.95;

/// The latency budget of one rate and controller: the largest grid delay
/// up to which every grid delay (from the smallest on) converges in at
/// least 95 % of the episodes; `None` when the smallest delay already
/// fails. `success[i]` belongs to `delays[i]` (increasing).
pub fn budget(delays: &[f64], success: &[f64]) -> Option<f64> {
    delays
        .iter()
        .zip(success)
        .take_while(|(_, s)| **s >= BUDGET_SUCCESS)
        .map(|(d, _)| *d)
        .last()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ep(e_final: f64, left: bool) -> EpisodeMetrics {
        EpisodeMetrics {
            reached_tf: !left,
            left_domain: left,
            e_final: if left { f64::NAN } else { e_final },
            first_impact: 1.0,
            peak_e: e_final * 10.0,
            peak_u: 100.0 + e_final,
            min_contact_force: 5.0 - e_final,
            saturated_ticks: 0,
        }
    }

    #[test]
    fn a_cell_counts_successes_and_takes_medians_of_what_reached_tf() {
        let eps = [
            ep(0.1, false),
            ep(0.3, false),
            ep(0.2, false),
            ep(9.0, true),
        ];
        let c = CellMetrics::of(&eps, 0.25);
        assert_eq!(c.episodes, 4);
        assert_eq!(
            c.success_rate, 0.5,
            "0.1 and 0.2 converged; 0.3 not; one left"
        );
        assert_eq!(c.e_final_p50, 0.2);
        assert_eq!(c.e_final_max, 0.3);
        assert_eq!(c.left_domain, 1);
        assert_eq!(
            c.min_contact_force,
            5.0 - 9.0,
            "over every episode, the one that left too"
        );
        assert_eq!(median([4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median([f64::NAN]).is_nan());
    }

    #[test]
    fn the_budget_is_the_last_delay_of_the_passing_run_from_zero() {
        let d = [0.0, 1.0, 2.0, 3.0];
        assert_eq!(budget(&d, &[1.0, 0.95, 0.9, 1.0]), Some(1.0));
        assert_eq!(budget(&d, &[1.0, 1.0, 1.0, 1.0]), Some(3.0));
        assert_eq!(budget(&d, &[0.5, 1.0, 1.0, 1.0]), None);
    }
}
