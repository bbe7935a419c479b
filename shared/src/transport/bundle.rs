//! The Bundle as the pipeline's processes load it: memory-mapped and
//! validated, with the scenario it was built from recovered from its
//! canonical JSON (and checked against the Bundle's scenario hash), so a
//! process needs nothing but `--bundle FILE`.

use super::{Result, TransportError};
use crate::bundle::LoadedBundle;
use crate::scenario::Scenario;
use std::path::Path;

/// The scenario a Bundle was built from. The canonical JSON uses the TOML
/// key names, so it is turned back into TOML and parsed (validated) again;
/// its hash must equal the Bundle's.
pub fn scenario_of<const NX: usize, const NU: usize>(b: &LoadedBundle<NX, NU>) -> Result<Scenario> {
    let bad = |why: String| {
        TransportError::Refused(format!(
            "bundle {}: cannot recover its scenario ({why}); rebuild it with `refspread prepare`",
            b.path()
        ))
    };
    let scenario = scenario_from_json(b.scenario_json(), b.path()).map_err(bad)?;
    if scenario.hash64() != b.scenario_hash() {
        return Err(bad(format!(
            "recovered scenario hash {:016x} differs from the Bundle's {:016x}",
            scenario.hash64(),
            b.scenario_hash()
        )));
    }
    Ok(scenario)
}

/// Parse a scenario's canonical JSON ([`Scenario::canonical_json`]) again,
/// with the full validation of a scenario file (`origin` names it in errors).
/// Also the way to re-validate a scenario after changing fields in code.
pub fn scenario_from_json(json: &str, origin: &str) -> std::result::Result<Scenario, String> {
    let json: serde_json::Value = serde_json::from_str(json).map_err(|e| e.to_string())?;
    let table = toml::Value::try_from(&json).map_err(|e| e.to_string())?;
    let text = toml::to_string(&table).map_err(|e| e.to_string())?;
    Scenario::from_toml_str(&text, origin).map_err(|e| e.to_string())
}

/// Open, validate and identify a Bundle file.
pub fn open_bundle<const NX: usize, const NU: usize>(
    path: &Path,
) -> Result<(LoadedBundle<NX, NU>, Scenario)> {
    let b =
        LoadedBundle::<NX, NU>::open(path).map_err(|e| TransportError::Refused(e.to_string()))?;
    let s = scenario_of(&b)?;
    Ok((b, s))
}
