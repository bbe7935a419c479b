//! TOML text -> [`Scenario`]: syntax, key names, types and defaults.
//!
//! The document is parsed into a [`toml::Table`] and walked by hand so that
//! every error names the full dotted key (`reference.start.z`). Each table
//! is checked for unknown keys before any of its keys is read, so a
//! misspelt key is reported as unknown rather than as a missing one.
//! Physical validity is checked afterwards, in `validate.rs`.

use toml::{Table, Value};

use super::{
    Block, Case, ContactMapping, Control, End, Gains, Impact, ModelVariant, Perturbation, Plank,
    ReferenceSpec, Scenario, ScenarioError, Start, UnspecifiedStrategy,
};

/// The TOML document of a scenario (syntax errors with line and column).
pub(super) fn document(text: &str, origin: &str) -> Result<Table, ScenarioError> {
    text.parse()
        .map_err(|e: toml::de::Error| syntax_error(text, origin, &e))
}

/// What every system's scenario starts with: the top-level reader (keys
/// `name`, `system`, `gravity` and the system's `tables`; others refused),
/// `system` (which must be `system`), `name` (default `default_name`) and
/// `gravity` (default 9.81).
pub(super) fn head<'a>(
    table: &'a Table,
    origin: &'a str,
    system: &str,
    tables: &[&str],
    default_name: &str,
) -> Result<(Reader<'a>, String, f64), ScenarioError> {
    let mut allowed = vec!["name", "system", "gravity"];
    allowed.extend_from_slice(tables);
    let top = Reader::new(origin, String::new(), table, &allowed)?;
    top.choice("system", &[(system, ())])?;
    let name = top.string("name")?.unwrap_or(default_name).to_owned();
    let gravity = top.number("gravity")?.unwrap_or(9.81);
    Ok((top, name, gravity))
}

/// The default `name` of a scenario from `origin`: its file stem.
pub(super) fn default_name(origin: &str) -> &str {
    std::path::Path::new(origin)
        .file_stem()
        .and_then(|s| s.to_str())
        .filter(|s| !s.is_empty())
        .unwrap_or("scenario")
}

/// Parses `text`; `default_name` is used when the file has no `name`.
pub(super) fn parse(
    text: &str,
    origin: &str,
    default_name: &str,
) -> Result<Scenario, ScenarioError> {
    let table = document(text, origin)?;
    // `system` names the registered system; this parser reads the plank-block's.
    let (top, name, gravity) = head(
        &table,
        origin,
        "plank-block",
        &[
            "model",
            "block",
            "plank",
            "reference",
            "control",
            "perturbation",
        ],
        default_name,
    )?;
    let model = top
        .choice(
            "model",
            &[
                ("plank-block", ModelVariant::PlankBlock),
                ("ground", ModelVariant::Ground),
            ],
        )?
        .unwrap_or(ModelVariant::PlankBlock);

    let b = top.required_table("block", &["length", "height", "mass", "inertia"])?;
    let (length, height, mass) = (
        b.required_number("length")?,
        b.required_number("height")?,
        b.required_number("mass")?,
    );
    let block = Block {
        length,
        height,
        mass,
        inertia: b
            .number("inertia")?
            .unwrap_or(mass / 12.0 * (height * height + length * length)),
    };

    let p = top.required_table(
        "plank",
        &[
            "length",
            "height",
            "mass",
            "damping",
            "stiffness",
            "inertia",
        ],
    )?;
    let (length, height, mass) = (
        p.required_number("length")?,
        p.required_number("height")?,
        p.required_number("mass")?,
    );
    let plank = Plank {
        length,
        height,
        mass,
        damping: p.required_number("damping")?,
        stiffness: p.required_number("stiffness")?,
        inertia: p
            .number("inertia")?
            .unwrap_or(mass / 12.0 * (height * height + length * length)),
    };

    let r = top.required_table("reference", &["t0", "tau", "tf", "start", "impact", "end"])?;
    let (t0, tau, tf) = (
        r.required_number("t0")?,
        r.required_number("tau")?,
        r.required_number("tf")?,
    );
    let s = r.required_table("start", &["x", "y", "theta", "phi"])?;
    let start = Start {
        x: s.required_number("x")?,
        y: s.required_number("y")?,
        theta: s.required_number("theta")?,
        phi: s.required_number("phi")?,
    };
    let i = r.required_table("impact", &["x", "xdot", "ydot", "thetadot"])?;
    let impact = Impact {
        x: i.required_number("x")?,
        xdot: i.required_number("xdot")?,
        ydot: i.required_number("ydot")?,
        thetadot: i.required_number("thetadot")?,
    };
    let e = r.required_table("end", &["x", "phi_drop"])?;
    let end = End {
        x: e.required_number("x")?,
        phi_drop: e.required_number("phi_drop")?,
    };
    let reference = ReferenceSpec {
        t0,
        tau,
        tf,
        start,
        impact,
        end,
    };

    let control_table = top.table(
        "control",
        &[
            "rate_hz",
            "free",
            "contact",
            "unspecified",
            "contact_mapping",
            "gains",
        ],
    )?;
    // `control.gains`: a designed gains table, relative to the scenario's directory.
    let gains_file = match &control_table {
        Some(c) => c.string("gains")?.map(|g| {
            std::path::Path::new(origin)
                .parent()
                .unwrap_or(std::path::Path::new(""))
                .join(g)
        }),
        None => None,
    };
    let control = match control_table {
        None => DEFAULT_CONTROL,
        Some(c) => Control {
            rate_hz: c.number("rate_hz")?.unwrap_or(DEFAULT_CONTROL.rate_hz),
            free: c.gains("free", DEFAULT_CONTROL.free)?,
            contact: c.gains("contact", DEFAULT_CONTROL.contact)?,
            unspecified: c.unspecified("unspecified", DEFAULT_CONTROL.unspecified)?,
            contact_mapping: c
                .choice(
                    "contact_mapping",
                    &[
                        ("corrected", ContactMapping::Corrected),
                        ("printed", ContactMapping::Printed),
                    ],
                )?
                .unwrap_or(DEFAULT_CONTROL.contact_mapping),
        },
    };

    let perturbation = match top.table("perturbation", &["direction", "eps"])? {
        None => default_perturbation(),
        Some(p) => Perturbation {
            direction: p
                .direction("direction")?
                .unwrap_or(default_perturbation().direction),
            eps: p.number("eps")?.unwrap_or(default_perturbation().eps),
        },
    };

    Ok(Scenario {
        name,
        gravity,
        model,
        block,
        plank,
        reference,
        control,
        perturbation,
        gains_file,
    })
}

/// `[control]` defaults of `SCENARIO.md`.
const DEFAULT_CONTROL: Control = Control {
    rate_hz: 1000.0,
    free: Gains { kp: 0.0, kd: 0.0 },
    contact: Gains { kp: 40.0, kd: 40.0 },
    unspecified: UnspecifiedStrategy::Feedforward,
    contact_mapping: ContactMapping::Corrected,
};

/// `[perturbation]` defaults of `SCENARIO.md`: (5.27) and eps = 0.01.
fn default_perturbation() -> Perturbation {
    Perturbation {
        direction: Case::Case1.direction(),
        eps: 0.01,
    }
}

/// A one-line syntax error naming the line and column (1-based, in
/// characters) of the offending text.
pub(super) fn syntax_error(text: &str, origin: &str, e: &toml::de::Error) -> ScenarioError {
    let detail = e.message().split_whitespace().collect::<Vec<_>>().join(" ");
    let message = match e.span() {
        Some(span) => {
            let (line, column) = line_column(text, span.start);
            format!("TOML syntax error at line {line}, column {column}: {detail}")
        }
        None => format!("TOML syntax error: {detail}"),
    };
    ScenarioError::new(origin, None, message)
}

/// 1-based line and column (in characters) of byte offset `pos` in `text`.
fn line_column(text: &str, pos: usize) -> (usize, usize) {
    let mut line = 1;
    let mut column = 1;
    for (i, c) in text.char_indices() {
        if i >= pos {
            break;
        }
        if c == '\n' {
            line += 1;
            column = 1;
        } else {
            column += 1;
        }
    }
    (line, column)
}

/// One key segment as written in a dotted path: bare if it can be, quoted
/// otherwise.
fn segment(key: &str) -> String {
    let bare = !key.is_empty()
        && key
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if bare {
        key.to_owned()
    } else {
        format!("{key:?}")
    }
}

fn type_name(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a float",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a datetime",
        Value::Array(_) => "an array",
        Value::Table(_) => "a table",
    }
}

/// A number from a TOML value: floats as they are (`-0.0` normalised to
/// `0.0`), integers converted; `None` for any other type.
fn as_number(v: &Value) -> Option<f64> {
    match v {
        Value::Float(x) => Some(*x + 0.0),
        // Very large integers round to the nearest f64, as intended.
        Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// A table being read, with its dotted path and its allowed keys.
pub(super) struct Reader<'a> {
    origin: &'a str,
    path: String,
    table: &'a Table,
}

impl<'a> Reader<'a> {
    /// Refuses the first unknown key of `table` (document order if the
    /// table preserves it, else sorted).
    pub(super) fn new(
        origin: &'a str,
        path: String,
        table: &'a Table,
        allowed: &[&str],
    ) -> Result<Self, ScenarioError> {
        let reader = Reader {
            origin,
            path,
            table,
        };
        if let Some(unknown) = table.keys().find(|k| !allowed.contains(&k.as_str())) {
            let key = reader.key(unknown);
            let place = if reader.path.is_empty() {
                "at the top level".to_owned()
            } else {
                format!("in `{}`", reader.path)
            };
            return Err(reader.error(
                &key,
                format!(
                    "unknown key `{key}` (allowed {place}: {})",
                    allowed.join(", ")
                ),
            ));
        }
        Ok(reader)
    }

    fn key(&self, k: &str) -> String {
        if self.path.is_empty() {
            segment(k)
        } else {
            format!("{}.{}", self.path, segment(k))
        }
    }

    pub(super) fn error(&self, key: &str, message: String) -> ScenarioError {
        ScenarioError::new(self.origin, Some(key), message)
    }

    fn wrong_type(&self, k: &str, expected: &str, got: &Value) -> ScenarioError {
        self.error(
            &self.key(k),
            format!("must be {expected} (got {})", type_name(got)),
        )
    }

    pub(super) fn number(&self, k: &str) -> Result<Option<f64>, ScenarioError> {
        match self.table.get(k) {
            None => Ok(None),
            Some(v) => as_number(v)
                .map(Some)
                .ok_or_else(|| self.wrong_type(k, "a number", v)),
        }
    }

    pub(super) fn required_number(&self, k: &str) -> Result<f64, ScenarioError> {
        self.number(k)?.ok_or_else(|| {
            let key = self.key(k);
            self.error(&key, format!("missing required key `{key}`"))
        })
    }

    pub(super) fn string(&self, k: &str) -> Result<Option<&'a str>, ScenarioError> {
        match self.table.get(k) {
            None => Ok(None),
            Some(Value::String(s)) => Ok(Some(s.as_str())),
            Some(v) => Err(self.wrong_type(k, "a string", v)),
        }
    }

    /// A string key restricted to `choices` (TOML spelling, value).
    pub(super) fn choice<T: Copy>(
        &self,
        k: &str,
        choices: &[(&str, T)],
    ) -> Result<Option<T>, ScenarioError> {
        let Some(s) = self.string(k)? else {
            return Ok(None);
        };
        match choices.iter().find(|(name, _)| *name == s) {
            Some(&(_, value)) => Ok(Some(value)),
            None => {
                let list: Vec<String> = choices.iter().map(|(n, _)| format!("{n:?}")).collect();
                Err(self.error(
                    &self.key(k),
                    format!("must be one of {} (got {s:?})", list.join(", ")),
                ))
            }
        }
    }

    pub(super) fn table(
        &self,
        k: &str,
        allowed: &[&str],
    ) -> Result<Option<Reader<'a>>, ScenarioError> {
        match self.table.get(k) {
            None => Ok(None),
            Some(Value::Table(t)) => Reader::new(self.origin, self.key(k), t, allowed).map(Some),
            Some(v) => Err(self.wrong_type(k, "a table", v)),
        }
    }

    pub(super) fn required_table(
        &self,
        k: &str,
        allowed: &[&str],
    ) -> Result<Reader<'a>, ScenarioError> {
        self.table(k, allowed)?.ok_or_else(|| {
            let key = self.key(k);
            self.error(&key, format!("missing required table `[{key}]`"))
        })
    }

    /// `"feedforward"` (3.18) or `"hold-feedback"` (3.19), else `default`.
    pub(super) fn unspecified(
        &self,
        k: &str,
        default: UnspecifiedStrategy,
    ) -> Result<UnspecifiedStrategy, ScenarioError> {
        Ok(self
            .choice(
                k,
                &[
                    ("feedforward", UnspecifiedStrategy::Feedforward),
                    ("hold-feedback", UnspecifiedStrategy::HoldFeedback),
                ],
            )?
            .unwrap_or(default))
    }

    /// `{ kp = ..., kd = ... }`, each key defaulting to `default`.
    pub(super) fn gains(&self, k: &str, default: Gains) -> Result<Gains, ScenarioError> {
        match self.table(k, &["kp", "kd"])? {
            None => Ok(default),
            Some(g) => Ok(Gains {
                kp: g.number("kp")?.unwrap_or(default.kp),
                kd: g.number("kd")?.unwrap_or(default.kd),
            }),
        }
    }

    /// An array of exactly 8 numbers.
    fn direction(&self, k: &str) -> Result<Option<[f64; 8]>, ScenarioError> {
        self.numbers(
            k,
            ", in the order (x_l, y_l, theta_l, phi, xdot_l, ydot_l, thetadot_l, phidot) of (5.19)",
        )
    }

    /// An array of exactly `N` numbers; `order` (", in the order ...")
    /// explains them in the length error.
    pub(super) fn numbers<const N: usize>(
        &self,
        k: &str,
        order: &str,
    ) -> Result<Option<[f64; N]>, ScenarioError> {
        match self.table.get(k) {
            None => Ok(None),
            Some(v) => self.numbers_of(&self.key(k), v, order).map(Some),
        }
    }

    /// `v` (at dotted key `key`) as an array of exactly `N` numbers.
    pub(super) fn numbers_of<const N: usize>(
        &self,
        key: &str,
        v: &Value,
        order: &str,
    ) -> Result<[f64; N], ScenarioError> {
        let Value::Array(items) = v else {
            return Err(self.error(
                key,
                format!("must be an array of {N} numbers (got {})", type_name(v)),
            ));
        };
        if items.len() != N {
            return Err(self.error(
                key,
                format!("must have {N} entries{order} (got {})", items.len()),
            ));
        }
        let mut out = [0.0; N];
        for (i, (slot, v)) in out.iter_mut().zip(items).enumerate() {
            *slot = as_number(v).ok_or_else(|| {
                self.error(
                    &format!("{key}[{i}]"),
                    format!("must be a number (got {})", type_name(v)),
                )
            })?;
        }
        Ok(out)
    }

    /// An array of exactly `N` arrays of `M` numbers each.
    pub(super) fn number_rows<const N: usize, const M: usize>(
        &self,
        k: &str,
        order: &str,
    ) -> Result<Option<[[f64; M]; N]>, ScenarioError> {
        let key = self.key(k);
        let items = match self.table.get(k) {
            None => return Ok(None),
            Some(Value::Array(items)) if items.len() == N => items,
            Some(Value::Array(items)) => {
                return Err(self.error(
                    &key,
                    format!("must have {N} entries{order} (got {})", items.len()),
                ));
            }
            Some(v) => {
                return Err(self.error(
                    &key,
                    format!(
                        "must be an array of {N} arrays of {M} numbers (got {})",
                        type_name(v)
                    ),
                ));
            }
        };
        let mut out = [[0.0; M]; N];
        for (i, (row, v)) in out.iter_mut().zip(items).enumerate() {
            *row = self.numbers_of(&format!("{key}[{i}]"), v, "")?;
        }
        Ok(Some(out))
    }
}
