//! Exact first derivatives of mode vector fields and jump maps, as needed by
//! the positive homogenization: `A = D1 f`, `B = D2 f` (4.32) and `D1 g`
//! (4.47), by forward-mode automatic differentiation (num-dual), through the
//! implicit function theorem for the constrained dynamics.

use super::{HybridModel, Mode};
use crate::math::lift;
use crate::model::MechanicalSystem;
use nalgebra::{Const, SMatrix, SVector, U1};
use num_dual::{Derivative, DualSVec64};

/// `x` as dual numbers seeded with the unit directions: `x_i + e_i`.
fn seeded<const N: usize>(x: &SVector<f64, N>) -> SVector<DualSVec64<N>, N> {
    SVector::from_fn(|i, _| {
        DualSVec64::new(x[i], Derivative::derivative_generic(Const::<N>, U1, i))
    })
}

/// The derivatives carried by `y`, one row per entry.
fn derivatives<const R: usize, const N: usize>(
    y: &SVector<DualSVec64<N>, R>,
) -> SMatrix<f64, R, N> {
    SMatrix::from_fn(|r, c| y[r].eps.unwrap_generic(Const::<N>, U1)[c])
}

/// The linearization of a mode's vector field at `(x, u)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linearization<const NX: usize, const NU: usize> {
    /// `f(x, u)`.
    pub f: SVector<f64, NX>,
    /// `A = D1 f(x, u)`.
    pub a: SMatrix<f64, NX, NX>,
    /// `B = D2 f(x, u)`.
    pub b: SMatrix<f64, NX, NU>,
}

impl<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
    HybridModel<S, NQ, NX, NC, NU>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    /// `f`, `D1 f` and `D2 f` of mode `mode` at `(x, u)` (4.32), NaN where
    /// `f` is (a singular mass or Delassus matrix).
    ///
    /// By the implicit function theorem on (5.12) with (F.1): `vdot` and
    /// `lambda` solve `F(x, u, vdot, lambda) = 0`, where `F` is the residual
    /// of `M vdot - H - S u - W lambda = 0` and of the closed contacts'
    /// `W^T vdot + (d/dt W^T) v + 2 eta beta xi + eta^2 h = 0`. So
    /// `(D vdot, D lambda)` solves the same saddle-point system as `vdot`
    /// does, with right-hand side `-D F`, and `D F` needs only the model's
    /// functions (mass matrix, forces, contact Jacobian and curvature) in
    /// dual numbers, at the solution held fixed; the factorizations and
    /// solves stay real. For `u` the right-hand side is `(S, 0)` exactly.
    /// Measured against differentiating through the solves: 1.8 against
    /// 3.0 us in mode 11, 1.0 against 1.2 us in free flight (the Bundle's
    /// local-model tables linearize at every substep node). The tests check
    /// it against automatic differentiation of [`Self::vector_field`].
    pub fn linearize(
        &self,
        mode: Mode,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> Linearization<NX, NU> {
        self.try_linearize(mode, x, u).unwrap_or(Linearization {
            f: SVector::from_element(f64::NAN),
            a: SMatrix::from_element(f64::NAN),
            b: SMatrix::from_element(f64::NAN),
        })
    }

    fn try_linearize(
        &self,
        mode: Mode,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> Option<Linearization<NX, NU>> {
        let (q, v) = Self::split(x);
        let (d, m, terms) = self.dynamics_with_terms(mode, &q, &v, u)?;
        // D_x F at the solution, by forward-mode AD with (u, vdot, lambda)
        // fixed, in two passes of NQ directions: `q` seeded (`v` constant),
        // then `v` seeded (`q` constant), where only `H`, the curvature and
        // `xi` depend on `v`. Each derivative entry is the same chain rule as
        // with all NX directions seeded at once, without the other half's
        // zeros carried along.
        let ad = lift::<DualSVec64<NQ>, NQ>(&d.acceleration);
        let (qd, vq) = (seeded(&q), lift::<DualSVec64<NQ>, NQ>(&v));
        let mut f1q = self.system.mass_matrix_times(&qd, &ad)
            - self.system.bias_forces(&qd, &vq)
            - self.system.input_times(&qd, &lift::<DualSVec64<NQ>, NU>(u));
        let (qv, vd) = (lift::<DualSVec64<NQ>, NQ>(&q), seeded(&v));
        let f1v = -self.system.bias_forces(&qv, &vd);
        // In free flight there are no contact terms (and `saddle` ignores W).
        let mut f2x = SMatrix::<f64, NC, NX>::zeros();
        let w = terms.contacts.map_or(SMatrix::zeros(), |c| c.jacobian);
        if mode != Mode::FREE {
            let lambda = lift(&d.contact_forces);
            let (w_lambda, w_a, xi) = self.system.contact_products(&qd, &lambda, &ad, &vq);
            f1q -= w_lambda;
            f2x.fixed_columns_mut::<NQ>(0)
                .copy_from(&derivatives(&(w_a + self.constraint_bias(&qd, &vq, &xi))));
            let (_, w_a, xi) = self.system.contact_products(&qv, &lambda, &ad, &vd);
            f2x.fixed_columns_mut::<NQ>(NQ)
                .copy_from(&derivatives(&(w_a + self.constraint_bias(&qv, &vd, &xi))));
        }
        let mut f1x = SMatrix::<f64, NQ, NX>::zeros();
        f1x.fixed_columns_mut::<NQ>(0).copy_from(&derivatives(&f1q));
        f1x.fixed_columns_mut::<NQ>(NQ)
            .copy_from(&derivatives(&f1v));

        let (vdot_x, _) = Self::saddle(mode, &m, &w, &-f1x, &-f2x)?;
        let (vdot_u, _) =
            Self::saddle(mode, &m, &w, &terms.input, &SMatrix::<f64, NC, NU>::zeros())?;
        let mut a = SMatrix::<f64, NX, NX>::zeros();
        a.fixed_view_mut::<NQ, NQ>(0, NQ)
            .copy_from(&SMatrix::<f64, NQ, NQ>::identity());
        a.fixed_rows_mut::<NQ>(NQ).copy_from(&vdot_x);
        let mut b = SMatrix::<f64, NX, NU>::zeros();
        b.fixed_rows_mut::<NQ>(NQ).copy_from(&vdot_u);
        Some(Linearization {
            f: Self::join(&v, &d.acceleration),
            a,
            b,
        })
    }

    /// `D1 g` of the jump map into `post` at `x` (the jump maps do not depend
    /// on time, so `D2 g = 0`).
    pub fn jump_jacobian(&self, post: Mode, x: &SVector<f64, NX>) -> SMatrix<f64, NX, NX> {
        let (_, j) = num_dual::jacobian(
            |xd: SVector<DualSVec64<NX>, NX>| self.jump_map(post, &xd),
            x,
        );
        j
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::PlankBlock;
    use crate::scenario::Scenario;
    use nalgebra::Vector3;

    type Pb = HybridModel<PlankBlock, 4, 8, 2, 3>;

    fn model() -> Pb {
        HybridModel::new(PlankBlock::from_scenario(
            &Scenario::builtin("thesis").unwrap(),
        ))
    }

    #[test]
    fn ad_jacobians_match_central_differences_in_every_mode() {
        let m = model();
        let x = SVector::<f64, 8>::from([1.2, 0.16, 0.05, -0.15, 0.4, -1.0, 0.3, -0.6]);
        let u = Vector3::new(5.0, 40.0, -1.0);
        for mode in [Mode(0), Mode(1), Mode(2), Mode(3)] {
            let lin = m.linearize(mode, &x, &u);
            let d = 1e-6;
            for j in 0..8 {
                let mut xp = x;
                let mut xm = x;
                xp[j] += d;
                xm[j] -= d;
                let fd =
                    (m.vector_field(mode, &xp, &u) - m.vector_field(mode, &xm, &u)) / (2.0 * d);
                let scale = 1.0 + lin.a.column(j).amax();
                assert!(
                    (fd - lin.a.column(j)).amax() < 1e-6 * scale,
                    "mode {mode} column {j}"
                );
            }
            for j in 0..3 {
                let mut up = u;
                let mut um = u;
                up[j] += d;
                um[j] -= d;
                let fd =
                    (m.vector_field(mode, &x, &up) - m.vector_field(mode, &x, &um)) / (2.0 * d);
                assert!(
                    (fd - lin.b.column(j)).amax() < 1e-7,
                    "mode {mode} input {j}"
                );
            }
        }
    }

    /// `linearize` against forward-mode AD through the whole vector field
    /// (its solves included), to 1e-12 relative, in `mode` at `(x, u)`.
    fn assert_linearization_matches_ad<
        S: MechanicalSystem<NQ, NC, NU>,
        const NQ: usize,
        const NX: usize,
        const NC: usize,
        const NU: usize,
    >(
        m: &HybridModel<S, NQ, NX, NC, NU>,
        mode: Mode,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) {
        let (_, ad_a) = num_dual::jacobian(
            |xd: SVector<DualSVec64<NX>, NX>| m.vector_field(mode, &xd, &lift(u)),
            x,
        );
        let (_, ad_b) = num_dual::jacobian(
            |ud: SVector<DualSVec64<NU>, NU>| m.vector_field(mode, &lift(x), &ud),
            u,
        );
        let lin = m.linearize(mode, x, u);
        assert_eq!(lin.f, m.vector_field(mode, x, u), "mode {mode}");
        let err_a = (lin.a - ad_a).amax();
        let err_b = (lin.b - ad_b).amax();
        assert!(
            err_a < 1e-12 * (1.0 + ad_a.amax()),
            "mode {mode}: A {err_a:e}"
        );
        assert!(
            err_b < 1e-12 * (1.0 + ad_b.amax()),
            "mode {mode}: B {err_b:e}"
        );
    }

    #[test]
    fn implicit_linearization_matches_ad_through_the_solves() {
        let m = model();
        let u = Vector3::new(5.0, 40.0, -1.0);
        for x in [
            SVector::<f64, 8>::from([1.2, 0.16, 0.05, -0.15, 0.4, -1.0, 0.3, -0.6]),
            SVector::<f64, 8>::from([0.3, 0.15, -0.2, 0.4, -2.0, 0.1, 1.5, 3.0]),
        ] {
            for mode in [Mode(0), Mode(1), Mode(2), Mode(3)] {
                assert_linearization_matches_ad(&m, mode, &x, &u);
            }
        }
    }

    /// The same for the tripod (c = 3, every mode), at random states.
    #[test]
    fn tripod_implicit_linearization_matches_ad_through_the_solves() {
        use crate::model::Tripod;
        use crate::scenario::TripodScenario;
        let m = HybridModel::<Tripod, 7, 14, 3, 6>::new(Tripod::from_scenario(
            &TripodScenario::builtin(),
        ));
        let r = crate::math::samples(21, 3 * 20, -1.0, 1.0);
        for e in r.chunks(20) {
            let x = SVector::<f64, 14>::from_fn(|i, _| match i {
                0 => 1.5 + e[0],
                2 => 0.4 + 0.2 * e[2],
                3..=6 => 0.5 * e[i],
                _ => e[i],
            });
            let u = SVector::<f64, 6>::from_fn(|i, _| 20.0 * e[14 + i]);
            for mode in (0..8).map(Mode) {
                assert_linearization_matches_ad(&m, mode, &x, &u);
            }
        }
    }

    #[test]
    fn jump_jacobian_matches_central_differences() {
        let m = model();
        let x = SVector::<f64, 8>::from([0.8, 0.15, 0.0, -0.2, 0.0, -3.0, 0.0, 0.4]);
        for post in [Mode(1), Mode(2), Mode(3)] {
            let j = m.jump_jacobian(post, &x);
            for k in 0..8 {
                let d = 1e-6;
                let mut xp = x;
                let mut xm = x;
                xp[k] += d;
                xm[k] -= d;
                let fd = (m.jump_map(post, &xp) - m.jump_map(post, &xm)) / (2.0 * d);
                assert!((fd - j.column(k)).amax() < 1e-7, "post {post} column {k}");
            }
        }
    }
}
