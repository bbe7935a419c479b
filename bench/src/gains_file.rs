//! `--gains FILE`: a designed gains table (`refspread design-gains`),
//! refused in one line when it is not one, belongs to another scenario or
//! does not cover the horizon.

use std::path::{Path, PathBuf};

use clap::Args;
use refspread::design::{GainTable, check_table};
use refspread::system::{Setup, System};

use crate::error::CliError;

/// `--gains FILE`.
#[derive(Debug, Clone, Default, Args)]
pub struct GainsArg {
    /// A gains table written by `refspread design-gains` (time-varying LQR
    /// gains K(t) and P(t) per segment) instead of the scenario's hand gains;
    /// refused unless designed for this scenario's model and reference
    /// (design hash), covering [t0, tf] and designed for this control (the
    /// file's rate_hz: sampled at the control's rate, or continuous).
    /// Also `[control] gains = "FILE"`.
    #[arg(long, value_name = "FILE")]
    pub gains: Option<PathBuf>,
}

/// Read and check the gains table at `path` for `setup`.
pub fn load<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
    path: &Path,
) -> Result<GainTable<NX, NU>, CliError>
where
    Y: System<NQ, NX, NC, NU>,
{
    let bad = |e: &dyn std::fmt::Display| CliError::bad(format!("--gains {}: {e}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| bad(&format!("cannot read: {e}")))?;
    let table = GainTable::from_toml(&text).map_err(|e| bad(&e))?;
    check_table(setup, Y::name(&setup.scenario), &table).map_err(|e| bad(&e))?;
    Ok(table)
}

/// [`load`] for a control at `rate_hz` (`None`: continuous), refused in one
/// line when the table was designed for another rate (`rate_hz` in the file).
pub fn load_for<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
    path: &Path,
    rate_hz: Option<f64>,
) -> Result<GainTable<NX, NU>, CliError>
where
    Y: System<NQ, NX, NC, NU>,
{
    let table = load(setup, path)?;
    table
        .check_rate(rate_hz)
        .map_err(|e| CliError::bad(format!("--gains {}: {e}", path.display())))?;
    Ok(table)
}
