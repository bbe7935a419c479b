//! The Bundle as the pipeline's processes load it: memory-mapped and
//! validated, with the scenario it was built from recovered from its
//! canonical JSON (and checked against the Bundle's scenario hash), so a
//! process needs nothing but `--bundle FILE`.
//!
//! A process does not know the system before it opens the Bundle: the
//! header names it ([`BundleFile::header`]), [`with_bundle`] chooses the
//! registered system from it, once, and runs the process's code generic in
//! the system ([`BundleVisitor`]) on the typed Bundle and its scenario.

use super::{Result, TransportError};
use crate::bundle::{BundleFile, LoadedBundle};
use crate::scenario::{Scenario, SystemScenario};
use crate::system::{System, SystemId, SystemVisitor, dispatch};
use std::path::Path;

/// The scenario of system `Y` a Bundle was built from. The canonical JSON
/// uses the TOML key names, so it is turned back into TOML and parsed
/// (validated) again; its system must be `Y` and its hash the Bundle's.
pub fn scenario_of<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    b: &LoadedBundle<NX, NU>,
) -> Result<Y::Scenario>
where
    Y: System<NQ, NX, NC, NU>,
{
    let bad = |why: String| {
        TransportError::Refused(format!(
            "bundle {}: cannot recover its scenario ({why}); rebuild it with `refspread prepare`",
            b.path()
        ))
    };
    let any = system_scenario_from_json(b.scenario_json(), b.path()).map_err(bad)?;
    let scenario = Y::scenario(&any).ok_or_else(|| {
        bad(format!(
            "its scenario is a {} scenario, its header says {}",
            any.system().name(),
            Y::ID.name()
        ))
    })?;
    if Y::hash64(scenario) != b.scenario_hash() {
        return Err(bad(format!(
            "recovered scenario hash {:016x} differs from the Bundle's {:016x}",
            Y::hash64(scenario),
            b.scenario_hash()
        )));
    }
    Ok(scenario.clone())
}

fn toml_of_json(json: &str) -> std::result::Result<String, String> {
    let json: serde_json::Value = serde_json::from_str(json).map_err(|e| e.to_string())?;
    let table = toml::Value::try_from(&json).map_err(|e| e.to_string())?;
    toml::to_string(&table).map_err(|e| e.to_string())
}

/// Parse a scenario's canonical JSON ([`Scenario::canonical_json`]) again,
/// with the full validation of a scenario file (`origin` names it in errors).
/// Also the way to re-validate a scenario after changing fields in code.
pub fn scenario_from_json(json: &str, origin: &str) -> std::result::Result<Scenario, String> {
    Scenario::from_toml_str(&toml_of_json(json)?, origin).map_err(|e| e.to_string())
}

/// [`scenario_from_json`] for any registered system (dispatching on the
/// `system` key, as a scenario file does).
pub fn system_scenario_from_json(
    json: &str,
    origin: &str,
) -> std::result::Result<SystemScenario, String> {
    SystemScenario::from_toml_str(&toml_of_json(json)?, origin).map_err(|e| e.to_string())
}

/// Open, validate and identify a plank-block Bundle file.
pub fn open_bundle<const NX: usize, const NU: usize>(
    path: &Path,
) -> Result<(LoadedBundle<NX, NU>, Scenario)> {
    let b =
        LoadedBundle::<NX, NU>::open(path).map_err(|e| TransportError::Refused(e.to_string()))?;
    let s = scenario_from_json(b.scenario_json(), b.path()).map_err(|why| {
        TransportError::Refused(format!(
            "bundle {}: cannot recover its scenario ({why}); rebuild it with `refspread prepare`",
            b.path()
        ))
    })?;
    if s.hash64() != b.scenario_hash() {
        return Err(TransportError::Refused(format!(
            "bundle {}: recovered scenario hash {:016x} differs from the Bundle's {:016x}; rebuild it with `refspread prepare`",
            b.path(),
            s.hash64(),
            b.scenario_hash()
        )));
    }
    Ok((b, s))
}

/// Code generic in the system that runs on a Bundle of it: a process's
/// work once [`with_bundle`] has chosen the system.
pub trait BundleVisitor {
    /// What it produces.
    type Output;
    /// Run on the Bundle of system `Y` and the scenario it was built from.
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
        bundle: LoadedBundle<NX, NU>,
        scenario: Y::Scenario,
    ) -> Result<Self::Output>
    where
        Y: System<NQ, NX, NC, NU>;
}

/// The registered system a Bundle's header names, with its sizes checked
/// against the registry's.
pub fn system_of(file: &BundleFile) -> Result<SystemId> {
    let refused = |e: String| TransportError::Refused(e);
    let h = file.header().map_err(|e| refused(e.to_string()))?;
    let id = SystemId::from_name(&h.model).ok_or_else(|| {
        let names: Vec<&str> = SystemId::ALL.iter().map(|id| id.name()).collect();
        refused(format!(
            "bundle {}: built for system {:?}, which this build does not know (it knows {}); rebuild it with `refspread prepare`",
            file.path(),
            h.model,
            names.join(", ")
        ))
    })?;
    let s = id.sizes();
    if (h.nx, h.nu, h.nc) != (s.nx as u32, s.nu as u32, s.nc as u32) {
        return Err(refused(format!(
            "bundle {}: system {:?} has nx={} nu={} nc={}, but its header says nx={} nu={} nc={}; rebuild it with `refspread prepare`",
            file.path(),
            h.model,
            s.nx,
            s.nu,
            s.nc,
            h.nx,
            h.nu,
            h.nc
        )));
    }
    Ok(id)
}

/// Open the Bundle at `path`, choose its system from its header, validate
/// it for that system, recover its scenario and run `visitor` on both.
pub fn with_bundle<V: BundleVisitor>(path: &Path, visitor: V) -> Result<V::Output> {
    struct Typed<V>(BundleFile, V);
    impl<V: BundleVisitor> SystemVisitor for Typed<V> {
        type Output = Result<V::Output>;
        fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
            self,
        ) -> Self::Output
        where
            Y: System<NQ, NX, NC, NU>,
        {
            let b = self
                .0
                .load::<NX, NU>()
                .map_err(|e| TransportError::Refused(e.to_string()))?;
            let s = scenario_of::<Y, NQ, NX, NC, NU>(&b)?;
            self.1.visit::<Y, NQ, NX, NC, NU>(b, s)
        }
    }
    let file = BundleFile::open(path).map_err(|e| TransportError::Refused(e.to_string()))?;
    dispatch(system_of(&file)?, Typed(file, visitor))
}
