//! The plank-block's registry entry: Chapter 5's model, the reference of
//! Appendix D and the gains of Appendix F.3.

use super::{ControlSettings, SetupError, System, SystemId};
use crate::model::PlankBlock;
use crate::reference::ExtendedReference;
use crate::reference::plank_block::{ImpactSummary, PlankBlockGains, PlankBlockModel, design};
use crate::scenario::{Case, ModelVariant, Scenario, SystemScenario};

/// The plank-block (`system = "plank-block"`, `model = "plank-block"`).
#[derive(Debug, Clone, Copy)]
pub struct PlankBlockSystem;

impl System<4, 8, 2, 3> for PlankBlockSystem {
    const ID: SystemId = SystemId::PlankBlock;
    type Mechanics = PlankBlock;
    type Scenario = Scenario;
    type Gains = PlankBlockGains;
    type Impact = ImpactSummary;
    /// (5.19): the two actuator forces and the torque on the block.
    const INPUT_NAMES: [&'static str; 3] = ["F_1", "F_2", "tau_rot"];

    fn scenario(s: &SystemScenario) -> Option<&Scenario> {
        match s {
            SystemScenario::PlankBlock(s) => Some(s),
            _ => None,
        }
    }

    /// Refuses the floor variant (`model = "ground"`), which has no gains.
    fn model(s: &Scenario) -> Result<PlankBlockModel, SetupError> {
        if s.model != ModelVariant::PlankBlock {
            return Err(SetupError::WrongModel(s.name.clone()));
        }
        Ok(PlankBlockModel::new(PlankBlock::from_scenario(s)))
    }

    fn design(
        model: &PlankBlockModel,
        s: &Scenario,
    ) -> Result<(ExtendedReference<8, 3>, ImpactSummary), SetupError> {
        Ok(design(model, &s.reference)?)
    }

    fn gains(model: &PlankBlockModel, s: &Scenario) -> PlankBlockGains {
        PlankBlockGains::new(&s.control, model.system.contact_height())
    }

    fn control(s: &Scenario) -> ControlSettings {
        ControlSettings {
            rate_hz: s.control.rate_hz,
            unspecified: s.control.unspecified,
        }
    }

    fn perturbation(s: &Scenario) -> ([f64; 8], f64) {
        (s.perturbation.direction, s.perturbation.eps)
    }

    /// (5.27) and (5.32).
    fn seeded_directions() -> [[f64; 8]; 2] {
        [Case::Case1.direction(), Case::Case3.direction()]
    }

    fn name(s: &Scenario) -> &str {
        &s.name
    }

    fn canonical_json(s: &Scenario) -> String {
        s.canonical_json()
    }

    fn hash64(s: &Scenario) -> u64 {
        s.hash64()
    }
}
