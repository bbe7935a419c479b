//! Mode vector fields, guards and jump maps of a [`MechanicalSystem`].

use super::Mode;
use crate::math::{Real, SpdFactor};
use crate::model::{EquationTerms, MechanicalSystem};
use nalgebra::{SMatrix, SVector};

/// Baumgarte constraint stabilization (F.1): `xi_dot + 2 eta beta xi + eta^2 h = 0`
/// for every closed contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Baumgarte {
    /// `eta` [rad/s], from (F.4).
    pub eta: f64,
    /// `beta`, 1 as in the thesis.
    pub beta: f64,
}

/// Accelerations and contact forces of one mode at one state.
#[derive(Debug, Clone, Copy)]
pub struct ConstrainedDynamics<T: Real, const NQ: usize, const NC: usize> {
    /// `vdot`.
    pub acceleration: SVector<T, NQ>,
    /// `lambda`; zero for open contacts. Negative means a held contact pulls.
    pub contact_forces: SVector<T, NC>,
}

/// A mechanical system seen as a hybrid system: `NQ` coordinates, state
/// `x = (q, v)` of dimension `NX = 2 NQ` (5.10), `NC` guards, `NU` inputs.
#[derive(Debug, Clone)]
pub struct HybridModel<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize> {
    /// The mechanical system.
    pub system: S,
    /// Constraint stabilization of closed contacts.
    pub baumgarte: Baumgarte,
}

impl<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
    HybridModel<S, NQ, NX, NC, NU>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    /// Wrap a system, with `eta` from (F.4) and `beta = 1`.
    pub fn new(system: S) -> Self {
        const { assert!(NX == 2 * NQ, "the state is (q, v)") };
        assert!(NC <= 32, "at most 32 guards");
        let eta = system.baumgarte_eta();
        Self {
            system,
            baumgarte: Baumgarte { eta, beta: 1.0 },
        }
    }

    /// The number of guards `c`.
    pub const fn guards(&self) -> usize {
        NC
    }

    /// Split `x = (q, v)`.
    pub fn split<T: Real>(x: &SVector<T, NX>) -> (SVector<T, NQ>, SVector<T, NQ>) {
        (
            x.fixed_rows::<NQ>(0).into_owned(),
            x.fixed_rows::<NQ>(NQ).into_owned(),
        )
    }

    /// Join `(q, v)` into `x`.
    pub fn join<T: Real>(q: &SVector<T, NQ>, v: &SVector<T, NQ>) -> SVector<T, NX> {
        let mut x = SVector::<T, NX>::zeros();
        x.fixed_rows_mut::<NQ>(0).copy_from(q);
        x.fixed_rows_mut::<NQ>(NQ).copy_from(v);
        x
    }

    /// Solve the DAE (5.12) with Baumgarte stabilization (F.1) in `mode`:
    ///
    /// ```text
    /// M vdot - H = S u + sum_{i closed} W_i lambda_i,
    /// W_i^T vdot + (d/dt W_i^T) v + 2 eta beta xi_i + eta^2 h_i = 0   (i closed)
    /// ```
    ///
    /// by the Schur complement on the Delassus matrix `G = W^T M^-1 W`,
    /// restricted to the closed contacts (open rows are replaced by the
    /// identity, so the size stays `NC` for every mode).
    pub fn dynamics<T: Real>(
        &self,
        mode: Mode,
        x: &SVector<T, NX>,
        u: &SVector<T, NU>,
    ) -> Option<ConstrainedDynamics<T, NQ, NC>> {
        let (q, v) = Self::split(x);
        self.dynamics_with_terms(mode, &q, &v, u).map(|(d, ..)| d)
    }

    /// [`Self::dynamics`] at `(q, v)`, with the factored mass matrix and the
    /// terms it was computed from (the linearization reuses them).
    #[allow(clippy::type_complexity)]
    #[inline(always)]
    pub(crate) fn dynamics_with_terms<T: Real>(
        &self,
        mode: Mode,
        q: &SVector<T, NQ>,
        v: &SVector<T, NQ>,
        u: &SVector<T, NU>,
    ) -> Option<(
        ConstrainedDynamics<T, NQ, NC>,
        SpdFactor<T, NQ>,
        EquationTerms<T, NQ, NC, NU>,
    )> {
        let terms = self.system.equation_terms(q, v, mode != Mode::FREE);
        let m = self.system.mass_factor(&terms.mass)?;
        let rhs = terms.bias + terms.input * u;
        let Some(c) = &terms.contacts else {
            let d = ConstrainedDynamics {
                acceleration: m.solve(&rhs),
                contact_forces: SVector::zeros(),
            };
            return Some((d, m, terms));
        };
        let xi = c.jacobian.transpose() * v;
        let (acceleration, contact_forces) = Self::saddle(
            mode,
            &m,
            &c.jacobian,
            &rhs,
            &-self.baumgarte_bias(c.curvature, &xi, c.distances),
        )?;
        let d = ConstrainedDynamics {
            acceleration,
            contact_forces,
        };
        Some((d, m, terms))
    }

    /// The terms of the stabilized contact constraint (F.1) other than
    /// `W^T vdot`: `(d/dt W^T) v + 2 eta beta xi + eta^2 h`, given `xi = W^T v`.
    pub(crate) fn constraint_bias<T: Real>(
        &self,
        q: &SVector<T, NQ>,
        v: &SVector<T, NQ>,
        xi: &SVector<T, NC>,
    ) -> SVector<T, NC> {
        self.baumgarte_bias(
            self.system.contact_curvature(q, v),
            xi,
            self.system.contact_distances(q),
        )
    }

    /// [`Self::constraint_bias`] from the curvature `(d/dt W^T) v`, `xi` and `h`.
    fn baumgarte_bias<T: Real>(
        &self,
        curvature: SVector<T, NC>,
        xi: &SVector<T, NC>,
        distances: SVector<T, NC>,
    ) -> SVector<T, NC> {
        let (eta, beta) = (self.baumgarte.eta, self.baumgarte.beta);
        curvature + xi * T::from(2.0 * eta * beta) + distances * T::from(eta * eta)
    }

    /// Solve the saddle-point system of (5.12) in `mode` for `K` right-hand
    /// sides: `M a - W lambda = r1`, `W_i^T a = r2_i` for every closed
    /// contact `i` and `lambda_i = 0` for every open one, by the Schur
    /// complement on the Delassus matrix `G = W^T M^-1 W`.
    #[inline(always)]
    pub(crate) fn saddle<T: Real, const K: usize>(
        mode: Mode,
        m: &SpdFactor<T, NQ>,
        w: &SMatrix<T, NQ, NC>,
        r1: &SMatrix<T, NQ, K>,
        r2: &SMatrix<T, NC, K>,
    ) -> Option<(SMatrix<T, NQ, K>, SMatrix<T, NC, K>)> {
        let z = m.solve(r1);
        if mode == Mode::FREE {
            return Some((z, SMatrix::zeros()));
        }
        let y = m.solve(w);
        let mut g = w.transpose() * y;
        let lambda = solve_closed(&mut g, r2 - w.transpose() * z, mode)?;
        Some((z + y * lambda, lambda))
    }

    /// The mode vector field `sigma f(x, u) = (v, vdot)` (5.11).
    ///
    /// Returns NaNs when the mass matrix or the Delassus matrix is singular
    /// (never inside the model's validity domain).
    pub fn vector_field<T: Real>(
        &self,
        mode: Mode,
        x: &SVector<T, NX>,
        u: &SVector<T, NU>,
    ) -> SVector<T, NX> {
        match self.dynamics(mode, x, u) {
            Some(d) => {
                let (_, v) = Self::split(x);
                Self::join(&v, &d.acceleration)
            }
            None => SVector::from_element(T::from(f64::NAN)),
        }
    }

    /// Guard functions `gamma^{s}(x) = h_s(q)` (5.14), one per contact.
    pub fn guard_values<T: Real>(&self, x: &SVector<T, NX>) -> SVector<T, NC> {
        let (q, _) = Self::split(x);
        self.system.contact_distances(&q)
    }

    /// Normal contact velocities `xi = W^T v`, the time derivatives of the guards.
    pub fn guard_rates(&self, x: &SVector<f64, NX>) -> SVector<f64, NC> {
        let (q, v) = Self::split(x);
        self.system.contact_jacobian(&q).transpose() * v
    }

    /// `D1 gamma^{s}`: the gradient of guard `i` with respect to the state, `(W_i, 0)`.
    pub fn guard_gradient(&self, i: usize, x: &SVector<f64, NX>) -> SVector<f64, NX> {
        let (q, _) = Self::split(x);
        let w = self.system.contact_jacobian(&q);
        let mut d = SVector::<f64, NX>::zeros();
        d.fixed_rows_mut::<NQ>(0).copy_from(&w.column(i));
        d
    }

    /// The inelastic jump map into mode `post` ((5.15)-(5.17), (2.20) with
    /// restitution 0): positions are kept, and the velocity is the
    /// M-orthogonal projection of `v^-` onto `{v : W_i^T v = 0 for every i closed in post}`.
    /// Contacts already closed before the jump have `xi_i = 0` and stay closed.
    ///
    /// Because it is a projection onto an intersection of subspaces, closing
    /// guards one at a time or all at once gives the same result
    /// (associativity, Definition 4.1).
    pub fn jump_map<T: Real>(&self, post: Mode, x: &SVector<T, NX>) -> SVector<T, NX> {
        let (q, v) = Self::split(x);
        let (dv, _) = self.impulse(post, &q, &v);
        Self::join(&q, &(v + dv))
    }

    /// The velocity change and contact impulses `Lambda` of the jump into `post`.
    pub fn impulse<T: Real>(
        &self,
        post: Mode,
        q: &SVector<T, NQ>,
        v: &SVector<T, NQ>,
    ) -> (SVector<T, NQ>, SVector<T, NC>) {
        let m = self
            .system
            .mass_factor(&self.system.mass_matrix(q))
            .expect("mass matrix must be positive definite");
        let w = self.system.contact_jacobian(q);
        let y = m.solve(&w);
        let mut g = w.transpose() * y;
        let xi = w.transpose() * v;
        let lambda =
            solve_closed(&mut g, -xi, post).expect("contact directions must be independent");
        (y * lambda, lambda)
    }
}

/// Solve `G_c lambda_c = b_c` on the closed contacts of `mode` for `K`
/// right-hand sides (the rows of the Delassus matrix `G = W^T M^-1 W` that
/// belong to open contacts are replaced by identity rows with a zero
/// right-hand side, so the system keeps its fixed size `NC` for every mode
/// and `lambda` is zero on open contacts).
fn solve_closed<T: Real, const NC: usize, const K: usize>(
    g: &mut SMatrix<T, NC, NC>,
    mut b: SMatrix<T, NC, K>,
    mode: Mode,
) -> Option<SMatrix<T, NC, K>> {
    for i in (0..NC).filter(|&i| !mode.is_closed(i)) {
        for j in 0..NC {
            g[(i, j)] = T::zero();
            g[(j, i)] = T::zero();
        }
        g[(i, i)] = T::one();
        b.row_mut(i).fill(T::zero());
    }
    Some(SpdFactor::new(g)?.solve(&b))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::PlankBlock;
    use crate::scenario::Scenario;
    use nalgebra::{SVector, Vector3};

    type Pb = HybridModel<PlankBlock, 4, 8, 2, 3>;

    fn model() -> Pb {
        HybridModel::new(PlankBlock::from_scenario(
            &Scenario::builtin("thesis").unwrap(),
        ))
    }

    fn pre_impact_states() -> Vec<SVector<f64, 8>> {
        // Configurations with both corners on the plank (theta = 0, y = 0.15)
        // and varied velocities approaching the plank, plus tilted ones.
        let mut out = Vec::new();
        let mut s = 12345u64;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..40 {
            let q = [
                0.8 + 1.5 * rnd().abs(),
                0.15 + 0.05 * rnd(),
                0.2 * rnd(),
                0.3 * rnd(),
            ];
            let v = [rnd(), -3.0 + rnd(), 2.0 * rnd(), 2.0 * rnd()];
            out.push(SVector::<f64, 8>::from_iterator(q.into_iter().chain(v)));
        }
        out
    }

    #[test]
    fn jump_maps_are_associative() {
        // Definition 4.1: 11<-00 = 11<-01 o 01<-00 = 11<-10 o 10<-00.
        let m = model();
        let full = Mode::full(2);
        for x in pre_impact_states() {
            let direct = m.jump_map(full, &x);
            let via01 = m.jump_map(full, &m.jump_map(Mode::guard(0), &x));
            let via10 = m.jump_map(full, &m.jump_map(Mode::guard(1), &x));
            assert!((direct - via01).amax() < 1e-12, "{direct} vs {via01}");
            assert!((direct - via10).amax() < 1e-12, "{direct} vs {via10}");
        }
    }

    #[test]
    fn jump_map_closes_the_contacts_and_keeps_positions() {
        let m = model();
        for x in pre_impact_states() {
            for post in [Mode::guard(0), Mode::guard(1), Mode::full(2)] {
                let y = m.jump_map(post, &x);
                let xi = m.guard_rates(&y);
                for i in 0..2 {
                    if post.is_closed(i) {
                        assert!(xi[i].abs() < 1e-12);
                    }
                }
                assert_eq!(y.fixed_rows::<4>(0), x.fixed_rows::<4>(0));
                // An inelastic impact dissipates kinetic energy.
                let (q, v) = Pb::split(&x);
                let (_, vp) = Pb::split(&y);
                let mm = m.system.mass_matrix(&q);
                assert!(vp.dot(&(mm * vp)) <= v.dot(&(mm * v)) + 1e-12);
            }
        }
    }

    #[test]
    fn single_contact_jump_matches_5_15() {
        // (5.15): v+ = (I - M^-1 W1 (W1' M^-1 W1)^-1 W1') v-.
        let m = model();
        for x in pre_impact_states().into_iter().take(10) {
            let (q, v) = Pb::split(&x);
            let mm = m.system.mass_matrix(&q);
            let minv = mm.try_inverse().unwrap();
            let w1 = m.system.contact_jacobian(&q).column(0).into_owned();
            let scale = (w1.transpose() * minv * w1)[(0, 0)];
            let p = nalgebra::Matrix4::identity() - minv * w1 * w1.transpose() / scale;
            let (_, vp) = Pb::split(&m.jump_map(Mode::guard(0), &x));
            assert!((vp - p * v).amax() < 1e-12);
        }
    }

    #[test]
    fn closed_contacts_are_held_by_the_constrained_dynamics() {
        let m = model();
        let x = m.jump_map(
            Mode::full(2),
            &SVector::<f64, 8>::from([1.0, 0.15, 0.0, -0.1, 0.2, -3.0, 0.0, -0.5]),
        );
        let u = Vector3::new(10.0, -30.0, 0.0);
        let d = m.dynamics(Mode::full(2), &x, &u).unwrap();
        let (q, v) = Pb::split(&x);
        let w = m.system.contact_jacobian(&q);
        let xi_dot = w.transpose() * d.acceleration + m.system.contact_curvature(&q, &v);
        assert!(xi_dot.amax() < 1e-9, "{xi_dot}");
        // Free motion: no contact force.
        let f = m.dynamics(Mode::FREE, &x, &u).unwrap();
        assert_eq!(f.contact_forces, nalgebra::Vector2::zeros());
    }
}
