//! What the pipeline's `--case`, `--eps` and `--rate` change in a scenario
//! of any registered system, and what its reports print of it.

use super::{Case, ParseCaseError, SystemScenario, TripodCase};

impl SystemScenario {
    /// The scenario with the perturbation direction of the built-in case
    /// `case`, size `eps` and control rate `rate_hz`, each where given.
    /// Where not: the plank-block's pipeline runs `case3` at `eps = 1` (the
    /// thesis's Figures 5.17-5.26), the tripod keeps its `[perturbation]`.
    pub fn with_overrides(
        mut self,
        case: Option<&str>,
        eps: Option<f64>,
        rate_hz: Option<f64>,
    ) -> Result<Self, ParseCaseError> {
        match &mut self {
            Self::PlankBlock(s) => {
                s.perturbation.direction = case.unwrap_or("case3").parse::<Case>()?.direction();
                s.perturbation.eps = eps.unwrap_or(1.0);
                if let Some(r) = rate_hz {
                    s.control.rate_hz = r;
                }
            }
            Self::Tripod(s) => {
                if let Some(c) = case {
                    s.perturbation.direction = c.parse::<TripodCase>()?.direction();
                }
                if let Some(e) = eps {
                    s.perturbation.eps = e;
                }
                if let Some(r) = rate_hz {
                    s.control.rate_hz = r;
                }
            }
        }
        Ok(self)
    }

    /// The perturbation direction (state order of the system) and `eps`.
    pub fn perturbation(&self) -> (Vec<f64>, f64) {
        match self {
            Self::PlankBlock(s) => (s.perturbation.direction.to_vec(), s.perturbation.eps),
            Self::Tripod(s) => (s.perturbation.direction.to_vec(), s.perturbation.eps),
        }
    }

    /// The control rate [Hz].
    pub fn rate_hz(&self) -> f64 {
        match self {
            Self::PlankBlock(s) => s.control.rate_hz,
            Self::Tripod(s) => s.control.rate_hz,
        }
    }

    /// The scenario's canonical JSON (parses back into the same scenario).
    pub fn canonical_json(&self) -> String {
        match self {
            Self::PlankBlock(s) => s.canonical_json(),
            Self::Tripod(s) => s.canonical_json(),
        }
    }

    /// Its hash (names and validates Bundles).
    pub fn hash64(&self) -> u64 {
        match self {
            Self::PlankBlock(s) => s.hash64(),
            Self::Tripod(s) => s.hash64(),
        }
    }
}
