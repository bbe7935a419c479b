//! The hybrid-system view of a mechanical system with unilateral constraints
//! (Section 2.2, Chapter 4): modes as bitmasks over `c` guards, transitions
//! that close one more guard (Assumption 4.1), mode vector fields from the DAE
//! (5.12) with Baumgarte stabilization (F.1), and inelastic jump maps
//! (5.15)-(5.17) written once for any set of closing contacts.
//!
//! Nothing here assumes two guards or the plank-block.

mod linearize;
mod mode;
mod system;

#[cfg(test)]
mod three_guards_tests;

pub use linearize::Linearization;
pub use mode::{Mode, ModeSequence, mode_sequences};
pub use system::{Baumgarte, ConstrainedDynamics, HybridModel};
