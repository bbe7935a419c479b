//! Extended segments by forward and backward integration of a mode's vector
//! field with a continuous extended input (Section 3.1.2): used for the
//! unspecified (intermediate) modes of a nominal event, whose reference
//! point `alpha^{sigma_k}(tau) = g(alpha^{sigma_{k-1}}(tau))` exists only at
//! `tau` (Figure 4.4, Assumption 4.1). Such segments live on a window around
//! `tau`: far from it the ante-event feedforward, designed for free flight,
//! drives the single-contact motion far from anything physical.

use super::{ExtendedReference, NominalEvent, Segment, SegmentKey};
use crate::hybrid::{HybridModel, Mode};
use crate::model::MechanicalSystem;
use crate::sim::{DenseTrajectory, IntegrationError, MAX_STEPS, Tolerances};
use nalgebra::SVector;
use std::sync::Arc;

/// A segment obtained by integration, with the segment whose input it was
/// integrated under (the ante-event segment: its extended feedforward and
/// that feedforward's rate) and that segment's key.
pub struct NumericSegment<const NX: usize, const NU: usize> {
    trajectory: DenseTrajectory<NX>,
    input: (SegmentKey, Arc<dyn Segment<NX, NU>>),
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
        self.input.1.input(t)
    }
    fn input_rate(&self, t: f64) -> SVector<f64, NU> {
        self.input.1.input_rate(t)
    }
    fn input_source(&self) -> Option<SegmentKey> {
        Some(self.input.0)
    }
}

/// How far an unspecified mode's extended segment reaches from `tau`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExtensionDomain {
    /// The whole window `tau +- UNSPECIFIED_WINDOW`, wherever the flow goes
    /// (the plank-block's segments: backward from `tau` they leave the
    /// model's validity domain within a few milliseconds, `theta_l` reaches
    /// -143 rad at `tau - 0.5`, and are kept as computed).
    Window,
    /// The window, ended where the flow leaves the model's validity domain in
    /// that mode (the tripod: beyond it the flow soon reaches the Euler
    /// angles' singularity, and integrating the explosion to the window's
    /// end costs seconds).
    ValidStates,
}

/// Integrate `mode`'s vector field from `(tau, x_tau)` backward to `t_lo` and
/// forward to `t_hi` under the extended input of segment `input` (with its key), ignoring
/// guards; where the flow fails (or, with [`ExtensionDomain::ValidStates`],
/// leaves the validity domain) before the window's end, the segment ends
/// short of it ([`TRUNCATION_KEEP`]) and is NaN beyond (the steps up to
/// there are kept, not taken again: [`DenseTrajectory::integrate_or_shorten`]). The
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
    (tau, x_tau): (f64, &SVector<f64, NX>),
    (t_lo, t_hi): (f64, f64),
    input: (SegmentKey, Arc<dyn Segment<NX, NU>>),
    tol: Tolerances,
    domain: ExtensionDomain,
) -> Result<NumericSegment<NX, NU>, IntegrationError>
where
    S: MechanicalSystem<NQ, NC, NU> + Sync,
{
    let half = |t_end: f64| {
        let mut f = |t: f64, x: &SVector<f64, NX>| {
            let (q, v) = HybridModel::<S, NQ, NX, NC, NU>::split(x);
            if domain == ExtensionDomain::ValidStates
                && model.system.validity(&q, &v, mode).is_err()
            {
                SVector::from_element(f64::NAN)
            } else {
                model.vector_field(mode, x, &input.1.input(t))
            }
        };
        DenseTrajectory::integrate_or_shorten(
            &mut f,
            (tau, x_tau),
            t_end,
            (tol, 0.01, MAX_STEPS),
            |e| {
                // The flow does not exist that far (it reaches a singularity
                // of the model): keep the part that does.
                let reach = failure_time(e) - tau;
                (reach.abs() > TRUNCATION_MIN).then_some(tau + TRUNCATION_KEEP * reach)
            },
        )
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

/// Where an integration gave up.
pub fn failure_time(e: &IntegrationError) -> f64 {
    match *e {
        IntegrationError::NotFinite { t }
        | IntegrationError::TooManySteps { t, .. }
        | IntegrationError::StepUnderflow { t, .. }
        | IntegrationError::EventNotLocated { t, .. } => t,
    }
}

/// An extended segment whose flow fails (e.g. an unspecified mode's
/// backward flow under the free-flight feedforward driving the body into
/// the Euler angles' singularity) keeps this fraction of the way from
/// `tau` to the failure, and is NaN beyond; one failing within
/// `TRUNCATION_MIN` of `tau` is an error.
pub const TRUNCATION_KEEP: f64 = 0.9;
/// See [`TRUNCATION_KEEP`] [s].
pub const TRUNCATION_MIN: f64 = 1e-3;

/// Half-width of the window around `tau` on which the unspecified modes'
/// extended segments are integrated [s]: perturbed events happen within a few
/// tenths of a second of `tau` (0.84-0.90 s for case2 and 1.05-1.12 s for
/// case3 at eps = 1).
pub const UNSPECIFIED_WINDOW: f64 = 0.5;

/// The extended reference of one simultaneous impact of every guard: the
/// ante-event segment `free` in mode 0 on `[t0, tau]`, the post-event segment
/// `contact` in the full mode on `[tau, tf]`, and the extended segments of
/// every unspecified mode in between ([`insert_unspecified_segments`], (B.28)).
/// The plank-block's and the tripod's references are of this shape.
#[allow(clippy::too_many_arguments)]
pub fn one_impact_reference<
    S,
    F,
    C,
    const NQ: usize,
    const NX: usize,
    const NC: usize,
    const NU: usize,
>(
    model: &HybridModel<S, NQ, NX, NC, NU>,
    (t0, tau, tf): (f64, f64, f64),
    free: Arc<F>,
    contact: C,
    tol: Tolerances,
    domain: ExtensionDomain,
) -> Result<ExtendedReference<NX, NU>, IntegrationError>
where
    S: MechanicalSystem<NQ, NC, NU> + Sync,
    F: Segment<NX, NU> + 'static,
    C: Segment<NX, NU> + 'static,
{
    let full = Mode::full(NC);
    let mut reference = ExtendedReference::new(
        t0,
        tf,
        vec![NominalEvent {
            tau,
            before: Mode::FREE,
            after: full,
        }],
    );
    let ante: Arc<dyn Segment<NX, NU>> = free.clone();
    reference.insert(
        SegmentKey {
            macro_index: 0,
            mode: Mode::FREE,
        },
        Box::new(free),
    );
    reference.insert(
        SegmentKey {
            macro_index: 1,
            mode: full,
        },
        Box::new(contact),
    );
    insert_unspecified_segments(&mut reference, model, 1, ante, tol, domain)?;
    Ok(reference)
}

/// Add the extended segment of every unspecified mode of nominal event
/// `event` (1-based): each mode strictly between the event's ante- and
/// post-event modes starts at `g^{sigma <- sigma_0}(alpha(tau-))` (unique by
/// associativity, Assumption 4.1) and flows under the ante-event feedforward
/// of segment `ante` (B.28), the reference's segment `(event - 1, sigma_0)`,
/// on `tau +- UNSPECIFIED_WINDOW`. Works for any number of guards;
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
    ante: Arc<dyn Segment<NX, NU>>,
    tol: Tolerances,
    domain: ExtensionDomain,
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
    let ante_key = SegmentKey {
        macro_index: (event - 1) as u32,
        mode: e.before,
    };
    let extend = |mode: Mode| {
        let x_tau = model.jump_map(mode, &pre);
        extend_by_integration(
            model,
            mode,
            (e.tau, &x_tau),
            window,
            (ante_key, ante.clone()),
            tol,
            domain,
        )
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
