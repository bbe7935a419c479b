//! Mechanical systems with unilateral constraints, thesis (2.4):
//!
//! ```text
//! M(q) vdot - H(q, v) = S(q) u + W(q) lambda,    0 <= h(q) ⟂ lambda >= 0
//! ```
//!
//! A [`MechanicalSystem`] provides the terms of (2.4) for `NQ` generalized
//! coordinates, `NC` unilateral contacts and `NU` inputs. Every term is generic
//! over [`Real`] so that the sensitivity analysis can differentiate it exactly.
//! The hybrid layer ([`crate::hybrid`]) builds mode vector fields, guards and
//! jump maps from these terms without knowing which system it is.

mod corners;
mod ground;
mod plank_block;
mod plank_block_global;
mod superfluous;
mod tripod;

pub use ground::Ground;
pub use plank_block::PlankBlock;
pub use plank_block_global::GlobalPlankBlock;
pub use superfluous::{SuperfluousCheck, superfluous_contact_angle};
pub use tripod::{Tripod, TripodState, WorldTripod};

use crate::hybrid::Mode;
use crate::math::{Real, SpdFactor};
use nalgebra::{SMatrix, SVector};

/// The model's validity domain was left (e.g. the block slid off the plank).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct DomainViolation(pub String);

/// The terms of (2.4) at one state ([`MechanicalSystem::equation_terms`]).
#[derive(Debug, Clone, Copy)]
pub struct EquationTerms<T: Real, const NQ: usize, const NC: usize, const NU: usize> {
    /// `M(q)`.
    pub mass: SMatrix<T, NQ, NQ>,
    /// `H(q, v)`.
    pub bias: SVector<T, NQ>,
    /// `S(q)`.
    pub input: SMatrix<T, NQ, NU>,
    /// The contact terms, when asked for.
    pub contacts: Option<ContactTerms<T, NQ, NC>>,
}

/// The contact terms of (5.12) at one state.
#[derive(Debug, Clone, Copy)]
pub struct ContactTerms<T: Real, const NQ: usize, const NC: usize> {
    /// `W(q)`.
    pub jacobian: SMatrix<T, NQ, NC>,
    /// `(d/dt W^T) v`.
    pub curvature: SVector<T, NC>,
    /// `h(q)`.
    pub distances: SVector<T, NC>,
}

/// The terms of the constrained Euler-Lagrange equations (2.4) of one system.
pub trait MechanicalSystem<const NQ: usize, const NC: usize, const NU: usize>:
    Send + Sync + Clone
{
    /// Mass matrix `M(q)`, symmetric positive definite.
    fn mass_matrix<T: Real>(&self, q: &SVector<T, NQ>) -> SMatrix<T, NQ, NQ>;
    /// Centripetal, Coriolis, damping, spring and gravity terms `H(q, v)`.
    fn bias_forces<T: Real>(&self, q: &SVector<T, NQ>, v: &SVector<T, NQ>) -> SVector<T, NQ>;
    /// Generalized force directions of the inputs, `S(q)`.
    fn input_matrix<T: Real>(&self, q: &SVector<T, NQ>) -> SMatrix<T, NQ, NU>;
    /// Contact distances `h(q)`; contact `i` is closed when `h_i = 0`.
    fn contact_distances<T: Real>(&self, q: &SVector<T, NQ>) -> SVector<T, NC>;
    /// `W(q) = (dh/dq)^T` (2.3); column `i` is the force direction of contact `i`.
    fn contact_jacobian<T: Real>(&self, q: &SVector<T, NQ>) -> SMatrix<T, NQ, NC>;
    /// `(d/dt W^T) v`, the velocity-dependent part of the normal contact
    /// acceleration `xi_dot = W^T vdot + (d/dt W^T) v` (5.12).
    fn contact_curvature<T: Real>(&self, q: &SVector<T, NQ>, v: &SVector<T, NQ>) -> SVector<T, NC>;
    /// `M(q) a` (what the linearization (4.32) differentiates in `q`); by
    /// default through [`Self::mass_matrix`]. A system whose matrices are
    /// sparse may compute the product directly: with dual numbers that is
    /// several times cheaper.
    fn mass_matrix_times<T: Real>(&self, q: &SVector<T, NQ>, a: &SVector<T, NQ>) -> SVector<T, NQ> {
        self.mass_matrix(q) * a
    }
    /// `S(q) u`; by default through [`Self::input_matrix`].
    fn input_times<T: Real>(&self, q: &SVector<T, NQ>, u: &SVector<T, NU>) -> SVector<T, NQ> {
        self.input_matrix(q) * u
    }
    /// `(W(q) lambda, W(q)^T a, W(q)^T v)`; by default through
    /// [`Self::contact_jacobian`].
    fn contact_products<T: Real>(
        &self,
        q: &SVector<T, NQ>,
        lambda: &SVector<T, NC>,
        a: &SVector<T, NQ>,
        v: &SVector<T, NQ>,
    ) -> (SVector<T, NQ>, SVector<T, NC>, SVector<T, NC>) {
        let w = self.contact_jacobian(q);
        (w * lambda, w.transpose() * a, w.transpose() * v)
    }
    /// `M`, `H` and `S` at `(q, v)`, and with `contacts` also `W`, `(d/dt
    /// W^T) v` and `h`: every term the mode vector field (5.11) needs, in
    /// one call. By default through the single-term methods; a system whose
    /// terms share work (the tripod's sines and cosines) computes them
    /// together, with the same arithmetic as its single-term methods.
    #[inline(always)]
    fn equation_terms<T: Real>(
        &self,
        q: &SVector<T, NQ>,
        v: &SVector<T, NQ>,
        contacts: bool,
    ) -> EquationTerms<T, NQ, NC, NU> {
        EquationTerms {
            mass: self.mass_matrix(q),
            bias: self.bias_forces(q, v),
            input: self.input_matrix(q),
            contacts: contacts.then(|| ContactTerms {
                jacobian: self.contact_jacobian(q),
                curvature: self.contact_curvature(q, v),
                distances: self.contact_distances(q),
            }),
        }
    }
    /// The Cholesky factor of `mass = M(q)`; by default the general one
    /// ([`SpdFactor::new`]). A system whose `M` has structural zeros may skip
    /// them: the general factorization only subtracts exact zeros there, so
    /// the factor is the same bit for bit.
    #[inline]
    fn mass_factor<T: Real>(&self, mass: &SMatrix<T, NQ, NQ>) -> Option<SpdFactor<T, NQ>> {
        SpdFactor::new(mass)
    }
    /// Total mechanical energy (kinetic plus potential), for conservation checks.
    fn energy(&self, q: &SVector<f64, NQ>, v: &SVector<f64, NQ>) -> f64;
    /// Baumgarte parameter `eta` of (F.1), from the system's highest contact
    /// frequency (F.4).
    fn baumgarte_eta(&self) -> f64;
    /// Refuse states outside the model's validity domain; `mode` tells which
    /// contacts are closed (a block in the air may be anywhere above the
    /// plank's line, a block in contact must be on the plank).
    fn validity(
        &self,
        q: &SVector<f64, NQ>,
        v: &SVector<f64, NQ>,
        mode: Mode,
    ) -> Result<(), DomainViolation>;
    /// Coordinate names, in state order.
    fn coordinate_names(&self) -> [&'static str; NQ];
    /// Human-readable contact names, in guard order.
    fn contact_names(&self) -> [&'static str; NC];
}
