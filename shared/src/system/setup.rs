//! Everything a scenario defines, computed once, for any registered system.

use super::{PlankBlockSystem, System, TripodSystem};
use crate::bundle::{BuildOptions, Bundle, build};
use crate::control::{GainSchedule, RsLaw};
use crate::homogenization::{EventGains, HomogenizationError, LocalModel};
use crate::hybrid::HybridModel;
use crate::reference::ExtendedReference;
use crate::reference::plank_block::ReferenceError;
use crate::reference::tripod::TripodReferenceError;
use crate::scenario::UnspecifiedStrategy;
use nalgebra::SVector;

/// Why a scenario cannot be prepared.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetupError {
    /// The plank-block's reference design failed.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// The tripod's reference design failed.
    #[error(transparent)]
    TripodReference(#[from] TripodReferenceError),
    /// The jump gains do not exist.
    #[error(transparent)]
    Homogenization(#[from] HomogenizationError),
    /// The scenario asks for a model this setup does not handle.
    #[error("scenario {0}: this command needs the plank-block model (model = \"plank-block\")")]
    WrongModel(String),
}

/// The control settings every system's scenario has.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlSettings {
    /// The pipeline's control rate [Hz].
    pub rate_hz: f64,
    /// The input in the unspecified modes, (3.18) or (3.19).
    pub unspecified: UnspecifiedStrategy,
}

/// A system's scenario with its model, reference, gains and jump gains.
pub struct Setup<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
where
    Y: System<NQ, NX, NC, NU>,
{
    /// The scenario.
    pub scenario: Y::Scenario,
    /// The hybrid system.
    pub model: HybridModel<Y::Mechanics, NQ, NX, NC, NU>,
    /// The extended reference.
    pub reference: ExtendedReference<NX, NU>,
    /// What happens at the nominal event.
    pub impact: Y::Impact,
    /// RS feedback gains.
    pub gains: Y::Gains,
    /// Jump gains of the nominal event.
    pub jump_gains: EventGains<NX>,
    /// Designed gains (`crate::design`, `--gains FILE`) used instead of
    /// [`Self::gains`] when present.
    pub designed: Option<crate::design::GainTable<NX, NU>>,
}

/// The plank-block of a scenario with its reference, gains and jump gains.
pub type PlankBlockSetup = Setup<PlankBlockSystem, 4, 8, 2, 3>;
/// The tripod of a scenario with its reference, gains and jump gains.
pub type TripodSetup = Setup<TripodSystem, 7, 14, 3, 6>;

impl<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize> Setup<Y, NQ, NX, NC, NU>
where
    Y: System<NQ, NX, NC, NU>,
{
    /// Design everything for `scenario`.
    pub fn new(scenario: &Y::Scenario) -> Result<Self, SetupError> {
        let model = Y::model(scenario)?;
        let (reference, impact) = Y::design(&model, scenario)?;
        let jump_gains = EventGains::compute(&model, &reference, 1)?;
        let gains = Y::gains(&model, scenario);
        Ok(Self {
            scenario: scenario.clone(),
            model,
            reference,
            impact,
            gains,
            jump_gains,
            designed: None,
        })
    }

    /// The hybrid model of `scenario` alone, without designing its
    /// reference: what a plant process needs next to the Bundle.
    pub fn model_of(
        scenario: &Y::Scenario,
    ) -> Result<HybridModel<Y::Mechanics, NQ, NX, NC, NU>, SetupError> {
        Y::model(scenario)
    }

    /// The RS feedback gains in use: the designed table if there is one,
    /// else the scenario's hand gains.
    pub fn feedback(&self) -> &dyn GainSchedule<NX, NU> {
        match &self.designed {
            Some(t) => t,
            None => &self.gains,
        }
    }

    /// The control rate and unspecified-mode strategy of the scenario.
    pub fn control(&self) -> ControlSettings {
        Y::control(&self.scenario)
    }

    /// The scenario's perturbation direction and `eps`.
    pub fn perturbation(&self) -> ([f64; NX], f64) {
        Y::perturbation(&self.scenario)
    }

    /// The Bundle of this scenario at its control rate.
    pub fn bundle(&self) -> Bundle {
        let options = BuildOptions {
            rate_hz: self.control().rate_hz,
            scenario_hash: Y::hash64(&self.scenario),
            scenario_json: Y::canonical_json(&self.scenario),
            model: Y::ID.name().into(),
        };
        build(
            &self.model,
            &self.reference,
            self.feedback(),
            std::slice::from_ref(&self.jump_gains),
            &options,
        )
    }

    /// `x(t0) = alpha(t0) + eps * direction` (the perturbed initial state).
    pub fn initial_state(&self, eps: f64, direction: &[f64; NX]) -> SVector<f64, NX> {
        perturbed_state(
            &self.reference.nominal_state(self.reference.t0),
            eps,
            direction,
        )
    }

    /// The positive homogenization (4.31) of the reference, open loop
    /// (`v = 0`) or closed loop with the RS gains (`v = -K z`).
    pub fn local_model(&self, closed: bool) -> LocalModel<'_, Y::Mechanics, NQ, NX, NC, NU> {
        LocalModel {
            model: &self.model,
            reference: &self.reference,
            gains: std::slice::from_ref(&self.jump_gains),
            feedback: if closed { Some(self.feedback()) } else { None },
        }
    }

    /// The RS law (3.15)-(3.19), applied continuously: the extended
    /// feedforward alone (open loop) or with the feedback gains.
    pub fn law(&self, closed: bool) -> RsLaw<'_, NX, NU> {
        if closed {
            RsLaw::new(&self.reference, self.feedback(), self.control().unspecified)
        } else {
            RsLaw::open_loop(&self.reference)
        }
    }
}

/// `alpha(t0) + eps * direction`: the perturbed initial state of (5.27),
/// (5.28), (5.32) from the reference's initial state.
pub fn perturbed_state<const NX: usize>(
    alpha0: &SVector<f64, NX>,
    eps: f64,
    direction: &[f64; NX],
) -> SVector<f64, NX> {
    alpha0 + SVector::<f64, NX>::from(*direction) * eps
}
