//! Gain design on the local model of Chapter 4 (Section 6.2's recommendation):
//! a finite-horizon LQR along the extended reference through the conewise
//! jump of the positive homogenization (4.31), and a certificate that a gain
//! schedule stabilizes the local model in every cone with a quadratic
//! `V(t, z) = z^T P(t) z`.
//!
//! * [`Weights`]: `Q`, `R`, `Q_f`, with defaults scaled by the reference.
//! * [`Coordinates`]: the coordinates a segment's feedback acts on (all of
//!   them in free motion, the reduced ones in contact) and the inputs it uses.
//! * [`riccati_backward`]: `-Pdot = A^T P + P A - P B R^-1 B^T P + Q` by RK4.
//! * [`sampled`]: the discrete Riccati recursion on the zero-order-hold
//!   discretization for a controller sampling at a fixed rate.
//! * [`design`]: the Riccati equation per segment, backward from
//!   `P(tf) = Q_f`, joined at the nominal event by the jump bound
//!   `P(tau-) = sum_s G_s^T P(tau+) G_s` ([`JUMP_BOUND`]).
//! * [`GainTable`]: the designed `K(t)` and `P(t)` as tables, a
//!   [`crate::control::GainSchedule`], and the gains file format.
//! * [`certify`]: flow and jump margins of `V` for any gain schedule.

mod certificate;
mod coordinates;
mod riccati;
pub mod sampled;
mod setup;
mod table;
pub(crate) mod weights;

#[cfg(test)]
mod tests;

pub use certificate::{Candidate, Certificate, FlowMargin, JumpMargin, certify};
pub use coordinates::Coordinates;
pub use riccati::{DesignError, JUMP_BOUND, design, riccati_backward};
pub use setup::{certify_setup, check_table, design_table, needed_segments, setup_hash};
pub use table::{GainSegment, GainTable, TableError, design_hash};
pub use weights::{Weights, WeightsError};
