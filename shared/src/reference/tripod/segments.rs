//! The tripod's two designed segments (TRIPOD.md "Reference", steps 1, 2
//! and 4) and their feedforward, each evaluated on the whole horizon (the
//! quintics continue past their design interval: extended segments).
//!
//! The feedforward is written once, generic over [`Real`]: evaluated on
//! `f64` it is `mubar(t)`, on a dual number in time it is `mubar(t)` and
//! `d/dt mubar(t)` at once (the Bundle's dense feedforward table needs both),
//! from the quintics' jerk and the plank's third derivative.

use super::{Input, State, TripodModel};
use crate::hybrid::Mode;
use crate::math::Real;
use crate::model::Tripod;
use crate::reference::{Quintic, Segment, inverse_dynamics_along};
use crate::sim::DenseTrajectory;
use nalgebra::{SMatrix, SVector, Vector2};
use num_dual::Dual64;
use std::sync::Arc;

/// Index of `phi` in `q`.
const PHI: usize = 6;

/// A motion `q(t)` with its first three derivatives at one time.
struct Motion<T: Real> {
    q: SVector<T, 7>,
    v: SVector<T, 7>,
    a: SVector<T, 7>,
}

/// `(p, p', p'', p''')` of each coordinate, as `f64` or as duals in time
/// (`p + eps p'`, ...).
fn motion<T: Real>(jets: &[[f64; 4]; 7], lift: impl Fn(f64, f64) -> T) -> Motion<T> {
    Motion {
        q: SVector::from_fn(|i, _| lift(jets[i][0], jets[i][1])),
        v: SVector::from_fn(|i, _| lift(jets[i][1], jets[i][2])),
        a: SVector::from_fn(|i, _| lift(jets[i][2], jets[i][3])),
    }
}

/// The value and the time derivative of an input computed by `f` from a
/// motion with derivatives `jets`.
fn with_rate(
    jets: &[[f64; 4]; 7],
    f: impl Fn(&Motion<Dual64>) -> SVector<Dual64, 6>,
) -> (Input, Input) {
    let u = f(&motion(jets, Dual64::new));
    (u.map(|d| d.re), u.map(|d| d.eps))
}

/// The free plank (D.3): `phiddot` and `phidddot` from `(phi, phidot)`.
fn plank_accelerations(sys: &Tripod, phi: f64, phid: f64) -> (f64, f64) {
    let j = sys.plank_hinge_inertia();
    let weight = 0.5 * sys.plank_mass * sys.gravity * sys.plank_size[0];
    let acc = (-sys.damping * phid - weight * phi.cos() - sys.stiffness * phi) / j;
    let jerk = (-sys.damping * acc + weight * phi.sin() * phid - sys.stiffness * phid) / j;
    (acc, jerk)
}

/// `(phi, phidot)` of the free plank (D.3).
pub(super) fn plank_rate(sys: &Tripod, x: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(x[1], plank_accelerations(sys, x[0], x[1]).0)
}

/// Mode `000`: one quintic per local body coordinate, the free plank (D.3).
pub(super) struct FreeSegment {
    pub sys: Tripod,
    pub plank: Arc<DenseTrajectory<2>>,
    pub body: [Quintic; 6],
}

impl FreeSegment {
    fn jets(&self, t: f64) -> [[f64; 4]; 7] {
        let p = self.plank.eval(t);
        let (acc, jerk) = plank_accelerations(&self.sys, p[0], p[1]);
        std::array::from_fn(|i| match i {
            PHI => [p[0], p[1], acc, jerk],
            _ => {
                let j = self.body[i].jet(t);
                [j.p, j.v, j.a, j.j]
            }
        })
    }

    /// The inverse dynamics `S(q) mu = M(q) qddot - H(q, qdot)` on the six
    /// body rows ([`Tripod::body_feedforward`]: the 6x6 body block of `S` is
    /// invertible away from `beta = +-pi/2`); the plank row then holds by
    /// itself, because the plank follows (D.3) and the actuator is grounded.
    fn feedforward<T: Real>(sys: &Tripod, m: &Motion<T>) -> SVector<T, 6> {
        sys.body_feedforward(&m.q, &m.v, &m.a)
    }
}

impl Segment<14, 6> for FreeSegment {
    fn state(&self, t: f64) -> State {
        let j = self.jets(t);
        TripodModel::join(
            &SVector::from_fn(|i, _| j[i][0]),
            &SVector::from_fn(|i, _| j[i][1]),
        )
    }

    fn input(&self, t: f64) -> Input {
        Self::feedforward(&self.sys, &motion(&self.jets(t), |p, _| p))
    }

    fn input_rate(&self, t: f64) -> Input {
        with_rate(&self.jets(t), |m| Self::feedforward(&self.sys, m)).1
    }
}

/// The input directions of the contact phase (TRIPOD.md step 4): the force
/// `F` and a torque along the plank's normal `R_P e_z = (-sin phi, 0, cos phi)`
/// only (no tilting torque, the analogue of `tau_rot = 0` (D.14)).
pub(super) fn contact_directions<T: Real>(phi: T) -> SMatrix<T, 6, 4> {
    let mut b = SMatrix::<T, 6, 4>::zeros();
    for i in 0..3 {
        b[(i, i)] = T::one();
    }
    b[(3, 3)] = -phi.sin();
    b[(5, 3)] = phi.cos();
    b
}

/// Mode `111`: quintics in the reduced coordinates `(x_l, y_l, alpha, phi)`,
/// `z_l = (l_P + l_B)/2` and `beta = gamma = 0` held.
pub(super) struct ContactSegment {
    pub sys: Tripod,
    /// `x_l, y_l, alpha, phi`.
    pub reduced: [Quintic; 4],
}

impl ContactSegment {
    fn jets(&self, t: f64) -> [[f64; 4]; 7] {
        let j = self.reduced.map(|q| q.jet(t)).map(|j| [j.p, j.v, j.a, j.j]);
        let held = [self.sys.contact_height(), 0.0, 0.0, 0.0];
        [j[0], j[1], held, j[2], [0.0; 4], [0.0; 4], j[3]]
    }

    /// `M_R qddot_R - H_R = S_R u` with `u` along [`contact_directions`]
    /// (four equations, four unknowns), and the contact forces from the
    /// held rows: one 7x7 solve of the constrained inverse dynamics.
    fn feedforward<T: Real>(sys: &Tripod, m: &Motion<T>) -> Option<(SVector<T, 6>, SVector<T, 3>)> {
        inverse_dynamics_along(
            sys,
            &m.q,
            &m.v,
            &m.a,
            Mode::full(3),
            &contact_directions(m.q[PHI]),
        )
    }

    /// The contact forces `lambda(t)` of the three feet along the design.
    pub fn contact_forces(&self, t: f64) -> Option<SVector<f64, 3>> {
        Self::feedforward(&self.sys, &motion(&self.jets(t), |p, _| p)).map(|(_, l)| l)
    }
}

impl Segment<14, 6> for ContactSegment {
    fn state(&self, t: f64) -> State {
        let j = self.jets(t);
        TripodModel::join(
            &SVector::from_fn(|i, _| j[i][0]),
            &SVector::from_fn(|i, _| j[i][1]),
        )
    }

    fn input(&self, t: f64) -> Input {
        Self::feedforward(&self.sys, &motion(&self.jets(t), |p, _| p))
            .map_or(Input::from_element(f64::NAN), |(u, _)| u)
    }

    fn input_rate(&self, t: f64) -> Input {
        with_rate(&self.jets(t), |m| {
            Self::feedforward(&self.sys, m)
                .map_or(SVector::from_element(Dual64::from(f64::NAN)), |(u, _)| u)
        })
        .1
    }
}
