//! Physical validity of a resolved [`TripodScenario`]; every refusal names
//! its key. The poses are checked with the model's own geometry
//! ([`Tripod::foot_position`], [`Tripod::off_plank`]), so the scenario and
//! the simulation's domain check can never disagree.

use std::f64::consts::FRAC_PI_2;

use super::super::ScenarioError;
use super::super::validate::Checker;
use super::TripodScenario;
use crate::model::{MechanicalSystem, Tripod};
use nalgebra::SVector;

/// Relative tolerance of the feet's geometry checks.
const GEOMETRY_TOL: f64 = 1e-9;

pub(super) fn validate(s: &TripodScenario, origin: &str) -> Result<(), ScenarioError> {
    let c = Checker { origin };
    c.head(&s.name, s.gravity)?;

    let b = &s.body;
    c.positive("body.length", b.length)?;
    c.positive("body.width", b.width)?;
    c.positive("body.height", b.height)?;
    c.positive("body.mass", b.mass)?;
    principal_inertia(&c, "body.inertia", &b.inertia)?;
    feet(&c, s)?;

    let p = &s.plank;
    c.positive("plank.length", p.length)?;
    c.positive("plank.width", p.width)?;
    c.positive("plank.height", p.height)?;
    c.positive("plank.mass", p.mass)?;
    c.at_least_zero("plank.damping", p.damping)?;
    c.at_least_zero("plank.stiffness", p.stiffness)?;
    principal_inertia(&c, "plank.inertia", &p.inertia)?;

    let r = &s.reference;
    c.timeline(r.t0, r.tau, r.tf)?;
    let tripod = Tripod::from_scenario(s);
    let st = &r.start;
    for (key, v) in [
        ("reference.start.x", st.x),
        ("reference.start.y", st.y),
        ("reference.start.z", st.z),
        ("reference.start.alpha", st.alpha),
    ] {
        c.finite(key, v)?;
    }
    c.open_interval("reference.start.beta", st.beta, FRAC_PI_2)?;
    c.open_interval("reference.start.gamma", st.gamma, FRAC_PI_2)?;
    c.open_interval("reference.start.phi", st.phi, FRAC_PI_2)?;
    let q0 = SVector::<f64, 7>::from([st.x, st.y, st.z, st.alpha, st.beta, st.gamma, st.phi]);
    let h0 = tripod.contact_distances(&q0);
    if let Some(i) = (0..3).find(|&i| h0[i] <= 0.0) {
        return Err(c.fail(
            "reference.start.z",
            format!(
                "must put every foot above the plank's top surface (foot {} is at h = {:.4} m)",
                i + 1,
                h0[i]
            ),
        ));
    }

    let im = &r.impact;
    for (key, v) in [
        ("reference.impact.x", im.x),
        ("reference.impact.y", im.y),
        ("reference.impact.alpha", im.alpha),
        ("reference.impact.xdot", im.xdot),
        ("reference.impact.ydot", im.ydot),
        ("reference.impact.zdot", im.zdot),
        ("reference.impact.alphadot", im.alphadot),
        ("reference.impact.betadot", im.betadot),
        ("reference.impact.gammadot", im.gammadot),
    ] {
        c.finite(key, v)?;
    }
    on_plank(
        &c,
        &tripod,
        "reference.impact",
        (im.x, im.y, im.alpha),
        "lands",
    )?;
    let landing =
        SVector::<f64, 7>::from([im.x, im.y, tripod.contact_height(), im.alpha, 0.0, 0.0, 0.0]);
    let rates = SVector::<f64, 7>::from([
        im.xdot,
        im.ydot,
        im.zdot,
        im.alphadot,
        im.betadot,
        im.gammadot,
        0.0,
    ]);
    let approach = tripod.contact_jacobian(&landing).transpose() * rates;
    if let Some(i) = (0..3).find(|&i| approach[i] >= 0.0) {
        return Err(c.fail(
            "reference.impact.zdot",
            format!(
                "must make every foot approach the plank at tau (foot {}'s normal velocity zdot - f_x betadot + f_y gammadot is {:+.4} m/s)",
                i + 1,
                approach[i]
            ),
        ));
    }

    let e = &r.end;
    c.finite("reference.end.x", e.x)?;
    c.finite("reference.end.y", e.y)?;
    c.finite("reference.end.alpha", e.alpha)?;
    c.finite("reference.end.phi_drop", e.phi_drop)?;
    on_plank(&c, &tripod, "reference.end", (e.x, e.y, e.alpha), "ends")?;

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

/// Positive principal moments that a rigid body can have (each at most the
/// sum of the other two).
fn principal_inertia(c: &Checker, key: &str, j: &[f64; 3]) -> Result<(), ScenarioError> {
    for (i, &v) in j.iter().enumerate() {
        c.positive(&format!("{key}[{i}]"), v)?;
    }
    for i in 0..3 {
        let others = j[(i + 1) % 3] + j[(i + 2) % 3];
        if j[i] > others * (1.0 + GEOMETRY_TOL) {
            return Err(c.fail(
                key,
                format!(
                    "is not the inertia of a rigid body: entry {i} ({}) exceeds the sum of the other two ({others})",
                    j[i]
                ),
            ));
        }
    }
    Ok(())
}

/// Every foot on the body's bottom face, no two the same, not all on one line.
fn feet(c: &Checker, s: &TripodScenario) -> Result<(), ScenarioError> {
    let b = &s.body;
    let (hl, hw, bottom) = (0.5 * b.length, 0.5 * b.width, -0.5 * b.height);
    let size = b.length.max(b.width).max(b.height);
    for (i, f) in b.feet.iter().enumerate() {
        let key = format!("body.feet[{i}]");
        for (k, &v) in f.iter().enumerate() {
            c.finite(&format!("{key}[{k}]"), v)?;
        }
        let on_face = (f[2] - bottom).abs() <= GEOMETRY_TOL * size
            && f[0].abs() <= hl * (1.0 + GEOMETRY_TOL)
            && f[1].abs() <= hw * (1.0 + GEOMETRY_TOL);
        if !on_face {
            return Err(c.fail(
                &key,
                format!(
                    "must lie on the body's bottom face z = -height/2 = {bottom}, |x| <= {hl}, |y| <= {hw} (got {f:?}); only the feet touch the plank and a flat landing closes all three at once"
                ),
            ));
        }
    }
    let d =
        |i: usize, j: usize| -> [f64; 3] { std::array::from_fn(|k| b.feet[j][k] - b.feet[i][k]) };
    for (i, j) in [(0, 1), (0, 2), (1, 2)] {
        let v = d(i, j);
        if v.iter().map(|x| x * x).sum::<f64>().sqrt() <= GEOMETRY_TOL * size {
            return Err(c.fail(
                &format!("body.feet[{j}]"),
                format!("is the same point as body.feet[{i}]: three distinct feet are needed"),
            ));
        }
    }
    let (u, v) = (d(0, 1), d(0, 2));
    let area = 0.5 * (u[0] * v[1] - u[1] * v[0]).abs();
    if area <= GEOMETRY_TOL * b.length * b.width {
        return Err(c.fail(
            "body.feet",
            "are collinear: their contact normals are dependent, so the body could rock about the line and the three-contact jump map (5.15)-(5.17) does not exist".to_owned(),
        ));
    }
    Ok(())
}

/// Every foot on the plank's top surface when the body rests flat at the
/// plank-frame pose `(x, y, alpha)`; refused naming the coordinate that
/// is off (x before y).
fn on_plank(
    c: &Checker,
    tripod: &Tripod,
    key: &str,
    (x, y, alpha): (f64, f64, f64),
    verb: &str,
) -> Result<(), ScenarioError> {
    let q = SVector::<f64, 7>::from([x, y, tripod.contact_height(), alpha, 0.0, 0.0, 0.0]);
    for i in 0..3 {
        let f = tripod.foot_position(&q, i);
        if let Some(why) = tripod.off_plank(i, f[0], f[1]) {
            let coordinate = if (0.0..=tripod.plank_size[0]).contains(&f[0]) {
                "y"
            } else {
                "x"
            };
            return Err(c.fail(
                &format!("{key}.{coordinate}"),
                format!("the body {verb} with {why} (pose x = {x}, y = {y}, alpha = {alpha})"),
            ));
        }
    }
    Ok(())
}
