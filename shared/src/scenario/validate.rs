//! Physical validity of a resolved [`Scenario`]; every refusal names its key.

use std::f64::consts::FRAC_PI_2;

use super::{Gains, Scenario, ScenarioError};

/// Lowest accepted control rate \[Hz\].
const MIN_RATE_HZ: f64 = 1.0;
/// Highest accepted control rate \[Hz\].
const MAX_RATE_HZ: f64 = 1e6;

/// Checks every rule of the contract, in file order; the first violation
/// is returned.
pub(super) fn validate(s: &Scenario, origin: &str) -> Result<(), ScenarioError> {
    let c = Checker { origin };
    c.head(&s.name, s.gravity)?;

    let b = &s.block;
    c.positive("block.length", b.length)?;
    c.positive("block.height", b.height)?;
    c.positive("block.mass", b.mass)?;
    c.positive("block.inertia", b.inertia)?;

    let p = &s.plank;
    c.positive("plank.length", p.length)?;
    c.positive("plank.height", p.height)?;
    c.positive("plank.mass", p.mass)?;
    c.at_least_zero("plank.damping", p.damping)?;
    c.at_least_zero("plank.stiffness", p.stiffness)?;
    c.positive("plank.inertia", p.inertia)?;
    if p.length <= b.length {
        return Err(c.fail(
            "plank.length",
            format!(
                "must be > block.length = {} so that the block fits on the plank (got {})",
                b.length, p.length
            ),
        ));
    }

    let r = &s.reference;
    c.timeline(r.t0, r.tau, r.tf)?;

    // Contact height of the block's centre over the plank's axis, and the
    // stretch of plank the block's centre can be on.
    let y_contact = (p.height + b.height) / 2.0;
    let (x_min, x_max) = (b.length / 2.0, p.length - b.length / 2.0);

    let st = &r.start;
    c.finite("reference.start.x", st.x)?;
    c.finite("reference.start.y", st.y)?;
    if st.y <= y_contact {
        return Err(c.fail(
            "reference.start.y",
            format!(
                "must be > (plank.height + block.height)/2 = {y_contact}, so that the block \
                 starts above the plank (got {})",
                st.y
            ),
        ));
    }
    c.open_interval("reference.start.theta", st.theta, FRAC_PI_2)?;
    c.open_interval("reference.start.phi", st.phi, FRAC_PI_2)?;

    let im = &r.impact;
    c.on_plank("reference.impact.x", im.x, x_min, x_max)?;
    c.finite("reference.impact.xdot", im.xdot)?;
    c.finite("reference.impact.ydot", im.ydot)?;
    if im.ydot >= 0.0 {
        return Err(c.fail(
            "reference.impact.ydot",
            format!(
                "must be < 0, so that the block approaches the plank (got {})",
                im.ydot
            ),
        ));
    }
    c.finite("reference.impact.thetadot", im.thetadot)?;

    c.on_plank("reference.end.x", r.end.x, x_min, x_max)?;
    c.finite("reference.end.phi_drop", r.end.phi_drop)?;

    let ctl = &s.control;
    c.rate_hz("control.rate_hz", ctl.rate_hz)?;
    c.gains("control.free", ctl.free)?;
    c.gains("control.contact", ctl.contact)?;

    let pert = &s.perturbation;
    for (i, &d) in pert.direction.iter().enumerate() {
        c.finite(&format!("perturbation.direction[{i}]"), d)?;
    }
    c.at_least_zero("perturbation.eps", pert.eps)?;
    Ok(())
}

pub(super) struct Checker<'a> {
    pub(super) origin: &'a str,
}

impl Checker<'_> {
    /// `name` not empty, `gravity >= 0`: what every system's scenario has.
    pub(super) fn head(&self, name: &str, gravity: f64) -> Result<(), ScenarioError> {
        if name.trim().is_empty() {
            return Err(self.fail("name", "must not be empty".to_owned()));
        }
        self.at_least_zero("gravity", gravity)
    }

    pub(super) fn fail(&self, key: &str, message: String) -> ScenarioError {
        ScenarioError::new(self.origin, Some(key), message)
    }

    pub(super) fn finite(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(self.fail(key, format!("must be a finite number (got {v})")))
        }
    }

    /// `reference.t0 < reference.tau < reference.tf`, all finite: one
    /// nominal event inside the horizon (Section 3.1).
    pub(super) fn timeline(&self, t0: f64, tau: f64, tf: f64) -> Result<(), ScenarioError> {
        self.finite("reference.t0", t0)?;
        self.finite("reference.tau", tau)?;
        self.finite("reference.tf", tf)?;
        if tau <= t0 {
            return Err(self.fail(
                "reference.tau",
                format!("must be > reference.t0 = {t0} (got {tau})"),
            ));
        }
        if tf <= tau {
            return Err(self.fail(
                "reference.tf",
                format!("must be > reference.tau = {tau} (got {tf})"),
            ));
        }
        Ok(())
    }

    pub(super) fn positive(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        self.finite(key, v)?;
        if v > 0.0 {
            Ok(())
        } else {
            Err(self.fail(key, format!("must be > 0 (got {v})")))
        }
    }

    pub(super) fn at_least_zero(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        self.finite(key, v)?;
        if v >= 0.0 {
            Ok(())
        } else {
            Err(self.fail(key, format!("must be >= 0 (got {v})")))
        }
    }

    /// `v` in the open interval (-bound, bound).
    pub(super) fn open_interval(&self, key: &str, v: f64, bound: f64) -> Result<(), ScenarioError> {
        self.finite(key, v)?;
        if v.abs() < bound {
            Ok(())
        } else {
            Err(self.fail(
                key,
                format!("must be in (-pi/2, pi/2) = (-{bound}, {bound}) (got {v})"),
            ))
        }
    }

    /// `v` in [L_B/2, L_P - L_B/2]: the block's centre over the plank.
    fn on_plank(&self, key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ScenarioError> {
        self.finite(key, v)?;
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(self.fail(
                key,
                format!(
                    "must be in [block.length/2, plank.length - block.length/2] = [{lo}, {hi}], \
                     so that the block is on the plank (got {v})"
                ),
            ))
        }
    }

    /// A control rate in [`MIN_RATE_HZ`, `MAX_RATE_HZ`].
    pub(super) fn rate_hz(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        self.finite(key, v)?;
        if (MIN_RATE_HZ..=MAX_RATE_HZ).contains(&v) {
            Ok(())
        } else {
            Err(self.fail(
                key,
                format!("must be in [{MIN_RATE_HZ}, {MAX_RATE_HZ}] (got {v})"),
            ))
        }
    }

    pub(super) fn gains(&self, key: &str, g: Gains) -> Result<(), ScenarioError> {
        self.at_least_zero(&format!("{key}.kp"), g.kp)?;
        self.at_least_zero(&format!("{key}.kd"), g.kd)
    }
}
