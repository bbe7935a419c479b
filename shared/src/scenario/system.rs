//! A scenario of any registered system, chosen by its top-level `system`
//! key (absent: `"plank-block"`, so every plank-block file stays valid).

use super::{Gains, Scenario, ScenarioError, TripodScenario};
use crate::system::SystemId;

/// The `[control]` keys every system's scenario has, to be overridden by a
/// command (`--rate`, open-loop sampled control, gain sweeps).
pub struct ControlMut<'a> {
    /// `control.rate_hz`.
    pub rate_hz: &'a mut f64,
    /// `control.free`.
    pub free: &'a mut Gains,
    /// `control.contact`.
    pub contact: &'a mut Gains,
}

/// The built-in scenarios of every system.
const ALL_BUILTIN_NAMES: &[&str] = &["thesis", "ground", "tripod"];

/// A parsed and validated scenario, of whichever system it names.
#[derive(Debug, Clone, PartialEq)]
pub enum SystemScenario {
    /// `system = "plank-block"` (or absent): SCENARIO.md; `model` selects
    /// the plank or the floor variant.
    PlankBlock(Box<Scenario>),
    /// `system = "tripod"`: TRIPOD.md.
    Tripod(Box<TripodScenario>),
}

impl SystemScenario {
    /// Parses `text`, dispatching on its `system` key.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        match Self::system_of(text, origin)? {
            SystemId::PlankBlock => {
                Scenario::from_toml_str(text, origin).map(|s| Self::PlankBlock(Box::new(s)))
            }
            SystemId::Tripod => {
                TripodScenario::from_toml_str(text, origin).map(|s| Self::Tripod(Box::new(s)))
            }
        }
    }

    /// The registered system a scenario text names (syntax errors are
    /// reported here, with their line and column).
    fn system_of(text: &str, origin: &str) -> Result<SystemId, ScenarioError> {
        let table = super::raw::document(text, origin)?;
        let names: Vec<String> = SystemId::ALL
            .iter()
            .map(|id| format!("{:?}", id.name()))
            .collect();
        match table.get("system") {
            None => Ok(SystemId::PlankBlock),
            Some(toml::Value::String(s)) => SystemId::from_name(s).ok_or_else(|| {
                ScenarioError::new(
                    origin,
                    Some("system"),
                    format!(
                        "must be one of {} (got {s:?}): the registered systems",
                        names.join(", ")
                    ),
                )
            }),
            Some(_) => Err(ScenarioError::new(
                origin,
                Some("system"),
                format!("must be a string, one of {}", names.join(", ")),
            )),
        }
    }

    /// The built-in scenario `name`: `thesis`, `ground` or `tripod`.
    pub fn builtin(name: &str) -> Option<Self> {
        match name {
            "tripod" => Some(Self::Tripod(Box::new(TripodScenario::builtin()))),
            _ => Scenario::builtin(name).map(|s| Self::PlankBlock(Box::new(s))),
        }
    }

    /// The names accepted by [`SystemScenario::builtin`].
    pub fn builtin_names() -> &'static [&'static str] {
        ALL_BUILTIN_NAMES
    }

    /// A built-in scenario by name, or else a scenario file by path (a
    /// built-in name takes precedence; write `./tripod` for the file).
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        if let Some(s) = Self::builtin(name_or_path) {
            return Ok(s);
        }
        let builtins = ALL_BUILTIN_NAMES.join(", ");
        match std::fs::read_to_string(name_or_path) {
            Ok(text) => Self::from_toml_str(&text, name_or_path),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(ScenarioError::new(
                name_or_path,
                None,
                format!(
                    "no such file `{name_or_path}`, and no built-in scenario of that name \
                     (built-in: {builtins})"
                ),
            )),
            Err(e) => Err(ScenarioError::new(
                name_or_path,
                None,
                format!("cannot read `{name_or_path}`: {e} (built-in scenarios: {builtins})"),
            )),
        }
    }

    /// The registered system.
    pub fn system(&self) -> SystemId {
        match self {
            Self::PlankBlock(_) => SystemId::PlankBlock,
            Self::Tripod(_) => SystemId::Tripod,
        }
    }

    /// `[control] gains`: a designed gains table (plank-block scenarios;
    /// the tripod's scenario has no such key).
    pub fn gains_file(&self) -> Option<&std::path::PathBuf> {
        match self {
            Self::PlankBlock(s) => s.gains_file.as_ref(),
            Self::Tripod(_) => None,
        }
    }

    /// The scenario's `name`.
    pub fn name(&self) -> &str {
        match self {
            Self::PlankBlock(s) => &s.name,
            Self::Tripod(s) => &s.name,
        }
    }

    /// The `[control]` keys every system has.
    pub fn control_mut(&mut self) -> ControlMut<'_> {
        match self {
            Self::PlankBlock(s) => ControlMut {
                rate_hz: &mut s.control.rate_hz,
                free: &mut s.control.free,
                contact: &mut s.control.contact,
            },
            Self::Tripod(s) => ControlMut {
                rate_hz: &mut s.control.rate_hz,
                free: &mut s.control.free,
                contact: &mut s.control.contact,
            },
        }
    }

    /// `(t0, tf)` of `[reference]`.
    pub fn horizon(&self) -> (f64, f64) {
        match self {
            Self::PlankBlock(s) => (s.reference.t0, s.reference.tf),
            Self::Tripod(s) => (s.reference.t0, s.reference.tf),
        }
    }

    /// `perturbation.eps`.
    pub fn eps(&self) -> f64 {
        match self {
            Self::PlankBlock(s) => s.perturbation.eps,
            Self::Tripod(s) => s.perturbation.eps,
        }
    }

    /// The plank-block scenario, or a one-line refusal naming `system` for
    /// a command that handles only the plank-block. The one place that says
    /// what the other systems have and lack: keep [`GENERIC_COMMANDS`] and
    /// [`PLANK_BLOCK_ONLY_COMMANDS`] true when a command becomes generic.
    pub fn into_plank_block(self, origin: &str) -> Result<Scenario, ScenarioError> {
        match self {
            Self::PlankBlock(s) => Ok(*s),
            other => Err(ScenarioError::new(
                origin,
                Some("system"),
                format!(
                    "this command takes a plank-block scenario (system = \"plank-block\"), not system = {:?}: \
                     for it exist {}; not yet {} (issue 14)",
                    other.system().name(),
                    list(GENERIC_COMMANDS),
                    list(PLANK_BLOCK_ONLY_COMMANDS)
                ),
            )),
        }
    }
}

/// The commands that take a scenario of any registered system.
pub const GENERIC_COMMANDS: &[&str] = &[
    "reference",
    "jump-gains",
    "simulate",
    "sweep",
    "reproduce",
    "prepare",
    "run",
    "latency",
    "soak",
    "timing",
    "replay",
];

/// The commands that take only a plank-block scenario.
pub const PLANK_BLOCK_ONLY_COMMANDS: &[&str] = &["compare-timestep"];

/// `` `a`, `b` and `c` ``.
fn list(names: &[&str]) -> String {
    let quoted: Vec<String> = names.iter().map(|n| format!("`{n}`")).collect();
    match quoted.split_last() {
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} and {last}", rest.join(", ")),
        None => String::new(),
    }
}
