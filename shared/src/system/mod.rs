//! The registry of systems (ARCHITECTURE.md "Systems"): one place that maps
//! a scenario's `system` to its model, its reference design and its sizes
//! `(NQ, NX, NC, NU)`, so that everything else is written once, generic in
//! the sizes, and chosen once at start-up.
//!
//! * [`SystemId`]: the registered systems by name (`"plank-block"`,
//!   `"tripod"`), the name a scenario's `system` key and a Bundle's header
//!   (`Bundle::model`) carry.
//! * [`System`]: what a system provides: its mechanics, scenario type,
//!   reference design, feedback gains, control settings and perturbation.
//!   [`PlankBlockSystem`] and [`TripodSystem`] are the entries.
//! * [`Setup`]: everything a scenario defines, computed once, generic in
//!   the system ([`PlankBlockSetup`] and [`TripodSetup`] are its aliases).
//! * [`dispatch`]: the one `match` from a [`SystemId`] to code generic in
//!   the system and its sizes ([`SystemVisitor`]); [`prepare`] does the same
//!   from a parsed scenario to a [`Setup`] ([`SetupVisitor`]).
//!
//! Adding a system: implement [`crate::model::MechanicalSystem`], design its
//! reference and gains, add its scenario type to
//! [`crate::scenario::SystemScenario`], implement [`System`] and add one
//! variant to [`SystemId`] and one arm to [`dispatch`].

mod plank_block;
mod setup;
mod tripod;

pub use plank_block::PlankBlockSystem;
pub use setup::{
    ControlSettings, PlankBlockSetup, Setup, SetupError, TripodSetup, perturbed_state,
};
pub use tripod::TripodSystem;

use crate::control::GainSchedule;
use crate::hybrid::HybridModel;
use crate::model::MechanicalSystem;
use crate::reference::ExtendedReference;
use crate::scenario::{SystemScenario, TRIPOD_SYSTEM};

/// A registered system.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SystemId {
    /// The thesis's plank-block (Chapter 5), `system = "plank-block"` (the default).
    PlankBlock,
    /// The tripod on a plank (TRIPOD.md), `system = "tripod"`.
    Tripod,
}

/// The dimensions of a system: coordinates, states, guards, inputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sizes {
    /// `NQ`.
    pub nq: usize,
    /// `NX = 2 NQ`.
    pub nx: usize,
    /// `NC`, the number of guards.
    pub nc: usize,
    /// `NU`.
    pub nu: usize,
}

impl SystemId {
    /// Every registered system.
    pub const ALL: [SystemId; 2] = [SystemId::PlankBlock, SystemId::Tripod];

    /// The name of a scenario's `system` key and of a Bundle's header.
    pub fn name(self) -> &'static str {
        match self {
            SystemId::PlankBlock => "plank-block",
            SystemId::Tripod => TRIPOD_SYSTEM,
        }
    }

    /// The system of that name.
    pub fn from_name(name: &str) -> Option<SystemId> {
        Self::ALL.into_iter().find(|id| id.name() == name)
    }

    /// Its dimensions (read off [`dispatch`], the one place that names them).
    pub fn sizes(self) -> Sizes {
        struct Read;
        impl SystemVisitor for Read {
            type Output = Sizes;
            fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
                self,
            ) -> Sizes
            where
                Y: System<NQ, NX, NC, NU>,
            {
                Sizes {
                    nq: NQ,
                    nx: NX,
                    nc: NC,
                    nu: NU,
                }
            }
        }
        dispatch(self, Read)
    }
}

/// What a registered system provides, for `NQ` coordinates, `NX = 2 NQ`
/// states, `NC` guards and `NU` inputs.
pub trait System<const NQ: usize, const NX: usize, const NC: usize, const NU: usize>:
    Sized + 'static
{
    /// Its registry entry.
    const ID: SystemId;
    /// The mechanical system (2.4).
    type Mechanics: MechanicalSystem<NQ, NC, NU> + Sync + 'static;
    /// Its resolved scenario.
    type Scenario: Clone + std::fmt::Debug + Send + Sync + 'static;
    /// Its RS feedback gains `K(t, i, 1)`.
    type Gains: GainSchedule<NX, NU> + Send + Sync + 'static;
    /// What its reference design reports about the nominal event.
    type Impact: Clone + std::fmt::Debug + Send + Sync;
    /// The names of the inputs `u`, in order (CSV columns, text reports).
    const INPUT_NAMES: [&'static str; NU];

    /// The scenario, if `s` is one of this system's.
    fn scenario(s: &SystemScenario) -> Option<&Self::Scenario>;
    /// The hybrid model of a scenario, without its reference (what a plant
    /// needs next to a Bundle).
    fn model(
        s: &Self::Scenario,
    ) -> Result<HybridModel<Self::Mechanics, NQ, NX, NC, NU>, SetupError>;
    /// The reference design and what it reports.
    fn design(
        model: &HybridModel<Self::Mechanics, NQ, NX, NC, NU>,
        s: &Self::Scenario,
    ) -> Result<(ExtendedReference<NX, NU>, Self::Impact), SetupError>;
    /// The feedback gains of the scenario's `[control]`.
    fn gains(
        model: &HybridModel<Self::Mechanics, NQ, NX, NC, NU>,
        s: &Self::Scenario,
    ) -> Self::Gains;
    /// The control rate and the input in the unspecified modes.
    fn control(s: &Self::Scenario) -> ControlSettings;
    /// The perturbation direction and `eps` of `[perturbation]`.
    fn perturbation(s: &Self::Scenario) -> ([f64; NX], f64);
    /// The two built-in perturbation directions `(d_1, d_2)` that a seeded
    /// perturbation (`--perturb-seed`: soak and timing-study episodes)
    /// blends, `a d_1 + (1 - a) d_2`.
    fn seeded_directions() -> [[f64; NX]; 2];
    /// The scenario's `name`.
    fn name(s: &Self::Scenario) -> &str;
    /// The scenario's canonical JSON (parses back into the same scenario).
    fn canonical_json(s: &Self::Scenario) -> String;
    /// Its hash (names and validates Bundles).
    fn hash64(s: &Self::Scenario) -> u64;
}

/// Code generic in the system and its sizes, run by [`dispatch`].
pub trait SystemVisitor {
    /// What it produces.
    type Output;
    /// Run for system `Y`.
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
    ) -> Self::Output
    where
        Y: System<NQ, NX, NC, NU>;
}

/// Run `visitor` for the registered system `id`: the one place that names
/// each system's sizes.
pub fn dispatch<V: SystemVisitor>(id: SystemId, visitor: V) -> V::Output {
    match id {
        SystemId::PlankBlock => visitor.visit::<PlankBlockSystem, 4, 8, 2, 3>(),
        SystemId::Tripod => visitor.visit::<TripodSystem, 7, 14, 3, 6>(),
    }
}

/// Code generic in the system, run on a prepared scenario by [`prepare`].
pub trait SetupVisitor {
    /// What it produces.
    type Output;
    /// Run on the setup of system `Y`.
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
        setup: Setup<Y, NQ, NX, NC, NU>,
    ) -> Self::Output
    where
        Y: System<NQ, NX, NC, NU>;
}

/// Design everything `scenario` defines ([`Setup::new`]) for its system
/// and run `visitor` on it.
pub fn prepare<V: SetupVisitor>(
    scenario: &SystemScenario,
    visitor: V,
) -> Result<V::Output, SetupError> {
    struct Prepare<'a, V>(&'a SystemScenario, V);
    impl<V: SetupVisitor> SystemVisitor for Prepare<'_, V> {
        type Output = Result<V::Output, SetupError>;
        fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
            self,
        ) -> Self::Output
        where
            Y: System<NQ, NX, NC, NU>,
        {
            let s = Y::scenario(self.0).expect("dispatched on the scenario's own system");
            Ok(self.1.visit(Setup::<Y, NQ, NX, NC, NU>::new(s)?))
        }
    }
    dispatch(scenario.system(), Prepare(scenario, visitor))
}

#[cfg(test)]
mod tests;
