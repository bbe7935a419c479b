//! Simulation: an embedded Runge-Kutta pair with dense output, the
//! event-based hybrid simulator with exact impact location, and a Moreau-Jean
//! time-stepping scheme (F.2) to cross-check it.

pub mod dense;
pub mod dopri;

pub use dense::DenseTrajectory;
pub use dopri::{
    Accepted, DenseStep, Dopri5, IntegrationError, MAX_STEPS, Ode, Tolerances, integrate,
};
pub mod complementarity;
pub mod event;
mod locate;
pub mod moreau;

pub use event::{
    ContactForceLog, Contacts, Event, EventSimulator, HybridState, InputLaw, Observer, Passed,
    SimError, SimOptions,
};
pub use moreau::MoreauJean;

#[cfg(test)]
mod tests;
