//! Feedforward by inverse dynamics of the constrained system: given a
//! desired motion `(q, v, vdot)` on which the contacts of `mode` stay closed,
//! find the inputs (along chosen input directions) and contact forces with
//! `M vdot - H = S u + W lambda`, as in (D.13)-(D.17) where the contact phase
//! uses `F_1, F_2` and `tau_rot = 0` (D.14).

use crate::hybrid::Mode;
use crate::math::{Real, lu_solve};
use crate::model::MechanicalSystem;
use nalgebra::{SMatrix, SVector};

/// Inputs `u` (zero outside `channels`) that realise `vdot` with the contacts
/// of `mode` closed, and the contact forces. Requires
/// `channels.len() + closed contacts == NQ` (a square problem).
pub fn constrained_inverse_dynamics<S, const NQ: usize, const NC: usize, const NU: usize>(
    sys: &S,
    q: &SVector<f64, NQ>,
    v: &SVector<f64, NQ>,
    vdot: &SVector<f64, NQ>,
    mode: Mode,
    channels: &[usize],
) -> Option<(SVector<f64, NU>, SVector<f64, NC>)>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    let s = sys.input_matrix(q);
    let mut a = SMatrix::<f64, NQ, NQ>::zeros();
    for (col, &ch) in channels.iter().take(NQ).enumerate() {
        a.set_column(col, &s.column(ch));
    }
    let (sol, lambda) = solve_with_contacts(sys, q, v, vdot, mode, a, channels.len())?;
    let mut u = SVector::<f64, NU>::zeros();
    for (k, &ch) in channels.iter().enumerate() {
        u[ch] = sol[k];
    }
    Some((u, lambda))
}

/// Inputs `u = B w` along the `K` input directions `B` (columns of an
/// `NU x K` matrix) that realise `vdot` with the contacts of `mode` closed,
/// and the contact forces; generic over [`Real`], so the rate of a
/// feedforward follows from dual numbers in time. Requires
/// `K + closed contacts == NQ`.
pub fn inverse_dynamics_along<
    S,
    T,
    const NQ: usize,
    const NC: usize,
    const NU: usize,
    const K: usize,
>(
    sys: &S,
    q: &SVector<T, NQ>,
    v: &SVector<T, NQ>,
    vdot: &SVector<T, NQ>,
    mode: Mode,
    directions: &SMatrix<T, NU, K>,
) -> Option<(SVector<T, NU>, SVector<T, NC>)>
where
    S: MechanicalSystem<NQ, NC, NU>,
    T: Real,
{
    let sb = sys.input_matrix(q) * directions;
    let mut a = SMatrix::<T, NQ, NQ>::zeros();
    for k in 0..K.min(NQ) {
        a.set_column(k, &sb.column(k));
    }
    let (sol, lambda) = solve_with_contacts(sys, q, v, vdot, mode, a, K)?;
    let w = SVector::<T, K>::from_fn(|k, _| sol[k]);
    Some((directions * w, lambda))
}

/// Solve `M vdot - H = sum_k a_k w_k + W_closed lambda` for the weights `w`
/// of the first `k` columns `a_k` of `a` (the generalized-force directions
/// of the inputs) and the closed contacts' forces; the solution's first
/// `k` entries are `w`.
fn solve_with_contacts<S, T, const NQ: usize, const NC: usize, const NU: usize>(
    sys: &S,
    q: &SVector<T, NQ>,
    v: &SVector<T, NQ>,
    vdot: &SVector<T, NQ>,
    mode: Mode,
    mut a: SMatrix<T, NQ, NQ>,
    k: usize,
) -> Option<(SVector<T, NQ>, SVector<T, NC>)>
where
    S: MechanicalSystem<NQ, NC, NU>,
    T: Real,
{
    if k + mode.count() as usize != NQ {
        return None;
    }
    let w = sys.contact_jacobian(q);
    let closed = (0..NC).filter(|&i| mode.is_closed(i));
    for (j, i) in closed.clone().enumerate() {
        a.set_column(k + j, &w.column(i));
    }
    let rhs = sys.mass_matrix(q) * vdot - sys.bias_forces(q, v);
    let sol = lu_solve(&a, &rhs)?;
    let mut lambda = SVector::<T, NC>::zeros();
    for (j, i) in closed.enumerate() {
        lambda[i] = sol[k + j];
    }
    Some((sol, lambda))
}
