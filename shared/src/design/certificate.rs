//! A certificate that a gain schedule stabilizes the closed-loop positive
//! homogenization with `V(t, z) = z^T P(t) z` (Section 6.2, last paragraph):
//!
//! * flow: `Vdot = z^T M z` with `M = Pdot + A_cl^T P + P A_cl`, `A_cl = A - B K`,
//!   negative definite along each measurable segment, checked on a 1 ms
//!   grid, refined 16-fold inside the cells where the margin is nearest to 0;
//! * jump: `G_s^T P(tau+) G_s - P(tau-)` negative semidefinite for each of
//!   the `c!` sequences `s` (every cone).
//!
//! For a table designed for sampled control (`rate_hz`) the flow condition
//! is the per-step decrease `A_cl,k^T P_{k+1} A_cl,k - P_k <= 0` on the
//! zero-order-hold discretization over each period ([`step_margin`]).
//!
//! In a contact mode both are posed on the reduced coordinates
//! ([`Coordinates`]): the constrained directions are zeroed by the jump map
//! and then held by the constraint. The margins are normalized so that they
//! compare across segments and gains: the flow margin `lambda_max(M) /
//! lambda_max(P)` [1/s] bounds `Vdot <= margin V`, the jump margin
//! `lambda_max(G^T P+ G - P-) / lambda_max(P-)` bounds `V(tau+) <= (1 +
//! margin) V(tau-)`. Negative holds, positive fails.
//!
//! `P` comes from a [`Candidate`]: a designed table's Riccati cost-to-go,
//! or for any gains (the hand gains) the frozen-time closed-loop Lyapunov
//! equation `A_cl(t)^T P + P A_cl(t) = -Q`.
//!
//! What it proves: `V` decreases along the local model (4.31) (first order
//! in eps) on `[t0, tf]` in every cone. What it does not: anything about
//! the plant beyond first order in eps; that is checked by simulation.

use super::{Coordinates, GainTable};
use crate::control::GainSchedule;
use crate::homogenization::{EventGains, tick_transitions};
use crate::hybrid::HybridModel;
use crate::model::MechanicalSystem;
use crate::reference::{ExtendedReference, SegmentKey};
use nalgebra::{DMatrix, SMatrix};

/// Grid spacing of the flow check [s].
pub const FLOW_GRID: f64 = 1e-3;
/// Sub-points per grid cell where the margin is refined.
pub const REFINE: usize = 16;
/// The number of grid cells, those with the margins nearest to 0, refined.
pub const REFINE_CELLS: usize = 8;
/// Jump margins up to this (rounding of products of singular matrices) hold.
pub const JUMP_TOL: f64 = 1e-9;

/// Where `P(t)` comes from.
#[derive(Debug, Clone, Copy)]
pub enum Candidate<'a, const NX: usize, const NU: usize> {
    /// A designed table's `P(t)` (the Riccati cost-to-go).
    Table(&'a GainTable<NX, NU>),
    /// The frozen-time Lyapunov equation `A_cl(t)^T P + P A_cl(t) = -Q` on
    /// the reduced coordinates, with this diagonal `Q`.
    Frozen(&'a SMatrix<f64, NX, NX>),
}

/// The flow margin of one segment.
#[derive(Debug, Clone, PartialEq)]
pub struct FlowMargin {
    /// The segment's mode label.
    pub segment: String,
    /// The largest normalized `lambda_max(M)` [1/s] (positive: fails).
    pub margin: f64,
    /// Where.
    pub worst_t: f64,
    /// Whether `P` is positive definite on the whole segment.
    pub definite: bool,
}

/// The jump margin of one sequence (one cone).
#[derive(Debug, Clone, PartialEq)]
pub struct JumpMargin {
    /// The sequence, e.g. `11<-01<-00`.
    pub sequence: String,
    /// `lambda_max(G_s^T P(tau+) G_s - P(tau-)) / lambda_max(P(tau-))`.
    pub margin: f64,
}

/// The certificate.
#[derive(Debug, Clone, PartialEq)]
pub struct Certificate {
    /// Per measurable segment.
    pub flow: Vec<FlowMargin>,
    /// Per sequence.
    pub jump: Vec<JumpMargin>,
    /// Every flow margin < 0 and every jump margin <= [`JUMP_TOL`].
    pub certified: bool,
    /// The worst place in one line.
    pub worst: String,
    /// The control rate of a sampled table [Hz]: the flow margins are then
    /// per-step decreases ([`step_margin`]); `None`: continuous flow.
    pub rate_hz: Option<f64>,
}

fn dense<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_column_slice(R, C, m.as_slice())
}

/// The symmetric solution of `A^T P + P A = -Q` (by the Kronecker form).
fn lyapunov(a: &DMatrix<f64>, q: &DMatrix<f64>) -> DMatrix<f64> {
    let r = a.nrows();
    let id = DMatrix::<f64>::identity(r, r);
    let l = id.kronecker(&a.transpose()) + a.transpose().kronecker(&id);
    let rhs = DMatrix::from_column_slice(r * r, 1, (-q).as_slice());
    let x = l
        .lu()
        .solve(&rhs)
        .unwrap_or_else(|| DMatrix::from_element(r * r, 1, f64::NAN));
    let p = DMatrix::from_column_slice(r, r, x.as_slice());
    (&p + p.transpose()) * 0.5
}

/// `(lambda_min, lambda_max)` of a symmetric matrix (NaN when not finite).
fn extremes(m: &DMatrix<f64>) -> (f64, f64) {
    if !m.iter().all(|v| v.is_finite()) {
        return (f64::NAN, f64::NAN);
    }
    let e = ((m + m.transpose()) * 0.5).symmetric_eigenvalues();
    (e.min(), e.max())
}

/// The normalized flow margin of `(P, M)`: `lambda_max(M) / lambda_max(P)`
/// when `P` is positive definite, else the larger of `lambda_max(M)` and
/// `-lambda_min(P)` over `|P|` (positive).
pub(super) fn flow_margin(p: &DMatrix<f64>, m: &DMatrix<f64>) -> (f64, bool) {
    let (pmin, pmax) = extremes(p);
    let (_, mmax) = extremes(m);
    if !(pmin.is_finite() && mmax.is_finite()) {
        return (f64::INFINITY, false);
    }
    if pmin > 0.0 {
        (mmax / pmax, true)
    } else {
        let scale = pmax.abs().max(pmin.abs()).max(f64::MIN_POSITIVE);
        (mmax.max(-pmin).max(f64::MIN_POSITIVE) / scale, false)
    }
}

struct Segment<'a, const NX: usize, const NU: usize> {
    key: SegmentKey,
    coordinates: Coordinates<NX, NU>,
    candidate: Candidate<'a, NX, NU>,
}

impl<const NX: usize, const NU: usize> Segment<'_, NX, NU> {
    /// `P` on the reduced coordinates at `t`, given `A_cl` there and
    /// (for the frozen candidate) at `t +- DELTA`.
    fn p(
        &self,
        t: f64,
        a_cl: &dyn Fn(f64) -> SMatrix<f64, NX, NX>,
    ) -> (DMatrix<f64>, DMatrix<f64>) {
        let c = &self.coordinates;
        match self.candidate {
            Candidate::Table(table) => {
                let s = table.segment(self.key).expect("checked by certify");
                (c.reduce(&s.p_at(t)), c.reduce(&s.p_rate(t)))
            }
            Candidate::Frozen(q) => {
                const DELTA: f64 = 1e-5;
                let q = c.reduce(q);
                let at = |t| lyapunov(&c.reduce(&a_cl(t)), &q);
                let rate = (at(t + DELTA) - at(t - DELTA)) / (2.0 * DELTA);
                (at(t), rate)
            }
        }
    }
}

/// Certify `gains` on the local model of `reference` (one nominal event with
/// jump gains `jumps`) with `V = z^T P z`, `P` from `candidate`.
pub fn certify<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    model: &HybridModel<S, NQ, NX, NC, NU>,
    reference: &ExtendedReference<NX, NU>,
    jumps: &EventGains<NX>,
    gains: &dyn GainSchedule<NX, NU>,
    candidate: Candidate<'_, NX, NU>,
) -> Certificate
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    let (t0, tf, tau) = (reference.t0, reference.tf, jumps.tau);
    let keys = [
        (
            SegmentKey {
                macro_index: 0,
                mode: jumps.before,
            },
            t0,
            tau,
        ),
        (
            SegmentKey {
                macro_index: 1,
                mode: jumps.after,
            },
            tau,
            tf,
        ),
    ];
    let label = |k: SegmentKey| k.mode.label(jumps.guards);
    let a_cl = |key: SegmentKey, t: f64| {
        let alpha = reference.state(key, t);
        let l = model.linearize(key.mode, &alpha, &reference.input(key, t));
        match gains.gain(key, t, &alpha) {
            Some(k) => l.a - l.b * k,
            None => l.a,
        }
    };
    let segments: Vec<Segment<NX, NU>> = keys
        .iter()
        .map(|&(key, from, _)| {
            let alpha = reference.state(key, from);
            let k = gains.gain(key, from, &alpha).unwrap_or_else(SMatrix::zeros);
            Segment {
                key,
                coordinates: Coordinates::of(model, key.mode, &alpha, &k),
                candidate,
            }
        })
        .collect();

    let rate_hz = match candidate {
        Candidate::Table(t) => t.rate_hz,
        Candidate::Frozen(_) => None,
    };
    let mut flow = Vec::new();
    for (seg, &(key, from, to)) in segments.iter().zip(&keys) {
        if let (Candidate::Table(t), Some(_)) = (candidate, rate_hz) {
            let table = t.segment(key).expect("checked by certify");
            flow.push(step_margin(
                model,
                reference,
                &seg.coordinates,
                table,
                label(key),
            ));
            continue;
        }
        let a = |t: f64| a_cl(key, t);
        let margin_at = |t: f64| {
            let (p, p_rate) = seg.p(t, &a);
            let ar = seg.coordinates.reduce(&a(t));
            let m = p_rate + ar.transpose() * &p + &p * ar;
            flow_margin(&p, &m)
        };
        let n = (((to - from) / FLOW_GRID).ceil() as usize).max(1);
        let cell = (to - from) / n as f64;
        let mut worst = (f64::NEG_INFINITY, from, true);
        let mut definite = true;
        let mut consider = |t: f64, worst: &mut (f64, f64, bool)| {
            let (m, d) = margin_at(t);
            definite &= d;
            if m.is_nan() || m > worst.0 {
                *worst = (m, t, d);
            }
            m
        };
        let coarse: Vec<f64> = (0..n)
            .map(|j| consider(from + (j as f64 + 0.5) * cell, &mut worst))
            .collect();
        // Refine the cells nearest to 0 (the REFINE_CELLS highest coarse
        // margins) inside the cell only: a segment's end point is the event
        // tau, where P(tau-) is the jump bound (semidefinite, checked by the
        // jump part), not a point of the flow.
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| coarse[b].total_cmp(&coarse[a]));
        for &j in order.iter().take(REFINE_CELLS) {
            for i in 1..REFINE {
                consider(
                    from + (j as f64 + i as f64 / REFINE as f64) * cell,
                    &mut worst,
                );
            }
        }
        flow.push(FlowMargin {
            segment: label(key),
            margin: worst.0,
            worst_t: worst.1,
            definite,
        });
    }

    // The jump at tau, on the full pre-event state.
    let full = |seg: &Segment<NX, NU>, t: f64| {
        let (p, _) = seg.p(t, &|s| a_cl(seg.key, s));
        seg.coordinates.embed(&p)
    };
    let (p_minus, p_plus) = (full(&segments[0], tau), full(&segments[1], tau));
    let (_, scale) = extremes(&dense(&p_minus));
    let jump: Vec<JumpMargin> = jumps
        .sequences
        .iter()
        .map(|s| {
            let j = s.gain.transpose() * p_plus * s.gain - p_minus;
            JumpMargin {
                sequence: s.sequence.notation(jumps.guards),
                margin: extremes(&dense(&j)).1 / scale,
            }
        })
        .collect();

    let worst_flow = flow
        .iter()
        .max_by(|a, b| a.margin.total_cmp(&b.margin))
        .expect("two segments");
    let worst_jump = jump.iter().max_by(|a, b| a.margin.total_cmp(&b.margin));
    let flow_ok = flow.iter().all(|f| f.margin < 0.0);
    let jump_ok = jump.iter().all(|j| j.margin <= JUMP_TOL);
    let describe_flow = |f: &FlowMargin| {
        format!(
            "{} in mode {} at t = {:.4} s: margin {:+.4e} {}{}",
            if rate_hz.is_some() { "step" } else { "flow" },
            f.segment,
            f.worst_t,
            f.margin,
            if rate_hz.is_some() { "per step" } else { "/s" },
            if f.definite {
                ""
            } else {
                " (P is not positive definite there)"
            }
        )
    };
    let worst = match worst_jump {
        Some(j) if !jump_ok && (flow_ok || j.margin > worst_flow.margin) => {
            format!("jump in cone {}: margin {:+.4e}", j.sequence, j.margin)
        }
        _ => describe_flow(worst_flow),
    };
    Certificate {
        flow,
        jump,
        certified: flow_ok && jump_ok,
        worst,
        rate_hz,
    }
}

/// The per-step decrease of a sampled table on one segment: on each knot
/// interval `[t_k, t_{k+1}]` (the controller's period, [`super::sampled`])
/// `A_cl = Phi - Gamma K_k` (the zero-order hold of the local model, from
/// the variational equation) and `A_cl^T P_{k+1} A_cl - P_k` negative
/// definite on the reduced coordinates; margin `lambda_max / lambda_max(P_k)`,
/// so that `V_{k+1} <= (1 + margin) V_k`. The worst interval is named by
/// its start `t_k`.
fn step_margin<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    model: &HybridModel<S, NQ, NX, NC, NU>,
    reference: &ExtendedReference<NX, NU>,
    c: &Coordinates<NX, NU>,
    table: &super::GainSegment<NX, NU>,
    segment: String,
) -> FlowMargin
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    let steps = tick_transitions(model, reference, table.key, &table.times);
    let mut worst = (f64::NEG_INFINITY, table.times[0]);
    let mut definite = true;
    for (j, step) in steps.iter().enumerate() {
        let a_cl = c.reduce(&(step.phi - step.gamma * table.k[j]));
        let (p, next) = (c.reduce(&table.p[j]), c.reduce(&table.p[j + 1]));
        let m = a_cl.transpose() * next * &a_cl - &p;
        let (margin, d) = flow_margin(&p, &m);
        definite &= d;
        if margin.is_nan() || margin > worst.0 {
            worst = (margin, table.times[j]);
        }
    }
    FlowMargin {
        segment,
        margin: worst.0,
        worst_t: worst.1,
        definite,
    }
}
