//! The LQR weights `Q`, `R`, `Q_f` (diagonal) and their defaults, scaled by
//! the reference's own magnitudes (Bryson's rule): a position error of the
//! reference's largest displacement, a velocity error of its largest speed
//! and an input of its largest feedforward cost the same.

use crate::reference::ExtendedReference;
use nalgebra::{SMatrix, SVector};

/// The relative input weight of the default `R` (1: Bryson's rule as is).
pub const RHO_DEFAULT: f64 = 1.0;

/// Diagonal weights of the cost `z(tf)^T Q_f z(tf) + int z^T Q z + v^T R v dt`.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights<const NX: usize, const NU: usize> {
    /// `diag Q`, entries >= 0.
    pub q: SVector<f64, NX>,
    /// `diag R`, entries > 0.
    pub r: SVector<f64, NU>,
    /// `diag Q_f`, entries >= 0.
    pub qf: SVector<f64, NX>,
}

/// Weights that are not a valid LQR cost.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WeightsError {
    /// A diagonal of the wrong length.
    #[error("--{flag}: needs {expected} comma-separated entries (got {got})")]
    Length {
        /// `q`, `r` or `qf`.
        flag: &'static str,
        /// The state or input dimension.
        expected: usize,
        /// What was given.
        got: usize,
    },
    /// `Q` or `Q_f` with a negative (or non-finite) entry.
    #[error(
        "--{flag}: entry {index} is {value}; Q and Q_f must be positive semidefinite (every diagonal entry >= 0)"
    )]
    Negative {
        /// `q` or `qf`.
        flag: &'static str,
        /// 0-based entry.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// `R` with an entry that is not positive.
    #[error(
        "--r: entry {index} is {value}; R must be positive definite (every diagonal entry > 0)"
    )]
    NotPositiveDefinite {
        /// 0-based entry.
        index: usize,
        /// Its value.
        value: f64,
    },
}

impl<const NX: usize, const NU: usize> Weights<NX, NU> {
    /// The defaults: `Q = diag(1/c_q^2 (positions), 1/c_v^2 (velocities))`
    /// with `c_q` the reference's largest displacement from `alpha(t0)` and
    /// `c_v` its largest speed (the nominal reference, sampled at 1 ms), `R =
    /// RHO_DEFAULT / c_u^2 I` with `c_u` the largest feedforward entry, and
    /// `Q_f = Q`.
    pub fn defaults(reference: &ExtendedReference<NX, NU>) -> Self {
        let nq = NX / 2;
        let (mut cq, mut cv, mut cu) = (0.0f64, 0.0f64, 0.0f64);
        let n = ((reference.tf - reference.t0) / 1e-3).ceil() as usize;
        let a0 = reference.nominal_state(reference.t0);
        for j in 0..=n {
            let t = reference.t0 + (reference.tf - reference.t0) * j as f64 / n as f64;
            let (a, u) = (reference.nominal_state(t), reference.nominal_input(t));
            for i in 0..nq {
                cq = cq.max((a[i] - a0[i]).abs());
                cv = cv.max(a[nq + i].abs());
            }
            cu = cu.max(u.amax());
        }
        let floor = |c: f64| if c > 1e-9 { c } else { 1.0 };
        let q = SVector::from_fn(|i, _| {
            let c = floor(if i < nq { cq } else { cv });
            1.0 / (c * c)
        });
        let r = SVector::from_element(RHO_DEFAULT / floor(cu).powi(2));
        Self { q, r, qf: q }
    }

    /// Check and build from diagonals given on the command line.
    pub fn from_diagonals(q: &[f64], r: &[f64], qf: &[f64]) -> Result<Self, WeightsError> {
        let take = |flag, v: &[f64], n: usize| {
            if v.len() == n {
                Ok(())
            } else {
                Err(WeightsError::Length {
                    flag,
                    expected: n,
                    got: v.len(),
                })
            }
        };
        take("q", q, NX)?;
        take("r", r, NU)?;
        take("qf", qf, NX)?;
        for (flag, v) in [("q", q), ("qf", qf)] {
            if let Some((index, &value)) = v
                .iter()
                .enumerate()
                .find(|(_, x)| !(**x >= 0.0 && x.is_finite()))
            {
                return Err(WeightsError::Negative { flag, index, value });
            }
        }
        if let Some((index, &value)) = r
            .iter()
            .enumerate()
            .find(|(_, x)| !(**x > 0.0 && x.is_finite()))
        {
            return Err(WeightsError::NotPositiveDefinite { index, value });
        }
        Ok(Self {
            q: SVector::from_column_slice(q),
            r: SVector::from_column_slice(r),
            qf: SVector::from_column_slice(qf),
        })
    }

    /// `Q` as a matrix.
    pub fn q_matrix(&self) -> SMatrix<f64, NX, NX> {
        SMatrix::from_diagonal(&self.q)
    }

    /// `Q_f` as a matrix.
    pub fn qf_matrix(&self) -> SMatrix<f64, NX, NX> {
        SMatrix::from_diagonal(&self.qf)
    }
}
