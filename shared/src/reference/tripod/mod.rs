//! The tripod's reference (TRIPOD.md "Reference", the analogue of Appendix D):
//!
//! 1. the plank on `[t0, tf]`: free motion (D.3) from rest at `start.phi`;
//! 2. the body on `[t0, tau]`: one quintic per local coordinate
//!    `(x_l, y_l, z_l, alpha, beta, gamma)` from `start` (rates and
//!    accelerations 0) to the landing state (local accelerations 0,
//!    `z_l = (l_P + l_B)/2`, `beta = gamma = 0`); feedforward by inverse
//!    dynamics on the body rows;
//! 3. the simultaneous impact `111<-000` at `tau`, (5.15)-(5.17) for three
//!    contacts; all three impulses must be positive;
//! 4. contact on `[tau, tf]`: quintics in `(x_l, y_l, alpha, phi)` from the
//!    post-impact state (accelerations 0) to `end` (rates and accelerations
//!    0, `phi(tf) = phi(tau+) - phi_drop`); feedforward from the constrained
//!    inverse dynamics without tilting torque; the three contact forces must
//!    stay positive (their minimum is reported);
//! 5. extended segments as for the plank-block: each design continued past
//!    the event, the six unspecified modes integrated forward and backward
//!    from `g^{sigma<-000}(alpha(tau))` under the ante-event feedforward.

mod gains;
mod segments;

#[cfg(test)]
mod tests;

pub use gains::TripodGains;

use super::{ExtendedReference, ExtensionDomain, Quintic, Segment, one_impact_reference};
use crate::hybrid::{HybridModel, Mode};
use crate::model::Tripod;
use crate::scenario::TripodScenario;
use crate::sim::{DenseTrajectory, IntegrationError, Tolerances};
use nalgebra::{SVector, Vector2, Vector3};
use segments::{ContactSegment, FreeSegment, plank_rate};
use std::sync::Arc;

/// The hybrid tripod: 7 coordinates, 14 states, 3 guards (feet), 6 inputs.
pub type TripodModel = HybridModel<Tripod, 7, 14, 3, 6>;
/// Tripod state `(q, qdot)`, `q = (x_l, y_l, z_l, alpha, beta, gamma, phi)`.
pub type State = SVector<f64, 14>;
/// Tripod input `(F_x, F_y, F_z, tau_x, tau_y, tau_z)`, world axes.
pub type Input = SVector<f64, 6>;

/// Why the tripod's reference could not be designed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TripodReferenceError {
    /// Integrating the plank or an extended segment failed.
    #[error("extending the reference failed: {0}")]
    Integration(#[from] IntegrationError),
    /// An inverse dynamics is singular.
    #[error("the feedforward is singular at t = {t:.6} s (the body's pitch beta reaches +-pi/2)")]
    Singular {
        /// Where.
        t: f64,
    },
    /// A foot would be pulled down at the landing.
    #[error(
        "the landing at tau = {tau} s is not an impact of all three feet: foot {foot}'s impulse is {impulse:.4} N s (must be > 0); change reference.impact (rates) or the feet"
    )]
    Impulse {
        /// 1-based.
        foot: usize,
        /// The impulse.
        impulse: f64,
        /// `tau`.
        tau: f64,
    },
    /// The contact phase asks a foot to pull.
    #[error(
        "the contact force of foot {foot} turns negative at t = {t:.4} s ({force:.3} N at its minimum): the contact reference from reference.impact to reference.end would lift the foot; change reference.end (or tf, or the feet)"
    )]
    ContactForce {
        /// 1-based.
        foot: usize,
        /// The first time it is negative.
        t: f64,
        /// Its minimum.
        force: f64,
    },
}

/// What the design found at and after the nominal event (the `reference --json` report).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TripodImpact {
    /// `tau`.
    pub tau: f64,
    /// `alpha(tau-)`.
    pub pre: State,
    /// `alpha(tau+)`.
    pub post: State,
    /// `mu(tau-)`.
    pub mu_pre: Input,
    /// `mu(tau+)`.
    pub mu_post: Input,
    /// The impulses of the three feet at `tau` [N s], foot order.
    pub impulses: Vector3<f64>,
    /// The smallest contact force along the contact reference `[tau, tf]` [N].
    pub min_contact_force: f64,
    /// When it is reached.
    pub min_contact_force_time: f64,
    /// Which foot (1-based).
    pub min_contact_force_foot: usize,
}

/// Spacing of the scan for the smallest contact force [s] (refined after).
const FORCE_SCAN: f64 = 1e-3;

/// The smallest contact force of `contact` on `[tau, tf]`: the minimum over
/// a 1 ms scan, refined by golden-section search around it; refused with
/// the first time a force turns negative.
fn min_contact_force(
    contact: &ContactSegment,
    tau: f64,
    tf: f64,
) -> Result<(f64, f64, usize), TripodReferenceError> {
    let force = |t: f64| -> Result<(f64, usize), TripodReferenceError> {
        let l = contact
            .contact_forces(t)
            .ok_or(TripodReferenceError::Singular { t })?;
        Ok((0..3).fold((f64::INFINITY, 0), |acc, i| {
            if l[i] < acc.0 { (l[i], i) } else { acc }
        }))
    };
    let n = ((tf - tau) / FORCE_SCAN).ceil().max(1.0) as usize;
    let at = |k: usize| tau + (tf - tau) * k as f64 / n as f64;
    let mut best = (f64::INFINITY, tau, 0);
    for k in 0..=n {
        let (f, foot) = force(at(k))?;
        if f < best.0 {
            best = (f, at(k), foot);
        }
    }
    // Golden-section refinement of the minimum of the foot found.
    let (mut a, mut b) = (
        at(0).max(best.1 - FORCE_SCAN),
        at(n).min(best.1 + FORCE_SCAN),
    );
    let foot_force = |t: f64| contact.contact_forces(t).map_or(f64::NAN, |l| l[best.2]);
    let r = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..60 {
        let (c, d) = (b - r * (b - a), a + r * (b - a));
        if foot_force(c) < foot_force(d) {
            b = d;
        } else {
            a = c;
        }
    }
    let t_min = 0.5 * (a + b);
    if foot_force(t_min) < best.0 {
        best = (foot_force(t_min), t_min, best.2);
    }
    if best.0 < 0.0 {
        // The first scan point where a force is negative, then bisect.
        let first = (0..=n)
            .find(|&k| force(at(k)).is_ok_and(|(f, _)| f < 0.0))
            .unwrap_or(0);
        let (mut lo, mut hi) = (at(first.saturating_sub(1)), at(first));
        let foot = force(hi)?.1;
        let f = |t: f64| contact.contact_forces(t).map_or(f64::NAN, |l| l[foot]);
        if f(lo) < 0.0 {
            hi = lo;
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if f(mid) < 0.0 { hi = mid } else { lo = mid }
        }
        return Err(TripodReferenceError::ContactForce {
            foot: foot + 1,
            t: hi,
            force: best.0,
        });
    }
    Ok(best)
}

/// Design the reference of TRIPOD.md for `model` from the scenario's `[reference]`.
pub fn design(
    model: &TripodModel,
    scenario: &TripodScenario,
) -> Result<(ExtendedReference<14, 6>, TripodImpact), TripodReferenceError> {
    let sys = model.system;
    let spec = &scenario.reference;
    let (t0, tau, tf) = (spec.t0, spec.tau, spec.tf);
    let tol = Tolerances {
        rtol: 1e-13,
        atol: 1e-13,
    };

    // 1. The plank on its own, from rest (D.3).
    let phi0 = Vector2::new(spec.start.phi, 0.0);
    let mut rate = |_t: f64, x: &Vector2<f64>| plank_rate(&sys, x);
    let plank = Arc::new(DenseTrajectory::integrate(
        &mut rate, t0, &phi0, tf, tol, 0.01,
    )?);

    // 2. Body quintics in local coordinates, start at rest -> landing flat.
    let (st, im) = (&spec.start, &spec.impact);
    let start = [st.x, st.y, st.z, st.alpha, st.beta, st.gamma];
    let landing = [
        (im.x, im.xdot),
        (im.y, im.ydot),
        (sys.contact_height(), im.zdot),
        (im.alpha, im.alphadot),
        (0.0, im.betadot),
        (0.0, im.gammadot),
    ];
    let body = std::array::from_fn(|k| {
        Quintic::through(
            t0,
            [start[k], 0.0, 0.0],
            tau,
            [landing[k].0, landing[k].1, 0.0],
        )
    });
    let free = Arc::new(FreeSegment { sys, plank, body });

    // 3. The simultaneous impact of the three feet.
    let full = Mode::full(3);
    let pre = free.state(tau);
    let (q_pre, v_pre) = TripodModel::split(&pre);
    let (_, impulses) = model.impulse(full, &q_pre, &v_pre);
    if let Some(i) = (0..3).find(|&i| impulses[i] <= 0.0) {
        return Err(TripodReferenceError::Impulse {
            foot: i + 1,
            impulse: impulses[i],
            tau,
        });
    }
    let post = model.jump_map(full, &pre);
    let (qp, vp) = TripodModel::split(&post);

    // 4. Reduced-coordinate quintics from the post-impact state to `end`.
    let e = &spec.end;
    let ends = [
        (qp[0], vp[0], e.x),
        (qp[1], vp[1], e.y),
        (qp[3], vp[3], e.alpha),
        (qp[6], vp[6], qp[6] - e.phi_drop),
    ];
    let contact = ContactSegment {
        sys,
        reduced: ends.map(|(p, v, end)| Quintic::through(tau, [p, v, 0.0], tf, [end, 0.0, 0.0])),
    };
    let (min_force, min_time, min_foot) = min_contact_force(&contact, tau, tf)?;
    let mu_post = contact.input(tau);
    let mu_pre = free.input(tau);
    if !(mu_post.iter().chain(mu_pre.iter()).all(|v| v.is_finite())) {
        return Err(TripodReferenceError::Singular { t: tau });
    }

    // 5. The reference with its extended segments.
    let reference = one_impact_reference(
        model,
        (t0, tau, tf),
        free,
        contact,
        tol,
        ExtensionDomain::ValidStates,
    )?;
    Ok((
        reference,
        TripodImpact {
            tau,
            pre,
            post,
            mu_pre,
            mu_post,
            impulses,
            min_contact_force: min_force,
            min_contact_force_time: min_time,
            min_contact_force_foot: min_foot + 1,
        },
    ))
}
