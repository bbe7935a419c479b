//! Tripod scenario files (`system = "tripod"`, TRIPOD.md): the same TOML
//! form and rules as the plank-block's (SCENARIO.md) with the tripod's
//! tables. Every key TRIPOD.md shows uncommented in `[body]`, `[plank]` and
//! `[reference]` is required; `body.inertia`, `body.feet` and
//! `plank.inertia` default to the box formulas and the feet of TRIPOD.md;
//! `[control]` and `[perturbation]` and every key in them are optional with
//! the values of the built-in scenario as defaults. Unknown keys and
//! non-physical values are refused in one line naming the key, and so are
//! feet that are duplicate, collinear or not on the body's bottom face and
//! landing or end poses with a foot off the plank.

mod case;
mod parse;
mod validate;

#[cfg(test)]
mod tests;

pub use case::TripodCase;

use super::{Gains, ScenarioError, UnspecifiedStrategy, fnv1a64};
use serde::Serialize;

/// The embedded TOML text of the built-in scenario `tripod` (exactly the
/// file shown in TRIPOD.md).
pub const TRIPOD_TOML: &str = include_str!("tripod.toml");

/// The value of the `system` key of a tripod scenario.
pub const TRIPOD_SYSTEM: &str = "tripod";

/// A fully resolved tripod scenario, every default filled in and validated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TripodScenario {
    /// `name`; default: the file stem of the origin.
    pub name: String,
    /// Always [`TRIPOD_SYSTEM`] (kept so that the canonical JSON parses
    /// back into a tripod scenario).
    pub system: &'static str,
    /// `g` \[m/s^2\] (`gravity`, default 9.81, >= 0).
    pub gravity: f64,
    /// `[body]`.
    pub body: Body,
    /// `[plank]`.
    pub plank: Plank,
    /// `[reference]`.
    pub reference: Reference,
    /// `[control]`.
    pub control: Control,
    /// `[perturbation]`.
    pub perturbation: Perturbation,
}

/// The body (`[body]`): a box with three feet on its bottom face.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Body {
    /// `L_B` \[m\] along its x axis (`body.length`, > 0).
    pub length: f64,
    /// `W_B` \[m\] along y (`body.width`, > 0).
    pub width: f64,
    /// `l_B` \[m\] along z (`body.height`, > 0).
    pub height: f64,
    /// `m_B` \[kg\] (`body.mass`, > 0).
    pub mass: f64,
    /// Principal inertia `(Jxx, Jyy, Jzz)` about the centre of mass in body
    /// axes \[kg m^2\] (`body.inertia`, default `m_B/12 (W^2 + l^2, L^2 + l^2, L^2 + W^2)`).
    pub inertia: [f64; 3],
    /// The feet, body frame from the centre of mass \[m\] (`body.feet`,
    /// default `(-L/2, -W/2, -l/2)`, `(-L/2, W/2, -l/2)`, `(L/2, 0, -l/2)`).
    pub feet: [[f64; 3]; 3],
}

/// The plank (`[plank]`), hinged along the world y axis at its left end.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Plank {
    /// `L_P` \[m\] (`plank.length`, > 0).
    pub length: f64,
    /// `W_P` \[m\] (`plank.width`, > 0).
    pub width: f64,
    /// `l_P` \[m\] (`plank.height`, > 0).
    pub height: f64,
    /// `m_P` \[kg\] (`plank.mass`, > 0).
    pub mass: f64,
    /// `b_P` \[N m s/rad\] (`plank.damping`, >= 0).
    pub damping: f64,
    /// `k_P` \[N m/rad\] (`plank.stiffness`, >= 0).
    pub stiffness: f64,
    /// Principal inertia about its centre \[kg m^2\] (`plank.inertia`,
    /// default the box formula); only `Jyy`, about the hinge's direction, enters the model.
    pub inertia: [f64; 3],
}

/// Boundary values of the reference (`[reference]`, TRIPOD.md "Reference").
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Reference {
    /// `t0` \[s\].
    pub t0: f64,
    /// The nominal simultaneous impact of all three feet, `tau` \[s\], `t0 < tau`.
    pub tau: f64,
    /// `tf` \[s\], `tau < tf`.
    pub tf: f64,
    /// At `t0`, local velocities and accelerations zero.
    pub start: Start,
    /// At `tau-`: `z_l = (l_P + l_B)/2` and `beta = gamma = 0` implied (flat landing).
    pub impact: Impact,
    /// At `tf`, rates zero; `phi(tf) = phi(tau+) - phi_drop`.
    pub end: End,
}

/// `reference.start`: the body's local pose and the plank angle at `t0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Start {
    /// `x_l` \[m\].
    pub x: f64,
    /// `y_l` \[m\].
    pub y: f64,
    /// `z_l` \[m\], every foot above the plank.
    pub z: f64,
    /// Yaw \[rad\].
    pub alpha: f64,
    /// Pitch \[rad\], `|beta| < pi/2`.
    pub beta: f64,
    /// Roll \[rad\], `|gamma| < pi/2`.
    pub gamma: f64,
    /// Plank angle \[rad\], `|phi| < pi/2`; the plank starts at rest.
    pub phi: f64,
}

/// `reference.impact`: the landing pose and local rates at `tau-`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Impact {
    /// `x_l` \[m\].
    pub x: f64,
    /// `y_l` \[m\].
    pub y: f64,
    /// Yaw \[rad\].
    pub alpha: f64,
    /// \[m/s\].
    pub xdot: f64,
    /// \[m/s\].
    pub ydot: f64,
    /// \[m/s\]: every foot must approach the plank.
    pub zdot: f64,
    /// \[rad/s\].
    pub alphadot: f64,
    /// \[rad/s\].
    pub betadot: f64,
    /// \[rad/s\].
    pub gammadot: f64,
}

/// `reference.end`: the pose at `tf`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct End {
    /// `x_l` \[m\].
    pub x: f64,
    /// `y_l` \[m\].
    pub y: f64,
    /// Yaw \[rad\].
    pub alpha: f64,
    /// `phi(tau+) - phi(tf)` \[rad\].
    pub phi_drop: f64,
}

/// `[control]` (TRIPOD.md "Control").
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Control {
    /// Control rate of the pipeline \[Hz\] (default 1000).
    pub rate_hz: f64,
    /// PD gains on `(x_l, y_l, z_l, alpha, beta, gamma)` in free motion
    /// (default 0, 0).
    pub free: Gains,
    /// PD gains on `(x_l, y_l, alpha, phi)` in contact (default 100, 100).
    pub contact: Gains,
    /// Input in the unspecified modes, (3.18) or (3.19) (default `"feedforward"`).
    pub unspecified: UnspecifiedStrategy,
}

/// `[perturbation]`: `x(t0) = alpha(t0) + eps * direction`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Perturbation {
    /// 14 numbers in the state order `(q, qdot)`, `q = (x_l, y_l, z_l,
    /// alpha, beta, gamma, phi)` (default tcase1).
    pub direction: [f64; 14],
    /// `eps >= 0` (default 0.01).
    pub eps: f64,
}

impl TripodScenario {
    /// Parses and validates a tripod scenario (`origin` names it in errors).
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        let s = parse::parse(text, origin, super::raw::default_name(origin))?;
        validate::validate(&s, origin)?;
        Ok(s)
    }

    /// The built-in scenario `tripod` of TRIPOD.md.
    pub fn builtin() -> Self {
        Self::from_toml_str(TRIPOD_TOML, "tripod").expect("the built-in tripod scenario is valid")
    }

    /// The same scenario with the perturbation direction of `case` (`eps` kept).
    pub fn with_case(mut self, case: TripodCase) -> Self {
        self.perturbation.direction = case.direction();
        self
    }

    /// serde_json text of the fully resolved scenario, TOML key names, so it
    /// parses back into the same scenario.
    pub fn canonical_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|_| format!("{self:?}"))
    }

    /// FNV-1a 64-bit hash of [`Self::canonical_json`].
    pub fn hash64(&self) -> u64 {
        fnv1a64(self.canonical_json().as_bytes())
    }
}
