//! Moreau-Jean time-stepping (Appendix F.2, [34]) for the same mechanical
//! system, used to cross-check the event-based simulator.
//!
//! Midpoint scheme with inelastic Newton impact law at velocity level:
//!
//! ```text
//! q_M     = q_k + h/2 v_k
//! M(q_M) (v_{k+1} - v_k) = h (H(q_M, v_k) + S(q_M) u) + W(q_M) Lambda
//! 0 <= W_i(q_M)^T v_{k+1} ⟂ Lambda_i >= 0   for every i with h_i(q_M) <= 0
//! q_{k+1} = q_M + h/2 v_{k+1}
//! ```
//!
//! The contact problem is a linear complementarity problem with the
//! Delassus matrix `G = W^T M^-1 W`; it is solved exactly by enumerating the
//! subsets of the active contacts ([`impact_lcp`]), instead of the thesis's
//! proximal-point fixed-point iteration (tolerance 1e-8), which converges to
//! the same unique solution. Unlike the event-based model with held
//! contacts, contacts may open here (no Assumption 3.2).

use super::complementarity::impact_lcp;
use super::event::InputLaw;
use crate::hybrid::{HybridModel, Mode};
use crate::math::SpdFactor;
use crate::model::MechanicalSystem;
use nalgebra::SVector;

/// A Moreau-Jean integrator with a fixed step.
#[derive(Debug, Clone)]
pub struct MoreauJean<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize> {
    /// The system.
    pub model: HybridModel<S, NQ, NX, NC, NU>,
    /// Time step [s].
    pub h: f64,
}

impl<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
    MoreauJean<S, NQ, NX, NC, NU>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    /// One step from `(t, x)`; returns the new state, the set of contacts
    /// that transmitted an impulse and the contact impulses `Lambda` over the
    /// step (divide by `h` for the mean contact force).
    pub fn step<I: InputLaw<NX, NU>>(
        &self,
        t: f64,
        x: &SVector<f64, NX>,
        mode: Mode,
        input: &I,
    ) -> (SVector<f64, NX>, Mode, SVector<f64, NC>) {
        let sys = &self.model.system;
        let (q, v) = HybridModel::<S, NQ, NX, NC, NU>::split(x);
        let qm = q + v * (0.5 * self.h);
        let u = input.input(t + 0.5 * self.h, x, mode);
        let m =
            SpdFactor::new(&sys.mass_matrix(&qm)).expect("mass matrix must be positive definite");
        let v_free = v + m.solve(&(sys.bias_forces(&qm, &v) + sys.input_matrix(&qm) * u)) * self.h;
        let gap = sys.contact_distances(&qm);
        let active = (0..NC)
            .filter(|&i| gap[i] <= 0.0)
            .fold(Mode::FREE, |a, i| a.union(Mode::guard(i)));
        let (pushing, dv, impulses) = impact_lcp(&self.model, active, &qm, &v_free);
        let v_next = v_free + dv;
        let q_next = qm + v_next * (0.5 * self.h);
        (
            HybridModel::<S, NQ, NX, NC, NU>::join(&q_next, &v_next),
            pushing,
            impulses,
        )
    }

    /// Simulate from `(t0, x0)` to `t1`, returning the state after every step.
    pub fn simulate<I: InputLaw<NX, NU>>(
        &self,
        t0: f64,
        x0: &SVector<f64, NX>,
        t1: f64,
        input: &I,
    ) -> Vec<(f64, SVector<f64, NX>)> {
        let n = ((t1 - t0) / self.h).round() as usize;
        let mut out = Vec::with_capacity(n + 1);
        let (mut x, mut mode) = (*x0, Mode::FREE);
        out.push((t0, x));
        for k in 0..n {
            let t = t0 + k as f64 * self.h;
            let (xn, m, _) = self.step(t, &x, mode, input);
            x = xn;
            mode = m;
            out.push((t0 + (k + 1) as f64 * self.h, x));
        }
        out
    }
}
