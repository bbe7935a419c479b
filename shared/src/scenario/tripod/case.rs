//! The built-in perturbation cases of the tripod (TRIPOD.md), `--case tcase1..3`.

use std::fmt;
use std::str::FromStr;

use serde::Serialize;

/// A built-in tripod perturbation direction, state order `(q, qdot)` with
/// `q = (x_l, y_l, z_l, alpha, beta, gamma, phi)`. Which feet touch first
/// is whatever the simulation finds; the comments give the intent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum TripodCase {
    /// `gamma = 0.2`: rolled, the feet at `y < 0` first. The default direction.
    TCase1,
    /// `beta = 0.2`: pitched, foot 3 first and feet 1 and 2 nearly together behind it.
    TCase2,
    /// `(0.1, 0.05, 0.2, 0.1, 0.15, -0.1, 0, 0.05, 0.02, 0.1, 0.1, 0.1, 0.05, 0)`: mixed.
    TCase3,
}

impl TripodCase {
    /// All cases, in order.
    pub const ALL: [TripodCase; 3] = [TripodCase::TCase1, TripodCase::TCase2, TripodCase::TCase3];

    /// The direction of TRIPOD.md's table.
    pub fn direction(self) -> [f64; 14] {
        let mut d = [0.0; 14];
        match self {
            TripodCase::TCase1 => d[5] = 0.2,
            TripodCase::TCase2 => d[4] = 0.2,
            TripodCase::TCase3 => {
                d = [
                    0.1, 0.05, 0.2, 0.1, 0.15, -0.1, 0.0, 0.05, 0.02, 0.1, 0.1, 0.1, 0.05, 0.0,
                ]
            }
        }
        d
    }

    /// `"tcase1"`, `"tcase2"`, `"tcase3"`.
    pub fn as_str(self) -> &'static str {
        match self {
            TripodCase::TCase1 => "tcase1",
            TripodCase::TCase2 => "tcase2",
            TripodCase::TCase3 => "tcase3",
        }
    }
}

impl fmt::Display for TripodCase {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for TripodCase {
    type Err = super::super::ParseCaseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|c| c.as_str() == s)
            .ok_or_else(|| super::super::ParseCaseError {
                given: s.to_owned(),
                expected: "tcase1, tcase2 or tcase3",
            })
    }
}
