//! Scalar abstraction and small fixed-size linear algebra shared by the model,
//! the hybrid layer and the sensitivity analysis.
//!
//! Everything that the sensitivity analysis differentiates (vector fields,
//! jump maps, guards) is written once, generic over [`Real`], and evaluated
//! with `f64` for simulation and with forward-mode dual numbers
//! ([`num_dual::DualSVec64`]) for exact Jacobians (thesis (4.32), (4.46)).

use nalgebra::{RealField, SMatrix, SVector};
use std::ops::{Add, Div, Mul, Sub};

/// A real scalar: `f64` or a forward-mode dual number over `f64`.
pub trait Real:
    RealField
    + Copy
    + From<f64>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
}

impl<T> Real for T where
    T: RealField
        + Copy
        + From<f64>
        + Add<f64, Output = T>
        + Sub<f64, Output = T>
        + Mul<f64, Output = T>
        + Div<f64, Output = T>
{
}

/// Lift an `f64` vector into any [`Real`] type (the derivative part is zero).
pub fn lift<T: Real, const N: usize>(v: &SVector<f64, N>) -> SVector<T, N> {
    v.map(T::from)
}

/// Cholesky factor `A = L L^T` of a symmetric positive definite matrix,
/// computed once and applied to many right-hand sides (no pivoting, no
/// allocation; works for dual numbers).
#[derive(Debug, Clone, Copy)]
pub struct SpdFactor<T: Real, const N: usize> {
    l: SMatrix<T, N, N>,
}

impl<T: Real, const N: usize> SpdFactor<T, N> {
    /// Factor `a`; `None` when it is not numerically positive definite.
    // `#[inline]`: every caller (the mass-matrix solves of each vector field
    // evaluation) gets its own copy to inline, wherever the code-generation
    // units put it; without, whether it was inlined changed with unrelated
    // code (2.8 % more instructions in the timing study).
    #[inline]
    pub fn new(a: &SMatrix<T, N, N>) -> Option<Self> {
        let mut l = SMatrix::<T, N, N>::zeros();
        for j in 0..N {
            let mut d = a[(j, j)];
            for k in 0..j {
                d -= l[(j, k)] * l[(j, k)];
            }
            if d <= T::zero() || !d.is_finite() {
                return None;
            }
            let d = d.sqrt();
            l[(j, j)] = d;
            for i in (j + 1)..N {
                let mut s = a[(i, j)];
                for k in 0..j {
                    s -= l[(i, k)] * l[(j, k)];
                }
                l[(i, j)] = s / d;
            }
        }
        Some(Self { l })
    }

    /// The factor with lower triangle `l` (positive diagonal), computed
    /// elsewhere (a system's structured [`crate::model::MechanicalSystem::mass_factor`]).
    pub fn from_lower(l: SMatrix<T, N, N>) -> Self {
        Self { l }
    }

    /// The lower triangle `L` of `A = L L^T`.
    pub fn lower(&self) -> &SMatrix<T, N, N> {
        &self.l
    }

    /// `A^-1 b` for every column of `b`.
    #[inline]
    pub fn solve<const K: usize>(&self, b: &SMatrix<T, N, K>) -> SMatrix<T, N, K> {
        let l = &self.l;
        let mut x = *b;
        for c in 0..K {
            for i in 0..N {
                let mut s = x[(i, c)];
                for k in 0..i {
                    s -= l[(i, k)] * x[(k, c)];
                }
                x[(i, c)] = s / l[(i, i)];
            }
            for i in (0..N).rev() {
                let mut s = x[(i, c)];
                for k in (i + 1)..N {
                    s -= l[(k, i)] * x[(k, c)];
                }
                x[(i, c)] = s / l[(i, i)];
            }
        }
        x
    }
}

/// Solve `A x = b` for a symmetric positive definite `A`.
///
/// Returns `None` when `A` is not numerically positive definite.
pub fn spd_solve<T: Real, const N: usize, const K: usize>(
    a: &SMatrix<T, N, N>,
    b: &SMatrix<T, N, K>,
) -> Option<SMatrix<T, N, K>> {
    SpdFactor::new(a).map(|f| f.solve(b))
}

/// Solve a general square system `A x = b` by Gaussian elimination with
/// partial pivoting on the real part (for dual numbers the derivatives are
/// carried along). Returns `None` for a singular matrix.
pub fn lu_solve<T: Real, const N: usize>(
    a: &SMatrix<T, N, N>,
    b: &SVector<T, N>,
) -> Option<SVector<T, N>> {
    let mut m = *a;
    let mut x = *b;
    for col in 0..N {
        let (piv, val) =
            (col..N)
                .map(|r| (r, m[(r, col)].abs()))
                .fold(
                    (col, T::from(-1.0)),
                    |acc, e| if e.1 > acc.1 { e } else { acc },
                );
        if !val.is_finite() || val <= T::from(1e-300) {
            return None;
        }
        m.swap_rows(piv, col);
        x.swap_rows(piv, col);
        for r in (col + 1)..N {
            let f = m[(r, col)] / m[(col, col)];
            for c in col..N {
                let d = f * m[(col, c)];
                m[(r, c)] -= d;
            }
            let d = f * x[col];
            x[r] -= d;
        }
    }
    for r in (0..N).rev() {
        let mut s = x[r];
        for c in (r + 1)..N {
            s -= m[(r, c)] * x[c];
        }
        x[r] = s / m[(r, r)];
    }
    Some(x)
}

/// True when every entry is finite.
pub fn all_finite<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> bool {
    m.iter().all(|v| v.is_finite())
}

/// Deterministic pseudo-random numbers in [lo, hi) (xorshift), so tests
/// need no extra dependency and are reproducible.
#[cfg(test)]
pub(crate) fn samples(seed: u64, n: usize, lo: f64, hi: f64) -> Vec<f64> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            lo + (hi - lo) * ((s >> 11) as f64 / (1u64 << 53) as f64)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};
    use num_dual::DualSVec64;

    #[test]
    fn spd_solve_matches_inverse() {
        let a = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        let b = Vector3::new(1.0, -2.0, 0.5);
        let x = spd_solve(&a, &b).unwrap();
        assert!((a * x - b).norm() < 1e-14);
        assert!(spd_solve(&(-a), &b).is_none());
    }

    #[test]
    fn spd_solve_differentiates_through_dual_numbers() {
        // d/ds of A(s)^-1 b at s = 0 with A(s) = A + s I equals -A^-1 A^-1 b.
        let a = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        let b = Vector3::new(1.0, -2.0, 0.5);
        let (_, d) = num_dual::jacobian(
            |s: SVector<DualSVec64<1>, 1>| {
                let a_s = a.map(DualSVec64::<1>::from) + Matrix3::identity() * s[0];
                spd_solve(&a_s, &lift(&b)).unwrap()
            },
            &SVector::<f64, 1>::zeros(),
        );
        let ainv = a.try_inverse().unwrap();
        let expected = -ainv * ainv * b;
        assert!((d.column(0) - expected).norm() < 1e-13);
    }

    #[test]
    fn lu_solve_pivots() {
        let a = Matrix3::new(0.0, 1.0, 2.0, 1.0, 0.0, 3.0, 4.0, -3.0, 8.0);
        let b = Vector3::new(1.0, 2.0, 3.0);
        let x = lu_solve(&a, &b).unwrap();
        assert!((a * x - b).norm() < 1e-13);
        assert!(lu_solve(&Matrix3::zeros(), &b).is_none());
    }
}
