//! Extended segments by forward and backward integration of a mode's vector
//! field with a continuous extended input (Section 3.1.2): used for the
//! unspecified (intermediate) modes of a nominal event, whose reference
//! point `alpha^{sigma_k}(tau) = g(alpha^{sigma_{k-1}}(tau))` exists only at
//! `tau` (Figure 4.4, Assumption 4.1). Such segments live on a window around
//! `tau`: far from it the ante-event feedforward, designed for free flight,
//! drives the single-contact motion far from anything physical.

use super::Segment;
use crate::hybrid::{HybridModel, Mode};
use crate::model::MechanicalSystem;
use crate::sim::{DenseTrajectory, IntegrationError, Tolerances};
use nalgebra::SVector;
use std::sync::Arc;

/// A segment obtained by integration, with the input it was integrated under.
pub struct NumericSegment<const NX: usize, const NU: usize> {
    trajectory: DenseTrajectory<NX>,
    input: Arc<dyn Fn(f64) -> SVector<f64, NU> + Send + Sync>,
}

impl<const NX: usize, const NU: usize> Segment<NX, NU> for NumericSegment<NX, NU> {
    /// The integrated state on the segment's window; NaN outside it (the
    /// unspecified modes are short-lived, so the window covers `tau +- 0.5 s`).
    fn state(&self, t: f64) -> SVector<f64, NX> {
        let (lo, hi) = self.trajectory.interval();
        if (lo..=hi).contains(&t) {
            self.trajectory.eval(t)
        } else {
            SVector::from_element(f64::NAN)
        }
    }
    fn input(&self, t: f64) -> SVector<f64, NU> {
        (self.input)(t)
    }
}

/// Integrate `mode`'s vector field from `(tau, x_tau)` backward to `t_lo` and
/// forward to `t_hi` under the extended input `input`, ignoring guards.
pub fn extend_by_integration<
    S,
    const NQ: usize,
    const NX: usize,
    const NC: usize,
    const NU: usize,
>(
    model: &HybridModel<S, NQ, NX, NC, NU>,
    mode: Mode,
    tau: f64,
    x_tau: &SVector<f64, NX>,
    (t_lo, t_hi): (f64, f64),
    input: Arc<dyn Fn(f64) -> SVector<f64, NU> + Send + Sync>,
    tol: Tolerances,
) -> Result<NumericSegment<NX, NU>, IntegrationError>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    let mut f = |t: f64, x: &SVector<f64, NX>| model.vector_field(mode, x, &input(t));
    let back = DenseTrajectory::integrate(&mut f, tau, x_tau, t_lo, tol, 0.01)?;
    let fwd = DenseTrajectory::integrate(&mut f, tau, x_tau, t_hi, tol, 0.01)?;
    Ok(NumericSegment {
        trajectory: DenseTrajectory::join(back, fwd),
        input,
    })
}
