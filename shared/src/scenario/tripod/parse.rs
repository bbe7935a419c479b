//! TOML text -> [`TripodScenario`]: key names, types and defaults, with the
//! plank-block parser's `raw::head` and `Reader` (every error names the full dotted key).

use super::super::raw::{document, head};
use super::super::{Gains, ScenarioError, UnspecifiedStrategy};
use super::{
    Body, Control, End, Impact, Perturbation, Plank, Reference, Start, TRIPOD_SYSTEM, TripodCase,
    TripodScenario,
};

/// `[control]` defaults: the built-in scenario's.
const DEFAULT_CONTROL: Control = Control {
    rate_hz: 1000.0,
    free: Gains { kp: 0.0, kd: 0.0 },
    contact: Gains {
        kp: 100.0,
        kd: 100.0,
    },
    unspecified: UnspecifiedStrategy::Feedforward,
};

/// `m/12 (b^2 + c^2, a^2 + c^2, a^2 + b^2)`: a box's principal inertia.
fn box_inertia(mass: f64, a: f64, b: f64, c: f64) -> [f64; 3] {
    [
        mass / 12.0 * (b * b + c * c),
        mass / 12.0 * (a * a + c * c),
        mass / 12.0 * (a * a + b * b),
    ]
}

/// TRIPOD.md's feet: two at the back corners, one at the middle of the front edge.
fn default_feet(length: f64, width: f64, height: f64) -> [[f64; 3]; 3] {
    let (l, w, h) = (0.5 * length, 0.5 * width, -0.5 * height);
    [[-l, -w, h], [-l, w, h], [l, 0.0, h]]
}

const INERTIA: &str = ", (Jxx, Jyy, Jzz) in body axes";

pub(super) fn parse(
    text: &str,
    origin: &str,
    default_name: &str,
) -> Result<TripodScenario, ScenarioError> {
    let table = document(text, origin)?;
    let (top, name, gravity) = head(
        &table,
        origin,
        TRIPOD_SYSTEM,
        &["body", "plank", "reference", "control", "perturbation"],
        default_name,
    )?;

    let b = top.required_table(
        "body",
        &["length", "width", "height", "mass", "inertia", "feet"],
    )?;
    let (length, width, height, mass) = (
        b.required_number("length")?,
        b.required_number("width")?,
        b.required_number("height")?,
        b.required_number("mass")?,
    );
    let body = Body {
        length,
        width,
        height,
        mass,
        inertia: b
            .numbers("inertia", INERTIA)?
            .unwrap_or_else(|| box_inertia(mass, length, width, height)),
        feet: b
            .number_rows("feet", ", one [x, y, z] per foot")?
            .unwrap_or_else(|| default_feet(length, width, height)),
    };

    let p = top.required_table(
        "plank",
        &[
            "length",
            "width",
            "height",
            "mass",
            "damping",
            "stiffness",
            "inertia",
        ],
    )?;
    let (length, width, height, mass) = (
        p.required_number("length")?,
        p.required_number("width")?,
        p.required_number("height")?,
        p.required_number("mass")?,
    );
    let plank = Plank {
        length,
        width,
        height,
        mass,
        damping: p.required_number("damping")?,
        stiffness: p.required_number("stiffness")?,
        inertia: p
            .numbers("inertia", INERTIA)?
            .unwrap_or_else(|| box_inertia(mass, length, width, height)),
    };

    let r = top.required_table("reference", &["t0", "tau", "tf", "start", "impact", "end"])?;
    let s = r.required_table("start", &["x", "y", "z", "alpha", "beta", "gamma", "phi"])?;
    let start = Start {
        x: s.required_number("x")?,
        y: s.required_number("y")?,
        z: s.required_number("z")?,
        alpha: s.required_number("alpha")?,
        beta: s.required_number("beta")?,
        gamma: s.required_number("gamma")?,
        phi: s.required_number("phi")?,
    };
    let i = r.required_table(
        "impact",
        &[
            "x", "y", "alpha", "xdot", "ydot", "zdot", "alphadot", "betadot", "gammadot",
        ],
    )?;
    let impact = Impact {
        x: i.required_number("x")?,
        y: i.required_number("y")?,
        alpha: i.required_number("alpha")?,
        xdot: i.required_number("xdot")?,
        ydot: i.required_number("ydot")?,
        zdot: i.required_number("zdot")?,
        alphadot: i.required_number("alphadot")?,
        betadot: i.required_number("betadot")?,
        gammadot: i.required_number("gammadot")?,
    };
    let e = r.required_table("end", &["x", "y", "alpha", "phi_drop"])?;
    let end = End {
        x: e.required_number("x")?,
        y: e.required_number("y")?,
        alpha: e.required_number("alpha")?,
        phi_drop: e.required_number("phi_drop")?,
    };
    let reference = Reference {
        t0: r.required_number("t0")?,
        tau: r.required_number("tau")?,
        tf: r.required_number("tf")?,
        start,
        impact,
        end,
    };

    let control = match top.table("control", &["rate_hz", "free", "contact", "unspecified"])? {
        None => DEFAULT_CONTROL,
        Some(c) => Control {
            rate_hz: c.number("rate_hz")?.unwrap_or(DEFAULT_CONTROL.rate_hz),
            free: c.gains("free", DEFAULT_CONTROL.free)?,
            contact: c.gains("contact", DEFAULT_CONTROL.contact)?,
            unspecified: c.unspecified("unspecified", DEFAULT_CONTROL.unspecified)?,
        },
    };

    let default_direction = TripodCase::TCase1.direction();
    let perturbation = match top.table("perturbation", &["direction", "eps"])? {
        None => Perturbation {
            direction: default_direction,
            eps: 0.01,
        },
        Some(p) => Perturbation {
            direction: p
                .numbers(
                    "direction",
                    ", in the state order (x_l, y_l, z_l, alpha, beta, gamma, phi) then their rates",
                )?
                .unwrap_or(default_direction),
            eps: p.number("eps")?.unwrap_or(0.01),
        },
    };

    Ok(TripodScenario {
        name,
        system: TRIPOD_SYSTEM,
        gravity,
        body,
        plank,
        reference,
        control,
        perturbation,
    })
}
