//! The no-superfluous-contact condition (2.19)/(A.28): the angle `psi` between
//! the contact normals `grad h_i = M^-1 dh_i/dq` in the metric `M` must be at
//! least `pi/2`. With `G = W^T M^-1 W` (the Delassus matrix) this is
//! `psi = acos(G_ij / sqrt(G_ii G_jj))`.

use super::MechanicalSystem;
use crate::math::{Real, spd_solve};
use nalgebra::SVector;
use num_dual::DualSVec64;

/// `psi` of (E.1) at one configuration and its gradient (E.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SuperfluousCheck<const NQ: usize> {
    /// The angle [rad].
    pub psi: f64,
    /// `d psi / d q`; `psi` does not depend on the velocities, so the state
    /// gradient of (E.3) is this followed by zeros.
    pub gradient: SVector<f64, NQ>,
}

impl<const NQ: usize> SuperfluousCheck<NQ> {
    /// True when (2.19) holds: no superfluous contacts.
    pub fn holds(&self) -> bool {
        self.psi >= std::f64::consts::FRAC_PI_2
    }
}

fn angle<S, T, const NQ: usize, const NC: usize, const NU: usize>(
    sys: &S,
    q: &SVector<T, NQ>,
    i: usize,
    j: usize,
) -> T
where
    S: MechanicalSystem<NQ, NC, NU>,
    T: Real,
{
    let m = sys.mass_matrix(q);
    let w = sys.contact_jacobian(q);
    let minv_w = spd_solve(&m, &w).expect("mass matrix must be positive definite");
    let g = w.transpose() * minv_w;
    (g[(i, j)] / (g[(i, i)] * g[(j, j)]).sqrt()).acos()
}

/// `psi` between contacts `i` and `j` at configuration `q`, with its exact gradient.
pub fn superfluous_contact_angle<S, const NQ: usize, const NC: usize, const NU: usize>(
    sys: &S,
    q: &SVector<f64, NQ>,
    i: usize,
    j: usize,
) -> SuperfluousCheck<NQ>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    let psi = angle::<S, f64, NQ, NC, NU>(sys, q, i, j);
    let (_, grad) = num_dual::gradient(
        |qd: SVector<DualSVec64<NQ>, NQ>| angle::<S, DualSVec64<NQ>, NQ, NC, NU>(sys, &qd, i, j),
        q,
    );
    SuperfluousCheck {
        psi,
        gradient: grad,
    }
}
