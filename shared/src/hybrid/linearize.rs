//! Exact first derivatives of mode vector fields and jump maps by
//! forward-mode automatic differentiation (num-dual), as needed by the
//! positive homogenization: `A = D1 f`, `B = D2 f` (4.32) and `D1 g` (4.47).

use super::{HybridModel, Mode};
use crate::math::lift;
use crate::model::MechanicalSystem;
use nalgebra::{SMatrix, SVector};
use num_dual::DualSVec64;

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
    /// `f`, `D1 f` and `D2 f` of mode `mode` at `(x, u)` (4.32).
    pub fn linearize(
        &self,
        mode: Mode,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> Linearization<NX, NU> {
        let (f, a) = num_dual::jacobian(
            |xd: SVector<DualSVec64<NX>, NX>| self.vector_field(mode, &xd, &lift(u)),
            x,
        );
        let (_, b) = num_dual::jacobian(
            |ud: SVector<DualSVec64<NU>, NU>| self.vector_field(mode, &lift(x), &ud),
            u,
        );
        Linearization { f, a, b }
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
