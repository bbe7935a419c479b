//! The thesis's reference trajectory for the plank-block (Appendix D,
//! Table 5.3, Section 5.2):
//!
//! 1. free motion on `[t0, tau]`: the plank moves on its own (D.3); the block
//!    follows quintics in *global* coordinates (D.5)-(D.8) between the local
//!    boundary conditions of Table 5.3 transformed by (C.17)/(C.18); the
//!    feedforward is the inverse dynamics (D.4);
//! 2. the simultaneous inelastic impact `11<-00` at `tau`;
//! 3. contact on `[tau, tf]`: quintics in the reduced coordinates
//!    `(x_g, phi)` (D.11)-(D.16) from the post-impact state (with local
//!    accelerations 0 at `tau+`, converted with (C.18)) to the end
//!    conditions; feedforward from the constrained inverse dynamics with
//!    `tau_rot = 0` (D.14), (D.17).
//!
//! Extended segments: the free-motion design continues past `tau` and the
//! contact design before `tau` (ERRATA: "continue each segment's own design
//! past the event"); the unspecified modes `01` and `10` are extended by
//! integrating their vector fields forward and backward from
//! `g^{sigma<-00}(alpha^{00}(tau))` under the ante-event feedforward.

use super::{
    ExtendedReference, ExtensionDomain, Quintic, Segment, constrained_inverse_dynamics,
    one_impact_reference,
};
use crate::hybrid::{HybridModel, Mode};
use crate::model::{GlobalPlankBlock, PlankBlock, superfluous_contact_angle};
use crate::scenario::ReferenceSpec;
use crate::sim::{DenseTrajectory, IntegrationError, Tolerances};
use nalgebra::{SVector, Vector2, Vector3, Vector4};
use std::sync::Arc;

/// The hybrid plank-block: 4 coordinates, 8 states, 2 guards, 3 inputs.
pub type PlankBlockModel = HybridModel<PlankBlock, 4, 8, 2, 3>;
/// Plank-block state `(x_l, y_l, theta_l, phi, xdot_l, ydot_l, thetadot_l, phidot)` (5.19).
pub type State = SVector<f64, 8>;
/// Plank-block input `(F_1, F_2, tau_rot)` (5.6).
pub type Input = Vector3<f64>;

/// Why the reference could not be designed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// (2.19) fails at the impact configuration.
    #[error(
        "the impact configuration has superfluous contacts: psi = {psi:.4} rad < pi/2 violates (2.19); rocking is not modelled (move reference.impact.x towards the hinge or change the block/plank parameters)"
    )]
    Superfluous {
        /// The angle of (2.19).
        psi: f64,
    },
    /// Integrating the plank or an extended segment failed.
    #[error("extending the reference failed: {0}")]
    Integration(#[from] IntegrationError),
    /// The inverse dynamics of the contact phase is singular.
    #[error("the contact-phase feedforward is singular at t = {t:.6} s")]
    Singular {
        /// Where.
        t: f64,
    },
}

/// What the design found at the nominal event (the `reference --json` report).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpactSummary {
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
    /// `psi` of (2.19)/(E.1) at the impact configuration.
    pub psi: f64,
    /// `d psi / d x` at `alpha(tau-)` (E.3).
    pub psi_gradient: State,
}

/// The free plank (D.3): `(m_P L_P^2/4 + J_P) phiddot + b_P phidot + m_P g L_P cos(phi)/2 + k_P phi = 0`.
fn plank_rate(p: &PlankBlock, x: &Vector2<f64>) -> Vector2<f64> {
    let acc = (-p.damping * x[1]
        - 0.5 * p.plank_mass * p.gravity * p.plank_length * x[0].cos()
        - p.stiffness * x[0])
        / p.plank_hinge_inertia();
    Vector2::new(x[1], acc)
}

/// Mode `00`: global block quintics plus the free plank.
struct FreeSegment {
    sys: PlankBlock,
    plank: Arc<DenseTrajectory<2>>,
    block: [Quintic; 3],
}

impl Segment<8, 3> for FreeSegment {
    fn state(&self, t: f64) -> State {
        let p = self.plank.eval(t);
        let j = self.block.map(|q| q.jet(t));
        let q_g = Vector4::new(j[0].p, j[1].p, j[2].p, p[0]);
        let v_g = Vector4::new(j[0].v, j[1].v, j[2].v, p[1]);
        let (q, v) = GlobalPlankBlock::local_state(&q_g, &v_g);
        PlankBlockModel::join(&q, &v)
    }

    /// (D.4): `mu = M_B vdot_B,ref - H_B`.
    fn input(&self, t: f64) -> Input {
        let j = self.block.map(|q| q.jet(t));
        let s = &self.sys;
        Vector3::new(
            s.block_mass * j[0].a,
            s.block_mass * (j[1].a + s.gravity),
            s.block_inertia * j[2].a,
        )
    }
}

/// Mode `11`: reduced-coordinate quintics `(x_g, phi)`.
struct ContactSegment {
    sys: PlankBlock,
    x_g: Quintic,
    phi: Quintic,
}

impl ContactSegment {
    /// Local position, velocity and acceleration of the block on the plank:
    /// `x_l = (x_g + a sin(phi)) / cos(phi)` with `a = (l_P + l_B)/2`, `y_l = a`, `theta_l = 0` (D.12).
    fn local(&self, t: f64) -> (Vector4<f64>, Vector4<f64>, Vector4<f64>) {
        let a = self.sys.contact_height();
        let x = self.x_g.jet(t);
        let p = self.phi.jet(t);
        let (s, c) = (p.p.sin(), p.p.cos());
        let n = x.p + a * s;
        let nd = x.v + a * c * p.v;
        let ndd = x.a + a * (c * p.a - s * p.v * p.v);
        let xl = n / c;
        let xld = nd / c + n * s * p.v / (c * c);
        let xldd = ndd / c
            + 2.0 * nd * s * p.v / (c * c)
            + n * (p.v * p.v / c + s * p.a / (c * c) + 2.0 * s * s * p.v * p.v / (c * c * c));
        (
            Vector4::new(xl, a, 0.0, p.p),
            Vector4::new(xld, 0.0, 0.0, p.v),
            Vector4::new(xldd, 0.0, 0.0, p.a),
        )
    }
}

impl Segment<8, 3> for ContactSegment {
    fn state(&self, t: f64) -> State {
        let (q, v, _) = self.local(t);
        PlankBlockModel::join(&q, &v)
    }

    /// (D.17): `F_1, F_2` from the constrained inverse dynamics, `tau_rot = 0`.
    fn input(&self, t: f64) -> Input {
        let (q, v, a) = self.local(t);
        constrained_inverse_dynamics::<PlankBlock, 4, 2, 3>(
            &self.sys,
            &q,
            &v,
            &a,
            Mode::full(2),
            &[0, 1],
        )
        .map(|(u, _)| u)
        .unwrap_or_else(|| Vector3::from_element(f64::NAN))
    }
}

/// Design the thesis reference for `model` from the boundary conditions of
/// Table 5.3 (`spec`). Refuses configurations that violate (2.19).
pub fn design(
    model: &PlankBlockModel,
    spec: &ReferenceSpec,
) -> Result<(ExtendedReference<8, 3>, ImpactSummary), ReferenceError> {
    let sys = model.system;
    let (t0, tau, tf) = (spec.t0, spec.tau, spec.tf);
    let tol = Tolerances {
        rtol: 1e-13,
        atol: 1e-13,
    };

    // The unactuated plank in free motion, over the whole horizon (D.3).
    let phi0 = Vector2::new(spec.start.phi, 0.0);
    let mut rate = |_t: f64, x: &Vector2<f64>| plank_rate(&sys, x);
    let plank = Arc::new(DenseTrajectory::integrate(
        &mut rate, t0, &phi0, tf, tol, 0.01,
    )?);
    let plank_tau = plank.eval(tau);
    let plank_acc = |x: Vector2<f64>| plank_rate(&sys, &x)[1];

    // Boundary conditions in local coordinates (Table 5.3, (D.9), (D.10)) -> global (C.17), (C.18).
    let a = sys.contact_height();
    let q0 = Vector4::new(spec.start.x, spec.start.y, spec.start.theta, spec.start.phi);
    let v0 = Vector4::zeros();
    let acc0 = Vector4::new(0.0, 0.0, 0.0, plank_acc(phi0));
    let q1 = Vector4::new(spec.impact.x, a, 0.0, plank_tau[0]);
    let v1 = Vector4::new(
        spec.impact.xdot,
        spec.impact.ydot,
        spec.impact.thetadot,
        plank_tau[1],
    );
    let acc1 = Vector4::new(0.0, 0.0, 0.0, plank_acc(plank_tau));
    let (g0, gv0, ga0) = (
        GlobalPlankBlock::global_position(&q0),
        GlobalPlankBlock::transform(&q0) * v0,
        GlobalPlankBlock::global_acceleration(&q0, &v0, &acc0),
    );
    let (g1, gv1, ga1) = (
        GlobalPlankBlock::global_position(&q1),
        GlobalPlankBlock::transform(&q1) * v1,
        GlobalPlankBlock::global_acceleration(&q1, &v1, &acc1),
    );
    let block = [0, 1, 2]
        .map(|k| Quintic::through(t0, [g0[k], gv0[k], ga0[k]], tau, [g1[k], gv1[k], ga1[k]]));
    let free = Arc::new(FreeSegment { sys, plank, block });

    // The simultaneous impact and the no-superfluous-contact condition (2.19).
    let pre = free.state(tau);
    let check = superfluous_contact_angle::<PlankBlock, 4, 2, 3>(
        &sys,
        &pre.fixed_rows::<4>(0).into_owned(),
        0,
        1,
    );
    if !check.holds() {
        return Err(ReferenceError::Superfluous { psi: check.psi });
    }
    let post = model.jump_map(Mode::full(2), &pre);
    let (qp, vp) = PlankBlockModel::split(&post);

    // Contact phase: start from the post-impact state with local accelerations 0 (Table 5.3).
    let gv_post = GlobalPlankBlock::transform(&qp) * vp;
    let ga_post = GlobalPlankBlock::global_acceleration(&qp, &vp, &Vector4::zeros());
    let phi_end = qp[3] - spec.end.phi_drop;
    let qe = Vector4::new(spec.end.x, a, 0.0, phi_end);
    let ge = GlobalPlankBlock::global_position(&qe);
    let contact = ContactSegment {
        sys,
        x_g: Quintic::through(
            tau,
            [
                GlobalPlankBlock::global_position(&qp)[0],
                gv_post[0],
                ga_post[0],
            ],
            tf,
            [ge[0], 0.0, 0.0],
        ),
        phi: Quintic::through(tau, [qp[3], vp[3], 0.0], tf, [phi_end, 0.0, 0.0]),
    };
    let mu_post = contact.input(tau);
    if !mu_post.iter().all(|v| v.is_finite()) {
        return Err(ReferenceError::Singular { t: tau });
    }
    let mu_pre = free.input(tau);

    let reference = one_impact_reference(
        model,
        (t0, tau, tf),
        free,
        contact,
        tol,
        ExtensionDomain::Window,
    )?;
    let mut psi_gradient = State::zeros();
    psi_gradient
        .fixed_rows_mut::<4>(0)
        .copy_from(&check.gradient);
    Ok((
        reference,
        ImpactSummary {
            tau,
            pre,
            post,
            mu_pre,
            mu_post,
            psi: check.psi,
            psi_gradient,
        },
    ))
}

mod gains;

pub use gains::PlankBlockGains;

#[cfg(test)]
mod tests;
