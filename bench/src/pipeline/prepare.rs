//! `refspread prepare`: build a scenario's Bundle once and write it where
//! every process can memory-map it.

use crate::error::CliError;
use crate::gains_file::GainsArg;
use refspread::bundle::{LoadedBundle, bundle_file_name};
use refspread::scenario::SystemScenario;
use refspread::system::{Setup, SetupVisitor, System, prepare};
use refspread::transport::system_scenario_from_json;
use std::path::{Path, PathBuf};

/// Which scenario, perturbation and rate (shared by `prepare` and `run`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ScenarioArgs {
    /// Built-in scenario (thesis, ground, tripod) or a scenario TOML file [default: thesis].
    #[arg(long)]
    pub scenario: Option<String>,
    /// Perturbation direction, overriding perturbation.direction: case1 (5.27), case2 (5.28),
    /// case3 (5.32) for the plank-block [default: case3]; tcase1, tcase2, tcase3 for the tripod
    /// [default: the scenario's].
    #[arg(long)]
    pub case: Option<String>,
    /// Perturbation size eps, overriding perturbation.eps: x(t0) = alpha(t0) + eps * direction
    /// [default: 1 for the plank-block, the scenario's for the tripod].
    #[arg(long, allow_negative_numbers = true)]
    pub eps: Option<f64>,
    /// Control rate [Hz], overriding control.rate_hz (the Bundle's tick grid) [default: the
    /// scenario's, 1000 for thesis].
    #[arg(long)]
    pub rate: Option<f64>,
    #[command(flatten)]
    pub gains: GainsArg,
}

impl ScenarioArgs {
    /// True when any of the options was given.
    pub fn any(&self) -> bool {
        self.scenario.is_some() || self.case.is_some() || self.eps.is_some() || self.rate.is_some()
    }

    /// The resolved, validated scenario.
    pub fn resolve(&self) -> Result<SystemScenario, CliError> {
        let name = self.scenario.as_deref().unwrap_or("thesis");
        let s = SystemScenario::load(name).map_err(|e| CliError::bad(e.to_string()))?;
        if let Some(eps) = self.eps
            && !(eps.is_finite() && eps >= 0.0)
        {
            return Err(CliError::bad(format!(
                "--eps {eps}: must be a finite number >= 0"
            )));
        }
        if let Some(rate) = self.rate
            && !(rate.is_finite() && (1.0..=1e6).contains(&rate))
        {
            return Err(CliError::bad(format!(
                "--rate {rate}: must be a control rate in [1, 1e6] Hz"
            )));
        }
        let s = s
            .with_overrides(self.case.as_deref(), self.eps, self.rate)
            .map_err(|e| CliError::bad(format!("--case: {e} for scenario {name}")))?;
        // Validate the modified scenario like a file (its canonical JSON has
        // no `[control] gains`: a gains table is not part of the scenario's hash).
        let mut valid = system_scenario_from_json(&s.canonical_json(), name)
            .map_err(|e| CliError::bad(format!("{e} (after applying --case/--eps/--rate)")))?;
        if let (SystemScenario::PlankBlock(v), Some(g)) = (&mut valid, s.gains_file()) {
            v.gains_file = Some(g.clone());
        }
        Ok(valid)
    }
}

/// `refspread prepare`.
#[derive(Debug, Clone, clap::Args)]
pub struct PrepareArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Directory to write the Bundle into (file name bundle-<scenario hash>-s<schema>.rkyv).
    #[arg(long)]
    pub out: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// A written Bundle.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Prepared {
    /// Its path.
    pub path: String,
    /// Hash of the scenario (the Bundle's name).
    pub scenario_hash: String,
    /// Hash of the file's bytes (checked in the handshake).
    pub content_hash: String,
    /// Ticks per episode.
    pub ticks: u32,
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Scenario name.
    pub scenario: String,
}

/// Design everything for `scenario` and write its Bundle into `dir`, with
/// the feedback gains of the scenario's `[control] gains` table if it has one.
pub fn prepare_bundle(scenario: &SystemScenario, dir: &Path) -> Result<Prepared, CliError> {
    prepare_bundle_with(scenario, None, dir)
}

/// [`prepare_bundle`], with the designed gains table `gains` (`--gains FILE`)
/// instead of the scenario's, if given: the Bundle then carries `K(t)` of
/// the table per tick (the controller reads its gains from the Bundle).
pub fn prepare_bundle_with(
    scenario: &SystemScenario,
    gains: Option<&Path>,
    dir: &Path,
) -> Result<Prepared, CliError> {
    struct Write<'a>(&'a Path, String, Option<&'a Path>);
    impl SetupVisitor for Write<'_> {
        type Output = Result<Prepared, CliError>;
        fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
            self,
            mut setup: Setup<Y, NQ, NX, NC, NU>,
        ) -> Self::Output
        where
            Y: System<NQ, NX, NC, NU>,
        {
            if let Some(g) = self.2 {
                let rate = Some(setup.control().rate_hz);
                setup.designed = Some(crate::gains_file::load_for(&setup, g, rate)?);
            }
            let path = self.0.join(bundle_file_name(Y::hash64(&setup.scenario)));
            setup
                .bundle()
                .write(&path)
                .map_err(|e| CliError::internal(e.to_string()))?;
            let b = LoadedBundle::<NX, NU>::open(&path)
                .map_err(|e| CliError::internal(e.to_string()))?;
            Ok(Prepared {
                path: path.display().to_string(),
                scenario_hash: format!("{:016x}", b.scenario_hash()),
                content_hash: format!("{:016x}", b.content_hash()),
                ticks: b.ticks(),
                rate_hz: b.rate_hz(),
                scenario: self.1,
            })
        }
    }
    let gains = gains.or(scenario.gains_file().map(PathBuf::as_path));
    prepare(scenario, Write(dir, scenario.name().to_owned(), gains))
        .map_err(|e| CliError::bad(e.to_string()))?
}

/// `refspread prepare`: write the Bundle, print its path and hashes.
pub fn main(args: &PrepareArgs) -> Result<(), CliError> {
    let scenario = args.scenario.resolve()?;
    let p = prepare_bundle_with(&scenario, args.scenario.gains.gains.as_deref(), &args.out)?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&p).expect("plain data serializes")
        );
    } else {
        println!("bundle:        {}", p.path);
        println!("scenario:      {} (hash {})", p.scenario, p.scenario_hash);
        println!("content hash:  {}", p.content_hash);
        println!("ticks:         {} at {} Hz", p.ticks, p.rate_hz);
    }
    Ok(())
}
