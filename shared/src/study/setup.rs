//! Everything a plank-block scenario defines, computed once.

use crate::homogenization::{EventGains, HomogenizationError};
use crate::model::PlankBlock;
use crate::reference::ExtendedReference;
use crate::reference::plank_block::{
    ImpactSummary, PlankBlockGains, PlankBlockModel, ReferenceError, design,
};
use crate::scenario::{ModelVariant, Scenario};

/// Why a scenario cannot be prepared.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetupError {
    /// The reference design failed.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// The jump gains do not exist.
    #[error(transparent)]
    Homogenization(#[from] HomogenizationError),
    /// The scenario asks for a model this setup does not handle.
    #[error("scenario {0}: this command needs the plank-block model (model = \"plank-block\")")]
    WrongModel(String),
}

/// The plank-block of a scenario with its reference, gains and jump gains.
pub struct PlankBlockSetup {
    /// The scenario.
    pub scenario: Scenario,
    /// The hybrid system.
    pub model: PlankBlockModel,
    /// The extended reference.
    pub reference: ExtendedReference<8, 3>,
    /// What happens at the nominal event.
    pub impact: ImpactSummary,
    /// RS feedback gains.
    pub gains: PlankBlockGains,
    /// Jump gains of the nominal event.
    pub jump_gains: EventGains<8>,
}

impl PlankBlockSetup {
    /// Design everything for `scenario`.
    pub fn new(scenario: &Scenario) -> Result<Self, SetupError> {
        let model = Self::model_of(scenario)?;
        let system = model.system;
        let (reference, impact) = design(&model, &scenario.reference)?;
        let jump_gains = EventGains::compute(&model, &reference, 1)?;
        let gains = PlankBlockGains::new(&scenario.control, system.contact_height());
        Ok(Self {
            scenario: scenario.clone(),
            model,
            reference,
            impact,
            gains,
            jump_gains,
        })
    }

    /// The hybrid model of `scenario` alone, without designing its
    /// reference: what a plant process needs next to the Bundle.
    pub fn model_of(scenario: &Scenario) -> Result<PlankBlockModel, SetupError> {
        if scenario.model != ModelVariant::PlankBlock {
            return Err(SetupError::WrongModel(scenario.name.clone()));
        }
        Ok(PlankBlockModel::new(PlankBlock::from_scenario(scenario)))
    }

    /// The Bundle of this scenario at its control rate.
    pub fn bundle(&self) -> crate::bundle::Bundle {
        let options = crate::bundle::BuildOptions {
            rate_hz: self.scenario.control.rate_hz,
            scenario_hash: self.scenario.hash64(),
            scenario_json: self.scenario.canonical_json(),
            model: "plank-block".into(),
        };
        crate::bundle::build(
            &self.model,
            &self.reference,
            &self.gains,
            std::slice::from_ref(&self.jump_gains),
            &options,
        )
    }

    /// `x(t0) = alpha(t0) + eps * direction` (the perturbed initial state).
    pub fn initial_state(&self, eps: f64, direction: &[f64; 8]) -> nalgebra::SVector<f64, 8> {
        perturbed_state(
            &self.reference.nominal_state(self.reference.t0),
            eps,
            direction,
        )
    }
}

/// `alpha(t0) + eps * direction`: the perturbed initial state of (5.27),
/// (5.28), (5.32) from the reference's initial state.
pub fn perturbed_state(
    alpha0: &nalgebra::SVector<f64, 8>,
    eps: f64,
    direction: &[f64; 8],
) -> nalgebra::SVector<f64, 8> {
    alpha0 + nalgebra::SVector::<f64, 8>::from(*direction) * eps
}
