//! The sensitivity analysis of Chapter 4: the positive homogenization
//! (positively homogeneous time-triggered hybrid system) of a reference with
//! simultaneous guard activation.
//!
//! * [`EventGains`]: individual jump gains (4.46)/(B.25), sequence gains
//!   (4.49) for every admissible mode sequence, the a-vectors (4.39)/(5.22)
//!   and the conewise selection of the gain by the predicted first event
//!   (4.38)-(4.41), iterated for any number of guards.
//! * [`LocalModel`]: the local model (4.31) with `A = D1 f`, `B = D2 f`
//!   (4.32) along the extended reference, open loop or closed loop with
//!   `v = -K z` (B.51), integrated in continuous time or advanced tick by
//!   tick with state-transition matrices (zero-order-hold `v`).

mod jump_gain;
mod local_model;
mod transition;

#[cfg(test)]
mod many_guards_tests;

pub use jump_gain::{
    EventGains, HomogenizationError, IndividualGain, Selection, SequenceGain, ShapingCone,
};
pub use local_model::{LocalModel, LocalTrajectory};
pub use transition::{MAX_SUBSTEP, TickTransition, grid_transitions, tick_transitions, transition};

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tripod_tests;
