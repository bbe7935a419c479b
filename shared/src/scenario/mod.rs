//! Scenario files: every physical and control quantity of a run, read from TOML.
//!
//! The contract is `SCENARIO.md` (shared with the other components); this
//! module implements it exactly:
//!
//! * A scenario is a TOML document with the required tables `[block]`
//!   (Table 5.1), `[plank]` (Table 5.2) and `[reference]` (Table 5.3), and
//!   the optional top-level keys `name`, `gravity` and `model` and optional
//!   tables `[control]` and `[perturbation]`. Every key shown uncommented in
//!   the `[block]`, `[plank]` and `[reference]` tables of the contract is
//!   required; every other key is optional and takes the default shown
//!   there. Inline tables (`start = { x = 0.8, ... }`) and their
//!   `[reference.start]` spelling are equivalent. Integers are accepted
//!   wherever a number is expected.
//! * Unknown keys (at any depth, inline tables included), missing required
//!   keys, values of the wrong type, non-finite numbers (`nan`, `inf`) and
//!   non-physical values are refused with a [`ScenarioError`] naming the
//!   full dotted key, e.g. `scenario my.toml: key block.mass: must be > 0
//!   (got -1)`. TOML syntax errors name the line and column. No input makes
//!   the parser panic.
//! * The built-in scenario `thesis` is parsed from an embedded copy of the
//!   TOML shown in the contract (`thesis.toml`, next to this file). The
//!   built-in `ground` is the same scenario with `model = "ground"`.
//! * [`Scenario::canonical_json`] is the serde_json text of the fully
//!   resolved scenario (all defaults filled in, `-0.0` normalised to `0.0`)
//!   and [`Scenario::hash64`] its FNV-1a 64-bit hash; both are deterministic
//!   and are used to name and validate cached bundles.
//!
//! # Extensions beyond the thesis (clearly labelled)
//!
//! * `model = "ground"` ([`ModelVariant::Ground`]): the block lands on a
//!   fixed flat floor instead of the hinged plank (no plank degree of
//!   freedom). The file format is unchanged: the `[plank]` table and all its
//!   required keys must still be present and valid, but only
//!   `plank.height` (the floor's surface is at `y = plank.height / 2`, so
//!   the contact height `(l_P + l_B)/2` is the same) and `plank.length`
//!   (the extent of the floor) matter; `plank.mass`, `plank.damping`,
//!   `plank.stiffness`, `plank.inertia`, `reference.start.phi` and
//!   `reference.end.phi_drop` are validated but ignored.
//! * `[control] contact_mapping = "corrected" | "printed"`
//!   ([`ContactMapping`]): which inverse of (F.21) the contact-phase
//!   feedback uses (ERRATA: entry (1,1) of the printed (5.30)/(F.22) has a
//!   sign error). Default `"corrected"`.

mod case;
mod overrides;
mod raw;
mod system;
mod tripod;
mod validate;

#[cfg(test)]
mod tests;

use std::fmt;

use serde::Serialize;

pub use case::{Case, ParseCaseError};
pub use system::{ControlMut, GENERIC_COMMANDS, PLANK_BLOCK_ONLY_COMMANDS, SystemScenario};
pub use tripod::{
    Body as TripodBody, Control as TripodControl, End as TripodEnd, Impact as TripodImpact,
    Perturbation as TripodPerturbation, Plank as TripodPlank, Reference as TripodReference,
    Start as TripodStart, TRIPOD_SYSTEM, TRIPOD_TOML, TripodCase, TripodScenario,
};

/// The embedded TOML text of the built-in scenario `thesis` (exactly the
/// file shown in `SCENARIO.md`).
pub const THESIS_TOML: &str = include_str!("thesis.toml");

const BUILTIN_NAMES: &[&str] = &["thesis", "ground"];

/// A fully resolved scenario: Tables 5.1-5.3, the control gains and the
/// initial-state perturbation, with every default filled in and validated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scenario {
    /// Scenario name (`name`); default: the file stem of the origin
    /// (`"thesis"` for the built-in).
    pub name: String,
    /// Gravitational acceleration g \[m/s^2\] (`gravity`, default 9.81, >= 0).
    pub gravity: f64,
    /// Which mechanical model (`model`, default `"plank-block"`).
    pub model: ModelVariant,
    /// The block, Table 5.1.
    pub block: Block,
    /// The plank, Table 5.2.
    pub plank: Plank,
    /// The reference trajectory boundary values, Table 5.3.
    pub reference: ReferenceSpec,
    /// Controller settings, (5.29), (F.25), (3.18)/(3.19).
    pub control: Control,
    /// Initial-state perturbation, (5.27).
    pub perturbation: Perturbation,
    /// A designed gains table (`control.gains = "FILE"`, relative to the
    /// scenario file's directory; `refspread design-gains`) used instead of
    /// the hand gains by `simulate`. Not part of the canonical JSON or the
    /// hash: the table carries its own design hash.
    #[serde(skip)]
    pub gains_file: Option<std::path::PathBuf>,
}

/// The mechanical model (`model = "plank-block" | "ground"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModelVariant {
    /// The thesis's plank-block system (Chapter 5, Appendix C): a block
    /// landing on a plank hinged at its left end with a torsional spring
    /// and damper. Default.
    PlankBlock,
    /// Extension, not in the thesis: the block lands on a fixed flat floor
    /// (no plank degree of freedom). Only `plank.height` and `plank.length`
    /// matter; the other `[plank]` keys are still required and validated.
    Ground,
}

/// The block, Table 5.1 (`[block]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Block {
    /// L_B \[m\], the block's length (`block.length`, required, > 0).
    pub length: f64,
    /// l_B \[m\], the block's height (`block.height`, required, > 0).
    pub height: f64,
    /// m_B \[kg\] (`block.mass`, required, > 0).
    pub mass: f64,
    /// J_B \[kg m^2\] about the centre of mass (`block.inertia`, optional,
    /// default m_B/12 (l_B^2 + L_B^2) = 0.0666... for Table 5.1).
    pub inertia: f64,
}

/// The plank, Table 5.2 (`[plank]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Plank {
    /// L_P \[m\] (`plank.length`, required, > block.length).
    pub length: f64,
    /// l_P \[m\] (`plank.height`, required, > 0).
    pub height: f64,
    /// m_P \[kg\] (`plank.mass`, required, > 0).
    pub mass: f64,
    /// b_P \[N m s/rad\], linear hinge damping (`plank.damping`, required, >= 0).
    pub damping: f64,
    /// k_P \[N m/rad\], hinge stiffness (`plank.stiffness`, required, >= 0).
    pub stiffness: f64,
    /// J_P \[kg m^2\] about the centre of mass (`plank.inertia`, optional,
    /// default m_P/12 (l_P^2 + L_P^2) = 1.12625 for Table 5.2).
    pub inertia: f64,
}

/// Boundary values of the reference trajectory, Table 5.3 (`[reference]`),
/// in local coordinates (5.19). All keys required.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReferenceSpec {
    /// Start time t0 \[s\] (`reference.t0`).
    pub t0: f64,
    /// Nominal simultaneous impact time tau \[s\] (`reference.tau`), t0 < tau.
    pub tau: f64,
    /// Final time tf \[s\] (`reference.tf`), tau < tf.
    pub tf: f64,
    /// State at t0 (velocities zero).
    pub start: Start,
    /// State at tau- (y = (l_P + l_B)/2 and theta = 0 implied).
    pub impact: Impact,
    /// State at tf (velocities zero).
    pub end: End,
}

/// Reference state at t0, Table 5.3 (`reference.start`); velocities are zero.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Start {
    /// x_l(t0) \[m\].
    pub x: f64,
    /// y_l(t0) \[m\], above the contact height (l_P + l_B)/2.
    pub y: f64,
    /// theta_l(t0) \[rad\], |theta| < pi/2.
    pub theta: f64,
    /// phi(t0) \[rad\], in (-pi/2, pi/2) (ignored for `model = "ground"`).
    pub phi: f64,
}

/// Reference state at tau-, Table 5.3 (`reference.impact`);
/// y_l = (l_P + l_B)/2 and theta_l = 0 are implied.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Impact {
    /// x_l(tau) \[m\], on the plank: in \[L_B/2, L_P - L_B/2\].
    pub x: f64,
    /// xdot_l(tau-) \[m/s\].
    pub xdot: f64,
    /// ydot_l(tau-) \[m/s\], < 0 (the block approaches the plank).
    pub ydot: f64,
    /// thetadot_l(tau-) \[rad/s\].
    pub thetadot: f64,
}

/// Reference state at tf, Table 5.3 (`reference.end`); velocities are zero.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct End {
    /// x_l(tf) \[m\], on the plank: in \[L_B/2, L_P - L_B/2\].
    pub x: f64,
    /// phi(tf) = phi(tau+) - phi_drop \[rad\] (ignored for `model = "ground"`).
    pub phi_drop: f64,
}

/// Controller settings (`[control]`, optional, every key optional).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Control {
    /// Fixed control rate of the pipeline \[Hz\] (`control.rate_hz`,
    /// default 1000, in \[1, 1e6\]).
    pub rate_hz: f64,
    /// Free-motion gains 00K_l (5.29), the same gain on x_l, y_l, theta_l
    /// (`control.free`, default kp = kd = 0).
    pub free: Gains,
    /// Contact-phase gains 11K_l (F.25), the same gain on x_l and phi
    /// (`control.contact`, default kp = kd = 40).
    pub contact: Gains,
    /// Input during unspecified (intermediate) modes (`control.unspecified`,
    /// default `"feedforward"`).
    pub unspecified: UnspecifiedStrategy,
    /// Extension: which inverse of (F.21) the contact feedback uses
    /// (`control.contact_mapping`, default `"corrected"`).
    pub contact_mapping: ContactMapping,
}

/// A PD gain pair (`{ kp = ..., kd = ... }`, each >= 0, each optional).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Gains {
    /// Proportional gain K_p.
    pub kp: f64,
    /// Derivative gain K_d.
    pub kd: f64,
}

/// Input applied in the unspecified modes between the first and the last
/// impact of a nominally simultaneous impact (Section 3.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum UnspecifiedStrategy {
    /// (3.18): the ante-event extended feedforward mubar(t, i-1, 1) only
    /// (`"feedforward"`, default).
    Feedforward,
    /// (3.19): the same feedforward plus the feedback frozen at the first
    /// event time (`"hold-feedback"`).
    HoldFeedback,
}

/// Extension: which inverse of the contact-phase coordinate map (F.21) the
/// contact feedback uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ContactMapping {
    /// The true inverse of (F.21), entry (1,1) = (x cos(phi) - a sin(phi))/x
    /// with a = (l_B + l_P)/2 (ERRATA) (`"corrected"`, default).
    Corrected,
    /// The matrix as printed in (5.30)/(F.22), entry (1,1) =
    /// ((l_B + l_P) sin(phi) - 2x cos(phi))/(2x) (`"printed"`).
    Printed,
}

/// Initial-state perturbation x(t0) = alpha(t0) + eps * direction
/// (`[perturbation]`, optional, every key optional).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Perturbation {
    /// Direction in the state order of (5.19): (x_l, y_l, theta_l, phi,
    /// xdot_l, ydot_l, thetadot_l, phidot) (`perturbation.direction`,
    /// default (5.27) = (0, 0, 0.3, 0, 0, 0, 0, 0); see [`Case`]).
    pub direction: [f64; 8],
    /// Scale eps >= 0 (`perturbation.eps`, default 0.01).
    pub eps: f64,
}

impl ModelVariant {
    /// The TOML spelling (`"plank-block"`, `"ground"`).
    pub fn as_str(self) -> &'static str {
        match self {
            ModelVariant::PlankBlock => "plank-block",
            ModelVariant::Ground => "ground",
        }
    }
}

impl UnspecifiedStrategy {
    /// The TOML spelling (`"feedforward"`, `"hold-feedback"`).
    pub fn as_str(self) -> &'static str {
        match self {
            UnspecifiedStrategy::Feedforward => "feedforward",
            UnspecifiedStrategy::HoldFeedback => "hold-feedback",
        }
    }
}

impl ContactMapping {
    /// The TOML spelling (`"corrected"`, `"printed"`).
    pub fn as_str(self) -> &'static str {
        match self {
            ContactMapping::Corrected => "corrected",
            ContactMapping::Printed => "printed",
        }
    }
}

impl fmt::Display for ModelVariant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl fmt::Display for UnspecifiedStrategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl fmt::Display for ContactMapping {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A refused scenario. Displays as one line:
/// `scenario <origin>: key <key>: <message>` (or `scenario <origin>: <message>`
/// when no single key is at fault, e.g. a syntax error or a missing file).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("scenario {origin}: {}{message}", key_prefix(.key))]
pub struct ScenarioError {
    /// Where the text came from: the path as given, or the built-in name.
    pub origin: String,
    /// The full dotted key at fault (`block.mass`, `reference.start.y`,
    /// `perturbation.direction[2]`), if any.
    pub key: Option<String>,
    /// What is wrong.
    pub message: String,
}

fn key_prefix(key: &Option<String>) -> String {
    match key {
        Some(k) => format!("key {k}: "),
        None => String::new(),
    }
}

/// Makes `s` safe for a one-line message (control characters escaped).
fn one_line(s: &str) -> String {
    if s.chars().any(char::is_control) {
        s.chars()
            .map(|c| {
                if c.is_control() {
                    c.escape_default().to_string()
                } else {
                    c.to_string()
                }
            })
            .collect()
    } else {
        s.to_owned()
    }
}

impl ScenarioError {
    /// A new error; control characters in the parts are escaped so that the
    /// display stays on one line.
    pub fn new(origin: &str, key: Option<&str>, message: impl Into<String>) -> Self {
        ScenarioError {
            origin: one_line(origin),
            key: key.map(one_line),
            message: one_line(&message.into()),
        }
    }
}

/// FNV-1a, 64 bit.
pub(crate) fn fnv1a64(bytes: &[u8]) -> u64 {
    const OFFSET_BASIS: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    let mut hash = OFFSET_BASIS;
    for &b in bytes {
        hash ^= u64::from(b);
        hash = hash.wrapping_mul(PRIME);
    }
    hash
}

impl Scenario {
    /// Parses and validates a scenario from TOML text. `origin` names the
    /// source in error messages (a path, or a built-in name); the default
    /// `name` is its file stem.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        let scenario = raw::parse(text, origin, raw::default_name(origin))?;
        validate::validate(&scenario, origin)?;
        Ok(scenario)
    }

    /// The built-in scenario `name` (see [`Scenario::builtin_names`]):
    /// `thesis` (Tables 5.1-5.3, exactly the file of `SCENARIO.md`) or
    /// `ground` (the same with `model = "ground"` and name `ground`).
    pub fn builtin(name: &str) -> Option<Scenario> {
        let thesis = || Scenario::from_toml_str(THESIS_TOML, "thesis").ok();
        match name {
            "thesis" => thesis(),
            "ground" => thesis().map(|s| Scenario {
                name: "ground".to_owned(),
                model: ModelVariant::Ground,
                ..s
            }),
            _ => None,
        }
    }

    /// The names accepted by [`Scenario::builtin`].
    pub fn builtin_names() -> &'static [&'static str] {
        BUILTIN_NAMES
    }

    /// A built-in scenario by name, or else a scenario file by path (a
    /// built-in name takes precedence over a file of the same name; write
    /// `./thesis` for the file). A missing file gives an error naming the
    /// path and listing the built-in names; a scenario of another system
    /// (`system = "tripod"`) is refused naming the key `system`.
    pub fn load(name_or_path: &str) -> Result<Scenario, ScenarioError> {
        SystemScenario::load(name_or_path)?.into_plank_block(name_or_path)
    }

    /// The same scenario with the perturbation direction of `case`
    /// (overriding `perturbation.direction`; `eps` is kept).
    pub fn with_case(mut self, case: Case) -> Scenario {
        self.perturbation.direction = case.direction();
        self
    }

    /// serde_json text of the fully resolved scenario (defaults filled in).
    /// Deterministic: fields in declaration order, floats in shortest
    /// round-trip form.
    pub fn canonical_json(&self) -> String {
        // Serialising plain structs of numbers, strings and unit enums
        // cannot fail; fall back to the Debug text rather than panic.
        serde_json::to_string(self).unwrap_or_else(|_| format!("{self:?}"))
    }

    /// FNV-1a 64-bit hash of [`Scenario::canonical_json`].
    pub fn hash64(&self) -> u64 {
        fnv1a64(self.canonical_json().as_bytes())
    }
}
