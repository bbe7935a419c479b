//! The coordinates a segment's feedback controls, and the inputs it uses.
//!
//! In a mode with closed contacts the constrained directions (the closed
//! guards `h_i = 0` and their rates `xi_i = W_i^T v = 0`) are zeroed by the
//! jump map and then held by the constraint (Baumgarte-stabilized, (F.1)):
//! they have no decay to design or certify. The design and the certificate
//! act on the orthogonal complement of their gradients, the reduced
//! coordinates (`x_l`, `phi` and their rates for the plank-block in mode 11).
//! The inputs are those of the scenario's hand gains in that mode (the
//! plank-block's contact feedback leaves `tau_rot = 0`, (F.22)), so designed
//! gains act through the same input mapping.

use crate::hybrid::{HybridModel, Mode};
use crate::model::MechanicalSystem;
use nalgebra::{DMatrix, SMatrix, SVector};

/// The reduced coordinates and the inputs of one segment.
#[derive(Debug, Clone, PartialEq)]
pub struct Coordinates<const NX: usize, const NU: usize> {
    /// An orthonormal basis `N` (`NX x r`) of the reduced coordinates.
    pub basis: DMatrix<f64>,
    /// `N N^T`: the orthogonal projector onto them.
    pub projector: SMatrix<f64, NX, NX>,
    /// 1 for an input the feedback uses, 0 for one it leaves at zero.
    pub inputs: SVector<f64, NU>,
}

impl<const NX: usize, const NU: usize> Coordinates<NX, NU> {
    /// The coordinates of `mode` at the reference state `alpha`, with the
    /// inputs of `hand` (the scenario's gain there): the rows of `hand` that
    /// are not zero (every input when `hand` has none).
    pub fn of<S, const NQ: usize, const NC: usize>(
        model: &HybridModel<S, NQ, NX, NC, NU>,
        mode: Mode,
        alpha: &SVector<f64, NX>,
        hand: &SMatrix<f64, NU, NX>,
    ) -> Self
    where
        S: MechanicalSystem<NQ, NC, NU>,
    {
        let mut inputs =
            SVector::<f64, NU>::from_fn(|j, _| if hand.row(j).amax() > 0.0 { 1.0 } else { 0.0 });
        if inputs.sum() == 0.0 {
            inputs.fill(1.0);
        }
        let rows = constraint_rows(model, mode, alpha);
        let basis = if rows.is_empty() {
            DMatrix::identity(NX, NX)
        } else {
            null_space::<NX>(&rows)
        };
        let projector = SMatrix::from_fn(|r, c| basis.row(r).dot(&basis.row(c)));
        Self {
            basis,
            projector,
            inputs,
        }
    }

    /// The number of reduced coordinates.
    pub fn dim(&self) -> usize {
        self.basis.ncols()
    }

    /// `N^T M N` of a matrix on the full state.
    pub fn reduce(&self, m: &SMatrix<f64, NX, NX>) -> DMatrix<f64> {
        let full = DMatrix::from_column_slice(NX, NX, m.as_slice());
        self.basis.transpose() * full * &self.basis
    }

    /// `N M N^T`: a reduced matrix on the full state.
    pub fn embed(&self, m: &DMatrix<f64>) -> SMatrix<f64, NX, NX> {
        let full = &self.basis * m * self.basis.transpose();
        SMatrix::from_column_slice(full.as_slice())
    }

    /// `E (E^T R E)^-1 E^T` for a diagonal `R`: `R^-1` on the used inputs.
    pub fn input_weight_inverse(&self, r: &SVector<f64, NU>) -> SMatrix<f64, NU, NU> {
        SMatrix::from_diagonal(&self.inputs.component_div(r))
    }
}

/// The gradients of the closed guards and of their rates: `(W_i, 0)` and
/// `D_x (W_i^T v)` (by central differences), one row each.
fn constraint_rows<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    model: &HybridModel<S, NQ, NX, NC, NU>,
    mode: Mode,
    alpha: &SVector<f64, NX>,
) -> Vec<SVector<f64, NX>>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    let mut rows = Vec::new();
    for i in (0..NC).filter(|&i| mode.is_closed(i)) {
        rows.push(model.guard_gradient(i, alpha));
        rows.push(SVector::from_fn(|j, _| {
            let d = 1e-6 * alpha[j].abs().max(1.0);
            let mut up = *alpha;
            let mut down = *alpha;
            up[j] += d;
            down[j] -= d;
            (model.guard_rates(&up)[i] - model.guard_rates(&down)[i]) / (2.0 * d)
        }));
    }
    rows
}

/// An orthonormal basis of the vectors orthogonal to every row.
fn null_space<const NX: usize>(rows: &[SVector<f64, NX>]) -> DMatrix<f64> {
    let c = DMatrix::from_fn(rows.len(), NX, |r, j| rows[r][j]);
    let eig = (c.transpose() * &c).symmetric_eigen();
    let top = eig.eigenvalues.amax().max(f64::MIN_POSITIVE);
    let keep: Vec<usize> = (0..NX)
        .filter(|&j| eig.eigenvalues[j] <= 1e-10 * top)
        .collect();
    DMatrix::from_fn(NX, keep.len(), |r, j| eig.eigenvectors[(r, keep[j])])
}
