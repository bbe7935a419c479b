//! Which tracking controller runs: reference spreading, or the classic
//! time-switched tracking controller it is compared with.

/// The controller of a run (`--controller rs|classic`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// Reference spreading (3.15)-(3.19): the extended reference of the
    /// plant's own mode; the feedforward switches at the plant's events.
    #[default]
    Rs,
    /// Classic tracking of the non-extended reference `alpha(t)`, `mu(t)`:
    /// ante-event segment before the nominal `tau`, post-event segment
    /// after it, whatever the plant's mode; the same gains and the
    /// Euclidean error `x - alpha(t)` (the time-based switching behind the
    /// error and input peaks of Figure F.10). The thesis does not run it.
    Classic,
}

impl ControllerKind {
    /// `"rs"` / `"classic"`.
    pub fn as_str(self) -> &'static str {
        match self {
            ControllerKind::Rs => "rs",
            ControllerKind::Classic => "classic",
        }
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for ControllerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "rs" => Ok(ControllerKind::Rs),
            "classic" => Ok(ControllerKind::Classic),
            _ => Err(format!("{s:?}: the controller is rs or classic")),
        }
    }
}
