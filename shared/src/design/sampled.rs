//! The sampled-data design: LQR for the control rate the gains run at.
//!
//! A controller sampling at `t_k` and holding its input to `t_{k+1}` (zero-
//! order hold) sees the local model (4.31) as the discrete system
//!
//! ```text
//! z_{k+1} = A_k z_k + B_k v_k,   A_k = Phi(t_{k+1}, t_k),
//! B_k = int_{t_k}^{t_{k+1}} Phi(t_{k+1}, s) B(s) ds,
//! ```
//!
//! from the variational equation `d/dt [Phi, Gamma] = A [Phi, Gamma] + [0, B]`
//! integrated along the segment's reference
//! ([`crate::homogenization::tick_transitions`], the Bundle's own per-tick
//! transitions; not `expm` of a frozen `A`). The gains minimize
//! `z_N^T Q_f z_N + sum_k h_k (z_k^T Q z_k + v_k^T R v_k)` by the discrete
//! Riccati recursion
//!
//! ```text
//! K_k = (h_k R + B_k^T P_{k+1} B_k)^-1 B_k^T P_{k+1} A_k,
//! P_k = h_k Q + h_k K_k^T R K_k + (A_k - B_k K_k)^T P_{k+1} (A_k - B_k K_k),
//! ```
//!
//! (the Joseph form of `P_k = h Q + A^T P A - A^T P B (h R + B^T P B)^-1 B^T P A`,
//! symmetric by construction). The stage cost `h_k Q`, `h_k R` is the
//! rectangle rule of the continuous cost, not its exact sampled-data integral
//! (which has a cross term `z^T N v`): as `h -> 0` the recursion is a first-
//! order (explicit Euler) discretization of the Riccati differential
//! equation, so `P_k -> P(t_k)` with an error `O(h)` (tested), and the same
//! weights `Q`, `R` mean the same thing at every rate.
//!
//! The grid is the controller's: the ticks `t0 + k / rate` inside a segment,
//! with the segment's ends (`tau`, `tf`) as extra knots, so the first and last
//! interval of a segment may be shorter than a period. (The tick holding
//! `tau` keeps its ante-event input to its end; the design splits it at
//! `tau` like the Bundle's local-model transition does.)

use super::Coordinates;
use crate::homogenization::TickTransition;
use nalgebra::{SMatrix, SVector};

/// The knots of a sampled segment `[from, to]`: `from`, the ticks
/// `t0 + k / rate_hz` strictly inside (by more than 1e-9 of a period), `to`.
pub fn sample_grid(t0: f64, rate_hz: f64, from: f64, to: f64) -> Vec<f64> {
    let h = 1.0 / rate_hz;
    let mut grid = vec![from];
    let mut k = (((from - t0) * rate_hz).floor() as i64).max(0);
    loop {
        // The Bundle's tick times, computed the same way.
        let t = t0 + k as f64 * h;
        if t >= to - 1e-9 * h {
            break;
        }
        if t > from + 1e-9 * h {
            grid.push(t);
        }
        k += 1;
    }
    grid.push(to);
    grid
}

/// The discrete Riccati recursion (module docs) backward from
/// `P_N = p_end` over the intervals of lengths `h` with transitions `steps`
/// (`A_k = phi`, `B_k = gamma`). `inputs` selects the inputs the feedback
/// uses (1) or leaves at zero (0); `r` is `diag R`. Returns `P_0 .. P_N` and
/// `K_0 .. K_{N-1}` (NaN when `h R + B^T P B` is not positive definite on
/// the used inputs).
pub fn discrete_riccati_backward<const NX: usize, const NU: usize>(
    steps: &[TickTransition<NX, NU>],
    h: &[f64],
    q: &SMatrix<f64, NX, NX>,
    r: &SVector<f64, NU>,
    inputs: &SVector<f64, NU>,
    p_end: &SMatrix<f64, NX, NX>,
) -> (Vec<SMatrix<f64, NX, NX>>, Vec<SMatrix<f64, NU, NX>>) {
    assert_eq!(steps.len(), h.len());
    let select = SMatrix::<f64, NU, NU>::from_diagonal(inputs);
    let unused = SMatrix::<f64, NU, NU>::identity() - select;
    let mut p = vec![*p_end];
    let mut k = Vec::with_capacity(steps.len());
    for (step, &h) in steps.iter().zip(h).rev() {
        let next = p[p.len() - 1];
        let a = step.phi;
        let b = step.gamma * select;
        let rd = SMatrix::<f64, NU, NU>::from_diagonal(&(r.component_mul(inputs) * h));
        // `unused` makes the unused inputs' rows of K zero (their B columns are).
        let m = rd + b.transpose() * next * b + unused;
        let gain = m
            .cholesky()
            .map(|c| c.solve(&(b.transpose() * next * a)))
            .unwrap_or_else(|| SMatrix::from_element(f64::NAN));
        let a_cl = a - b * gain;
        let pk = q * h + gain.transpose() * rd * gain + a_cl.transpose() * next * a_cl;
        p.push((pk + pk.transpose()) * 0.5);
        k.push(gain);
    }
    p.reverse();
    k.reverse();
    (p, k)
}

/// The projected transitions of a contact segment: `A_k = pi Phi pi`,
/// `B_k = pi Gamma` on the reduced coordinates of `c` (the constrained
/// directions are held by the constraint and not controlled).
pub fn reduced<const NX: usize, const NU: usize>(
    c: &Coordinates<NX, NU>,
    t: &TickTransition<NX, NU>,
) -> TickTransition<NX, NU> {
    let pi = c.projector;
    TickTransition {
        phi: pi * t.phi * pi,
        gamma: pi * t.gamma,
    }
}
