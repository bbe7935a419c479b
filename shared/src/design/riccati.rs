//! The finite-horizon LQR along the extended reference on the local model
//! (4.31): per measurable segment the Riccati differential equation
//! `-Pdot = A^T P + P A - P B R^-1 B^T P + Q` backward from `P(tf) = Q_f`,
//! with the mode's `A(t) = D1 f`, `B(t) = D2 f` along the segment (4.32), and
//! at the nominal event the jump bound [`JUMP_BOUND`]. The feedback is
//! `v = -K(t) z` with `K = R^-1 B^T P` (B.4); the unspecified modes keep
//! (3.18)/(3.19) (no gain).

use super::sampled::{discrete_riccati_backward, reduced, sample_grid};
use super::table::GainSegment;
use super::{Coordinates, Weights};
use crate::control::GainSchedule;
use crate::homogenization::{EventGains, tick_transitions};
use crate::hybrid::HybridModel;
use crate::model::MechanicalSystem;
use crate::reference::{ExtendedReference, SegmentKey};
use nalgebra::SMatrix;

/// The dominating choice at the jump: `P(tau-) = sum_s G_s^T P(tau+) G_s`
/// over the `c!` sequences. Every term is positive semidefinite, so
/// `P(tau-) >= G_s^T P(tau+) G_s` for each `s`: `V` does not increase across
/// the jump whichever cone `z(tau-)` lies in. (The exact cost-to-go is only
/// piecewise quadratic, `G_s^T P(tau+) G_s` on cone `s`; the certificate
/// reports its margin per cone.)
pub const JUMP_BOUND: &str = "sum over sequences: P(tau-) = sum_s G_s^T P(tau+) G_s";

/// Knot spacing of the designed tables [s] (linear interpolation between knots).
pub const KNOT_STEP: f64 = 2e-3;
/// RK4 steps per knot interval at least (a step of 0.1 ms).
pub const SUBSTEPS: usize = 20;
/// Step doubling accepts a knot interval when its `m`- and `2m`-step
/// solutions differ by at most this relative to `|P|`.
pub const DOUBLING_TOL: f64 = 1e-10;
/// At most this many RK4 steps per knot interval.
pub const MAX_SUBSTEPS: usize = 20_000;

/// Why a design failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DesignError {
    /// Not one nominal event.
    #[error("the gain design handles a reference with one nominal event (this one has {0})")]
    Events(usize),
    /// A measurable segment without feedback in the scenario.
    #[error("segment {0} has no feedback in the scenario's [control]; nothing to design")]
    NoFeedback(String),
    /// The linearization or the Riccati solution is not finite.
    #[error(
        "the Riccati solution of segment {segment} is not finite from t = {t:.4} s backward: the weights ask for gains too high for its RK4 steps (raise --r) or the linearization is singular there"
    )]
    NotFinite {
        /// The segment's mode label.
        segment: String,
        /// Where.
        t: f64,
    },
    /// The constrained directions of a contact mode move along the segment.
    #[error(
        "the constrained directions of mode {0} change along the reference; the reduced coordinates are fixed per segment"
    )]
    MovingConstraints(String),
}

/// `P(t)` at knots from `t_start` to `t_end` (ascending), by classical RK4
/// backward from `P(t_end) = p_end`, at least `substeps` steps per knot
/// interval of at most `knot_step`. `lin(t)` gives `(A(t), B(t))`; `s = B
/// R^-1 B^T` is formed with `r_inv`.
///
/// Backward from its terminal condition the solution first falls, within a
/// millisecond, by orders of magnitude in some entries towards the
/// closed loop's cost-to-go; a fixed 0.1 ms step left a relative error of
/// 1e-8 (mode 00) and 4e-7 (mode 11) there against the exact solution of
/// frozen coefficients. So the knot intervals from the terminal end are
/// step-doubled (`m` and `2m` steps, `m` doubled until they agree to
/// [`DOUBLING_TOL`] relative) until one is accepted at `substeps`; from
/// there on the transient has passed and every interval takes `substeps`.
#[allow(clippy::too_many_arguments)]
pub fn riccati_backward<const NX: usize, const NU: usize, F>(
    mut lin: F,
    q: &SMatrix<f64, NX, NX>,
    r_inv: &SMatrix<f64, NU, NU>,
    t_start: f64,
    t_end: f64,
    p_end: &SMatrix<f64, NX, NX>,
    knot_step: f64,
    substeps: usize,
) -> (Vec<f64>, Vec<SMatrix<f64, NX, NX>>)
where
    F: FnMut(f64) -> (SMatrix<f64, NX, NX>, SMatrix<f64, NX, NU>),
{
    let n = (((t_end - t_start) / knot_step).ceil() as usize).max(1);
    let knot_h = (t_end - t_start) / n as f64;
    let mut at = |t: f64| {
        let (a, b) = lin(t);
        (a, b * r_inv * b.transpose())
    };
    let mut p = *p_end;
    let mut knots = vec![p];
    let mut times = vec![t_end];
    let (mut steps, mut transient) = (substeps, true);
    for i in (0..n).rev() {
        let (lo, hi) = (
            t_start + i as f64 * knot_h,
            t_start + (i + 1) as f64 * knot_h,
        );
        if transient {
            loop {
                let coarse = rk4_interval(&mut at, q, &p, lo, hi, steps);
                let fine = rk4_interval(&mut at, q, &p, lo, hi, 2 * steps);
                let err = (fine - coarse).amax() / fine.amax().max(f64::MIN_POSITIVE);
                // A step too long for the transient overflows: not finite
                // is refined like a large error (at MAX_SUBSTEPS it is left
                // to the caller's check).
                let finite = fine.iter().all(|v| v.is_finite());
                if (finite && err <= DOUBLING_TOL) || 2 * steps > MAX_SUBSTEPS {
                    p = fine;
                    transient = steps > substeps;
                    steps = (steps / 2).max(substeps);
                    break;
                }
                steps *= 2;
            }
        } else {
            p = rk4_interval(&mut at, q, &p, lo, hi, substeps);
        }
        knots.push(p);
        times.push(lo);
    }
    knots.reverse();
    times.reverse();
    (times, knots)
}

/// `P(lo)` from `P(hi) = p` by `steps` classical RK4 steps of
/// `dP/dt = -(A^T P + P A - P S P + Q)`, `at(t) = (A(t), S(t))`.
fn rk4_interval<const NX: usize, F>(
    at: &mut F,
    q: &SMatrix<f64, NX, NX>,
    p: &SMatrix<f64, NX, NX>,
    lo: f64,
    hi: f64,
    steps: usize,
) -> SMatrix<f64, NX, NX>
where
    F: FnMut(f64) -> (SMatrix<f64, NX, NX>, SMatrix<f64, NX, NX>),
{
    let rate = |(a, s): &(SMatrix<f64, NX, NX>, SMatrix<f64, NX, NX>), p: &SMatrix<f64, NX, NX>| {
        -(a.transpose() * p + p * a - p * s * p + q)
    };
    let h = (hi - lo) / steps as f64;
    let mut p = *p;
    let mut upper = at(hi);
    for j in (0..steps).rev() {
        let (t0, t1) = (lo + j as f64 * h, lo + (j + 1) as f64 * h);
        let mid = at(0.5 * (t0 + t1));
        let lower = at(t0);
        let k1 = rate(&upper, &p);
        let k2 = rate(&mid, &(p - k1 * (0.5 * h)));
        let k3 = rate(&mid, &(p - k2 * (0.5 * h)));
        let k4 = rate(&lower, &(p - k3 * h));
        p -= (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        p = (p + p.transpose()) * 0.5;
        upper = lower;
    }
    p
}

/// Design the time-varying LQR gains of `reference` (one nominal event with
/// jump gains `jumps`) on the local model: the post-event segment backward
/// from `P(tf) = Q_f` to `tau`, the jump bound [`JUMP_BOUND`], the
/// ante-event segment backward to `t0`. Each segment acts on its
/// [`Coordinates`] with the inputs of `hand` (the scenario's gains).
///
/// `rate_hz`: `None` designs for continuous control (the Riccati
/// differential equation, knots every [`KNOT_STEP`]); `Some(rate)` for a
/// controller sampling at `rate` with a zero-order hold (the discrete
/// recursion of [`super::sampled`], knots at the controller's ticks).
pub fn design<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    model: &HybridModel<S, NQ, NX, NC, NU>,
    reference: &ExtendedReference<NX, NU>,
    jumps: &EventGains<NX>,
    hand: &dyn GainSchedule<NX, NU>,
    weights: &Weights<NX, NU>,
    rate_hz: Option<f64>,
) -> Result<Vec<GainSegment<NX, NU>>, DesignError>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    if reference.events.len() != 1 {
        return Err(DesignError::Events(reference.events.len()));
    }
    let (t0, tf, tau) = (reference.t0, reference.tf, jumps.tau);
    let ante = SegmentKey {
        macro_index: 0,
        mode: jumps.before,
    };
    let post = SegmentKey {
        macro_index: 1,
        mode: jumps.after,
    };
    let label = |k: SegmentKey| k.mode.label(jumps.guards);
    let coordinates = |key: SegmentKey, t: f64| {
        let alpha = reference.state(key, t);
        let k = hand
            .gain(key, t, &alpha)
            .ok_or_else(|| DesignError::NoFeedback(label(key)))?;
        Ok::<_, DesignError>(Coordinates::of(model, key.mode, &alpha, &k))
    };
    let post_c = coordinates(post, tau)?;
    if (coordinates(post, tf)?.projector - post_c.projector).amax() > 1e-6 {
        return Err(DesignError::MovingConstraints(label(post)));
    }
    let ante_c = coordinates(ante, t0)?;

    let not_finite = |key: SegmentKey, times: &[f64], p: &[SMatrix<f64, NX, NX>]| match p
        .iter()
        .rposition(|p| !p.iter().all(|v| v.is_finite()))
    {
        Some(j) => Err(DesignError::NotFinite {
            segment: label(key),
            t: times[j],
        }),
        None => Ok(()),
    };
    let continuous = |key: SegmentKey,
                      c: &Coordinates<NX, NU>,
                      from: f64,
                      to: f64,
                      p_end: SMatrix<f64, NX, NX>| {
        let pi = c.projector;
        let r_inv = c.input_weight_inverse(&weights.r);
        let lin = |t: f64| {
            let l = model.linearize(key.mode, &reference.state(key, t), &reference.input(key, t));
            (pi * l.a * pi, pi * l.b)
        };
        let q = pi * weights.q_matrix() * pi;
        let (times, p) = riccati_backward(
            lin,
            &q,
            &r_inv,
            from,
            to,
            &(pi * p_end * pi),
            KNOT_STEP,
            SUBSTEPS,
        );
        not_finite(key, &times, &p)?;
        let k = times
            .iter()
            .zip(&p)
            .map(|(&t, p)| {
                let l =
                    model.linearize(key.mode, &reference.state(key, t), &reference.input(key, t));
                r_inv * (pi * l.b).transpose() * p
            })
            .collect();
        Ok(GainSegment::new(key, times, k, p))
    };
    let sampled = |rate: f64,
                   key: SegmentKey,
                   c: &Coordinates<NX, NU>,
                   from: f64,
                   to: f64,
                   p_end: SMatrix<f64, NX, NX>| {
        let pi = c.projector;
        let times = sample_grid(t0, rate, from, to);
        let steps: Vec<_> = tick_transitions(model, reference, key, &times)
            .iter()
            .map(|t| reduced(c, t))
            .collect();
        let h: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
        let q = pi * weights.q_matrix() * pi;
        let (p, mut k) =
            discrete_riccati_backward(&steps, &h, &q, &weights.r, &c.inputs, &(pi * p_end * pi));
        not_finite(key, &times, &p)?;
        // The last knot holds the last interval's gain (held past the span).
        k.push(k[k.len() - 1]);
        Ok(GainSegment::new(key, times, k, p))
    };
    let segment = |key: SegmentKey,
                   c: &Coordinates<NX, NU>,
                   from: f64,
                   to: f64,
                   p_end: SMatrix<f64, NX, NX>| match rate_hz {
        None => continuous(key, c, from, to, p_end),
        Some(rate) => sampled(rate, key, c, from, to, p_end),
    };
    let post_seg = segment(post, &post_c, tau, tf, weights.qf_matrix())?;
    let p_plus = post_seg.p_at(tau);
    let p_minus: SMatrix<f64, NX, NX> = jumps
        .sequences
        .iter()
        .map(|s| s.gain.transpose() * p_plus * s.gain)
        .sum();
    let ante_seg = segment(ante, &ante_c, t0, tau, p_minus)?;
    Ok(vec![ante_seg, post_seg])
}
