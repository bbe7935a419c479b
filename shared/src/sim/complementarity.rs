//! The inelastic impact law as a linear complementarity problem: the
//! velocity after an impulse on the active contacts `A`,
//!
//! ```text
//! M (v+ - v) = W Lambda,   0 <= W_i^T v+  ⟂  Lambda_i >= 0   (i in A),
//! ```
//!
//! with the Delassus matrix `G = W^T M^-1 W` positive definite, so the
//! solution is unique. It is found exactly by enumerating the subsets `B` of
//! `A` (at most `2^c`): `v+` is the `M`-orthogonal projection of `v` onto
//! `{W_i^T v = 0, i in B}` (the jump map (5.17) into `B`), and `B` is the
//! first subset whose impulses push and whose other contacts separate. Used
//! by Moreau-Jean (F.2) on every step and by the event-based engine with
//! complementary contacts at every impact.

use crate::hybrid::{HybridModel, Mode};
use crate::model::MechanicalSystem;
use nalgebra::SVector;

/// The contacts that push after an impulse on `active` from velocity `v` at
/// `q`, the velocity change and the impulses `Lambda` (zero off `B`).
pub fn impact_lcp<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    model: &HybridModel<S, NQ, NX, NC, NU>,
    active: Mode,
    q: &SVector<f64, NQ>,
    v: &SVector<f64, NQ>,
) -> (Mode, SVector<f64, NQ>, SVector<f64, NC>)
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    if active == Mode::FREE {
        return (Mode::FREE, SVector::zeros(), SVector::zeros());
    }
    let w = model.system.contact_jacobian(q);
    let tol = 1e-12 * (1.0 + v.amax());
    let mut fallback = None;
    for bits in 0..(1u32 << NC) {
        let b = Mode(bits);
        if !b.is_subset_of(active) {
            continue;
        }
        let (dv, lambda) = model.impulse(b, q, v);
        let xi = w.transpose() * (v + dv);
        let ok = (0..NC).all(|i| {
            if b.is_closed(i) {
                lambda[i] >= -tol
            } else if active.is_closed(i) {
                xi[i] >= -tol
            } else {
                true
            }
        });
        if ok {
            return (b, dv, lambda);
        }
        if b == active {
            fallback = Some((b, dv, lambda));
        }
    }
    debug_assert!(
        false,
        "the LCP with a positive definite Delassus matrix has a solution"
    );
    fallback.expect("the active set is one of its subsets")
}
