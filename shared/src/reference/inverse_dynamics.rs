//! Feedforward by inverse dynamics of the constrained system: given a
//! desired motion `(q, v, vdot)` on which the contacts of `mode` stay closed,
//! find the inputs (on a chosen subset of input channels, the others zero)
//! and contact forces with `M vdot - H = S u + W lambda`, as in (D.13)-(D.17)
//! where the contact phase uses `F_1, F_2` and `tau_rot = 0` (D.14).

use crate::hybrid::Mode;
use crate::math::lu_solve;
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
    let closed: Vec<usize> = (0..NC).filter(|&i| mode.is_closed(i)).collect();
    if channels.len() + closed.len() != NQ {
        return None;
    }
    let s = sys.input_matrix(q);
    let w = sys.contact_jacobian(q);
    let mut a = SMatrix::<f64, NQ, NQ>::zeros();
    for (col, &ch) in channels.iter().enumerate() {
        a.set_column(col, &s.column(ch));
    }
    for (k, &i) in closed.iter().enumerate() {
        a.set_column(channels.len() + k, &w.column(i));
    }
    let rhs = sys.mass_matrix(q) * vdot - sys.bias_forces(q, v);
    let sol = lu_solve(&a, &rhs)?;
    let mut u = SVector::<f64, NU>::zeros();
    for (col, &ch) in channels.iter().enumerate() {
        u[ch] = sol[col];
    }
    let mut lambda = SVector::<f64, NC>::zeros();
    for (k, &i) in closed.iter().enumerate() {
        lambda[i] = sol[channels.len() + k];
    }
    Some((u, lambda))
}
