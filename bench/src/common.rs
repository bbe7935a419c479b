//! What every study command shares: loading the scenario, applying `--case`
//! and `--eps`, preparing the setup, and the perturbed initial state.

use clap::{Args, ValueEnum};
use nalgebra::SVector;
use refspread::control::RsLaw;
use refspread::homogenization::LocalTrajectory;
use refspread::hybrid::{HybridModel, Mode};
use refspread::model::MechanicalSystem;
use refspread::scenario::{Case, Scenario, SystemScenario, TripodCase};
use refspread::sim::{SimOptions, Tolerances};
use refspread::study::PlankBlockSetup;
use refspread::system::{Setup, System};

use crate::error::CliError;

/// The sample times of Figures 5.12, 5.16, 5.20 and 5.24 [s].
pub const THESIS_TIMES: [f64; 4] = [0.8, 1.2, 1.8, 3.0];

/// `--scenario`.
#[derive(Debug, Clone, Args)]
pub struct ScenarioArg {
    /// Scenario: a built-in name (`thesis` = Tables 5.1-5.3, `ground`,
    /// `tripod` = TRIPOD.md) or a path to a TOML file following SCENARIO.md
    /// (or TRIPOD.md, with `system = "tripod"`).
    #[arg(long, short = 's', value_name = "NAME|PATH", default_value = "thesis")]
    pub scenario: String,
}

/// A perturbation case of Section 5.2, overriding `perturbation.direction`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CaseArg {
    /// (5.27): (0, 0, 0.3, 0, 0, 0, 0, 0), a block rotation; left corner first.
    Case1,
    /// (5.28): -(0.0216, 0.1384, 0.1538, 0.1551, 0.0166, 0.0473, 0.1074,
    /// 0.0929); right corner first.
    Case2,
    /// (5.32): (0.1, 0.2, 0.3, 0, 0.05, 0.1, 0.2, 0); left corner first.
    Case3,
    /// Tripod (TRIPOD.md): gamma = 0.2, rolled; the feet at y < 0 first.
    Tcase1,
    /// Tripod: beta = 0.2, pitched; foot 3 first, feet 1 and 2 microseconds apart.
    Tcase2,
    /// Tripod: the mixed direction of TRIPOD.md's table.
    Tcase3,
}

impl CaseArg {
    /// The plank-block case, if it is one.
    pub fn plank_block(self) -> Option<Case> {
        match self {
            CaseArg::Case1 => Some(Case::Case1),
            CaseArg::Case2 => Some(Case::Case2),
            CaseArg::Case3 => Some(Case::Case3),
            _ => None,
        }
    }

    /// The tripod case, if it is one.
    pub fn tripod(self) -> Option<TripodCase> {
        match self {
            CaseArg::Tcase1 => Some(TripodCase::TCase1),
            CaseArg::Tcase2 => Some(TripodCase::TCase2),
            CaseArg::Tcase3 => Some(TripodCase::TCase3),
            _ => None,
        }
    }

    /// `"case1"`, ..., `"tcase3"`.
    pub fn as_str(self) -> &'static str {
        match (self.plank_block(), self.tripod()) {
            (Some(c), _) => c.as_str(),
            (_, Some(c)) => c.as_str(),
            (None, None) => unreachable!("every case belongs to a system"),
        }
    }
}

/// Open loop (feedforward only) or closed loop (RS feedback).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LoopArg {
    /// Extended feedforward only: mubar of the current segment, (3.18) in the
    /// unspecified modes (Figures 5.9-5.16).
    Open,
    /// RS law (3.15)-(3.19) with the scenario's `[control]` gains, (5.29),
    /// (F.16), (F.22), (F.25) (Figures 5.17-5.26).
    Closed,
}

impl LoopArg {
    /// `"open"` / `"closed"`.
    pub fn as_str(self) -> &'static str {
        match self {
            LoopArg::Open => "open",
            LoopArg::Closed => "closed",
        }
    }
}

/// Load a scenario of any registered system and apply `--case`, which
/// must be one of that system's cases.
pub fn load_system_scenario(name: &str, case: Option<CaseArg>) -> Result<SystemScenario, CliError> {
    let s = SystemScenario::load(name)?;
    let Some(c) = case else { return Ok(s) };
    match (s, c.plank_block(), c.tripod()) {
        (SystemScenario::PlankBlock(s), Some(c), _) => {
            Ok(SystemScenario::PlankBlock(Box::new(s.with_case(c))))
        }
        (SystemScenario::Tripod(s), _, Some(c)) => {
            Ok(SystemScenario::Tripod(Box::new(s.with_case(c))))
        }
        (s, _, _) => Err(CliError::bad(format!(
            "--case {}: not a case of scenario `{}` (system {:?}); its cases are {}",
            c.as_str(),
            s.name(),
            s.system().name(),
            match s {
                SystemScenario::PlankBlock(_) => "case1, case2, case3",
                SystemScenario::Tripod(_) => "tcase1, tcase2, tcase3",
            }
        ))),
    }
}

/// Design everything (reference, gains, jump gains) for a scenario.
pub fn prepare(s: &Scenario) -> Result<PlankBlockSetup, CliError> {
    Ok(PlankBlockSetup::new(s)?)
}

/// Refuse a non-finite or negative eps.
pub fn check_eps(flag: &str, eps: f64) -> Result<(), CliError> {
    if !eps.is_finite() {
        return Err(CliError::bad(format!(
            "{flag}: eps must be a finite number (got {eps})"
        )));
    }
    if eps < 0.0 {
        return Err(CliError::bad(format!(
            "{flag}: eps must be >= 0 (got {eps}); the positive homogenization is one-sided, flip the perturbation direction instead"
        )));
    }
    Ok(())
}

/// Check sample times against the horizon; times outside `(t0, tf]` are refused.
pub fn check_times(times: &[f64], t0: f64, tf: f64) -> Result<Vec<f64>, CliError> {
    let mut out = Vec::with_capacity(times.len());
    for &t in times {
        if !t.is_finite() || t <= t0 || t > tf {
            return Err(CliError::bad(format!(
                "--times: {t} is outside the scenario's horizon (t0, tf] = ({t0}, {tf}]"
            )));
        }
        out.push(t);
    }
    out.sort_by(f64::total_cmp);
    out.dedup();
    Ok(out)
}

/// The thesis times that lie inside the horizon (for custom scenarios).
pub fn default_times(t0: f64, tf: f64) -> Vec<f64> {
    THESIS_TIMES
        .iter()
        .copied()
        .filter(|&t| t > t0 && t <= tf)
        .collect()
}

/// `x(t0) = alpha(t0) + eps * direction`, refused when outside the validity
/// domain or with a contact already closed.
pub fn initial_state<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
    eps: f64,
) -> Result<SVector<f64, NX>, CliError>
where
    Y: System<NQ, NX, NC, NU>,
{
    let x0 = setup.initial_state(eps, &setup.perturbation().0);
    let (q, v) = HybridModel::<Y::Mechanics, NQ, NX, NC, NU>::split(&x0);
    setup
        .model
        .system
        .validity(&q, &v, Mode::FREE)
        .map_err(|e| {
            CliError::bad(format!(
                "the perturbed initial state x(t0) = alpha(t0) + eps * direction (eps = {eps}) is outside the validity domain: {e}"
            ))
        })?;
    let gap = setup.model.guard_values(&x0);
    if gap.iter().any(|&h| h <= 0.0) {
        let names = setup.model.system.contact_names();
        let closed: Vec<String> = (0..NC)
            .filter(|&i| gap[i] <= 0.0)
            .map(|i| format!("{} (h = {:.4})", names[i], gap[i]))
            .collect();
        return Err(CliError::bad(format!(
            "the perturbed initial state (eps = {eps}) starts with a contact on or below the plank: {}; use a smaller eps",
            closed.join(", ")
        )));
    }
    Ok(x0)
}

/// Guards closing within this many seconds are one simultaneous impact in
/// `simulate` (the core's default; at eps = 0 the two corners' computed
/// roots differ by about 1e-13 s).
pub const SIMULTANEITY: f64 = 1e-9;

/// The simultaneity window of `sweep`: the impacts of a perturbed run are
/// O(eps) apart (about 0.06 eps s for case1), so a window of 1e-9 s would
/// merge them below eps ~ 1e-8 and spoil the first-order validation.
pub const SWEEP_SIMULTANEITY: f64 = 1e-12;

/// Simulator settings: tolerance 1e-10 (ERRATA: not the thesis's 1e-3).
pub fn sim_options(check_domain: bool, simultaneity: f64) -> SimOptions {
    SimOptions {
        tol: Tolerances {
            rtol: 1e-10,
            atol: 1e-10,
        },
        simultaneity,
        check_domain,
        ..SimOptions::default()
    }
}

/// Tolerance of the local model integration.
pub const LOCAL_TOL: Tolerances = Tolerances {
    rtol: 1e-12,
    atol: 1e-12,
};

/// The local model z of the positive homogenization (4.31) started from
/// `z(t0) = direction`, open loop (`v = 0`) or closed loop (`v = -K z`).
pub fn local_trajectory<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
    closed: bool,
) -> Result<LocalTrajectory<NX>, CliError>
where
    Y: System<NQ, NX, NC, NU>,
{
    Ok(setup
        .local_model(closed)
        .simulate(&SVector::from(setup.perturbation().0), LOCAL_TOL)?)
}

/// The control law of `--loop`.
pub fn law<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
    l: LoopArg,
) -> RsLaw<'_, NX, NU>
where
    Y: System<NQ, NX, NC, NU>,
{
    setup.law(l == LoopArg::Closed)
}

/// `eps z` matched to the plant's segment: the local model's extended
/// `z̄` of the same segment when it has one, else `z(t)`.
pub fn eps_z<const NX: usize>(
    traj: &LocalTrajectory<NX>,
    key: refspread::reference::SegmentKey,
    t: f64,
    eps: f64,
) -> SVector<f64, NX> {
    traj.extended(key, t).unwrap_or_else(|| traj.z(t)) * eps
}

/// Mode label for the plank-block's two guards.
pub fn label(m: Mode) -> String {
    m.label(2)
}

/// `"case1"` etc.
pub fn case_name(c: CaseArg) -> &'static str {
    c.as_str()
}

/// The state names `(q, qdot)` of a system: each coordinate, then its rate
/// (`x_l` -> `xdot_l`, `phi` -> `phidot`).
pub fn state_names<S, const NQ: usize, const NC: usize, const NU: usize>(system: &S) -> Vec<String>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    let q = system.coordinate_names();
    let rate = |n: &str| match n.strip_suffix("_l") {
        Some(stem) => format!("{stem}dot_l"),
        None => format!("{n}dot"),
    };
    q.iter()
        .map(|n| (*n).to_owned())
        .chain(q.iter().map(|n| rate(n)))
        .collect()
}
