//! Extended segments by forward and backward integration of a mode's vector
//! field with a continuous extended input (Section 3.1.2): used for the
//! unspecified (intermediate) modes of a nominal event, whose reference
//! point `alpha^{sigma_k}(tau) = g(alpha^{sigma_{k-1}}(tau))` exists only at
//! `tau` (Figure 4.4, Assumption 4.1). Such segments live on a window around
//! `tau`: far from it the ante-event feedforward, designed for free flight,
//! drives the single-contact motion far from anything physical.

use super::{ExtendedReference, Segment, SegmentKey};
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
/// forward to `t_hi` under the extended input `input`, ignoring guards. The
/// two halves are independent and run on two threads (the machines have two
/// cores; they are most of a Bundle's design time).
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
    S: MechanicalSystem<NQ, NC, NU> + Sync,
{
    let half = |t_end: f64| {
        let mut f = |t: f64, x: &SVector<f64, NX>| model.vector_field(mode, x, &input(t));
        DenseTrajectory::integrate(&mut f, tau, x_tau, t_end, tol, 0.01)
    };
    let (back, fwd) = std::thread::scope(|s| {
        let back = s.spawn(|| half(t_lo));
        let fwd = half(t_hi);
        (back.join().expect("the backward integration panicked"), fwd)
    });
    Ok(NumericSegment {
        trajectory: DenseTrajectory::join(back?, fwd?),
        input,
    })
}

/// Half-width of the window around `tau` on which the unspecified modes'
/// extended segments are integrated [s]: perturbed events happen within a few
/// tenths of a second of `tau` (0.84-0.90 s for case2 and 1.05-1.12 s for
/// case3 at eps = 1).
pub const UNSPECIFIED_WINDOW: f64 = 0.5;

/// Add the extended segment of every unspecified mode of nominal event
/// `event` (1-based): each mode strictly between the event's ante- and
/// post-event modes starts at `g^{sigma <- sigma_0}(alpha(tau-))` (unique by
/// associativity, Assumption 4.1) and flows under the ante-event feedforward
/// `ante` (B.28) on `tau +- UNSPECIFIED_WINDOW`. Works for any number of guards;
/// the modes' integrations run on one thread each.
pub fn insert_unspecified_segments<
    S,
    const NQ: usize,
    const NX: usize,
    const NC: usize,
    const NU: usize,
>(
    reference: &mut ExtendedReference<NX, NU>,
    model: &HybridModel<S, NQ, NX, NC, NU>,
    event: usize,
    ante: Arc<dyn Fn(f64) -> SVector<f64, NU> + Send + Sync>,
    tol: Tolerances,
) -> Result<(), IntegrationError>
where
    S: MechanicalSystem<NQ, NC, NU> + Sync,
{
    let e = reference.events[event - 1];
    let pre = reference.pre_event(event);
    let window = (
        (e.tau - UNSPECIFIED_WINDOW).max(reference.t0),
        (e.tau + UNSPECIFIED_WINDOW).min(reference.tf),
    );
    let unspecified: Vec<Mode> = e
        .before
        .lattice(e.after)
        .filter(|m| *m != e.before && *m != e.after)
        .collect();
    let extend = |mode: Mode| {
        let x_tau = model.jump_map(mode, &pre);
        extend_by_integration(model, mode, e.tau, &x_tau, window, ante.clone(), tol)
    };
    let segments: Vec<_> = std::thread::scope(|s| {
        let threads: Vec<_> = unspecified
            .iter()
            .map(|&mode| s.spawn(move || extend(mode)))
            .collect();
        threads
            .into_iter()
            .map(|t| {
                t.join()
                    .expect("an unspecified mode's integration panicked")
            })
            .collect()
    });
    for (mode, seg) in unspecified.into_iter().zip(segments) {
        reference.insert(
            SegmentKey {
                macro_index: event as u32,
                mode,
            },
            Box::new(seg?),
        );
    }
    Ok(())
}
