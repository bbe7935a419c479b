//! The built-in perturbation cases of Section 5.2 (`--case`).

use std::fmt;
use std::str::FromStr;

use serde::Serialize;

/// A built-in perturbation direction, selected with `--case` and applied
/// with [`super::Scenario::with_case`] (overriding `perturbation.direction`).
/// Directions are in the state order of (5.19):
/// (x_l, y_l, theta_l, phi, xdot_l, ydot_l, thetadot_l, phidot).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Case {
    /// (5.27): (0, 0, 0.3, 0, 0, 0, 0, 0), a pure block rotation; also the
    /// default `perturbation.direction`.
    Case1,
    /// (5.28): -(0.0216, 0.1384, 0.1538, 0.1551, 0.0166, 0.0473, 0.1074, 0.0929).
    Case2,
    /// (5.32): (0.1, 0.2, 0.3, 0, 0.05, 0.1, 0.2, 0).
    Case3,
}

impl Case {
    /// All cases, in order.
    pub const ALL: [Case; 3] = [Case::Case1, Case::Case2, Case::Case3];

    /// The perturbation direction of this case (table in `SCENARIO.md`).
    pub fn direction(self) -> [f64; 8] {
        match self {
            Case::Case1 => [0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0],
            Case::Case2 => [
                -0.0216, -0.1384, -0.1538, -0.1551, -0.0166, -0.0473, -0.1074, -0.0929,
            ],
            Case::Case3 => [0.1, 0.2, 0.3, 0.0, 0.05, 0.1, 0.2, 0.0],
        }
    }

    /// The name used on the command line (`"case1"`, `"case2"`, `"case3"`).
    pub fn as_str(self) -> &'static str {
        match self {
            Case::Case1 => "case1",
            Case::Case2 => "case2",
            Case::Case3 => "case3",
        }
    }

    /// The thesis equation the direction comes from.
    pub fn source(self) -> &'static str {
        match self {
            Case::Case1 => "(5.27)",
            Case::Case2 => "(5.28)",
            Case::Case3 => "(5.32)",
        }
    }
}

impl fmt::Display for Case {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An unknown case name given to [`Case::from_str`] (or
/// `TripodCase::from_str`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown case {given:?} (expected {expected})")]
pub struct ParseCaseError {
    /// The text that was given.
    pub given: String,
    /// The accepted names, e.g. `"case1, case2 or case3"`.
    pub expected: &'static str,
}

impl FromStr for Case {
    type Err = ParseCaseError;

    fn from_str(s: &str) -> Result<Case, ParseCaseError> {
        Case::ALL
            .into_iter()
            .find(|c| c.as_str() == s)
            .ok_or_else(|| ParseCaseError {
                given: s.to_owned(),
                expected: "case1, case2 or case3",
            })
    }
}
