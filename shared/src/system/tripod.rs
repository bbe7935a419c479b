//! The tripod's registry entry (TRIPOD.md).

use super::{ControlSettings, SetupError, System, SystemId};
use crate::model::Tripod;
use crate::reference::ExtendedReference;
use crate::reference::tripod::{TripodGains, TripodImpact, TripodModel, design};
use crate::scenario::{SystemScenario, TripodCase, TripodScenario};

/// The tripod on a plank (`system = "tripod"`).
#[derive(Debug, Clone, Copy)]
pub struct TripodSystem;

impl System<7, 14, 3, 6> for TripodSystem {
    const ID: SystemId = SystemId::Tripod;
    type Mechanics = Tripod;
    type Scenario = TripodScenario;
    type Gains = TripodGains;
    type Impact = TripodImpact;
    /// TRIPOD.md: force and torque on the body, world axes.
    const INPUT_NAMES: [&'static str; 6] = ["F_x", "F_y", "F_z", "tau_x", "tau_y", "tau_z"];

    fn scenario(s: &SystemScenario) -> Option<&TripodScenario> {
        match s {
            SystemScenario::Tripod(s) => Some(s),
            _ => None,
        }
    }

    fn model(s: &TripodScenario) -> Result<TripodModel, SetupError> {
        Ok(TripodModel::new(Tripod::from_scenario(s)))
    }

    fn design(
        model: &TripodModel,
        s: &TripodScenario,
    ) -> Result<(ExtendedReference<14, 6>, TripodImpact), SetupError> {
        Ok(design(model, s)?)
    }

    fn gains(model: &TripodModel, s: &TripodScenario) -> TripodGains {
        TripodGains::new(&s.control, model.system)
    }

    fn control(s: &TripodScenario) -> ControlSettings {
        ControlSettings {
            rate_hz: s.control.rate_hz,
            unspecified: s.control.unspecified,
        }
    }

    fn perturbation(s: &TripodScenario) -> ([f64; 14], f64) {
        (s.perturbation.direction, s.perturbation.eps)
    }

    /// `tcase1` (rolled) and `tcase3` (mixed).
    fn seeded_directions() -> [[f64; 14]; 2] {
        [
            TripodCase::TCase1.direction(),
            TripodCase::TCase3.direction(),
        ]
    }

    fn name(s: &TripodScenario) -> &str {
        &s.name
    }

    fn canonical_json(s: &TripodScenario) -> String {
        s.canonical_json()
    }

    fn hash64(s: &TripodScenario) -> u64 {
        s.hash64()
    }
}
