//! `refspread timing`: how command latency, jitter, lost commands, the
//! control rate and actuator limits change tracking through the
//! simultaneous impact, for RS and the classic baseline.
//!
//! How it works:
//! 1. One Bundle per control rate (the same scenario on another tick grid).
//! 2. The grid ([`grid`]): every rate × delay (the centre of `--jitter`) ×
//!    controller, each a command-delay distribution written as the
//!    `--inject` text `refspread run` takes.
//! 3. Every (rate, delay, episode) runs in-process ([`episode`], on the one
//!    tick loop of the plant and controller components,
//!    [`crate::inprocess::drive_tick`]) on a rayon pool, RS and classic
//!    sharing their common prefix up to the first event or `tau`, each
//!    sample streamed into the metrics: episode e starts from the seeded
//!    perturbation soak draws for (seed, e) (or the `--case/--eps` one) and
//!    draws its command fates from (seed, e) — the same in every cell, so
//!    cells differ only by their timing.
//! 4. [`metrics`] per episode and per cell, the budget per rate and
//!    controller; [`report`] writes timing.csv, timing.json, report.md and
//!    the PNGs.
//! 5. `--validate-pipeline` ([`validate`]) re-runs a few cells through the
//!    three processes in lockstep and compares their plant traces with
//!    this study's, bit for bit.

pub mod episode;
pub mod grid;
pub mod metrics;
pub mod report;
pub mod validate;

use crate::common::{CaseArg, initial_state, load_system_scenario};
use crate::error::CliError;
use crate::gains_file::GainsArg;
use crate::inprocess::{Conditions, InProcess, Outcome};
use grid::{Cell, Jitter};
use indicatif::{ProgressBar, ProgressStyle};
use metrics::{CellMetrics, EpisodeMetrics};
use nalgebra::SVector;
use rayon::prelude::*;
use refspread::bundle::LoadedBundle;
use refspread::control::ControllerKind;
use refspread::scenario::SystemScenario;
use refspread::sim::SimOptions;
use refspread::study::perturbed_state;
use refspread::system::{Setup, System, SystemVisitor, dispatch};
use refspread_plant::timing::Schedule;
use refspread_plant::{Actuation, Perturbation, check_limits};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

/// `refspread timing`.
#[derive(Debug, Clone, clap::Args)]
#[command(
    about = "Timing study: success, |e_R| and input peaks of RS and classic control over control rate x command delay (in-process, parallel)",
    long_about = "How much command latency, jitter, lost commands or actuator saturation can RS control take \
through the simultaneous impact, at which control rate, and how does it compare with the classic \
time-switched controller? For every control rate (--rates) x command delay (--delays; the centre of \
--jitter) x controller (--controllers) the plant, controller and analyzer components run --episodes \
episodes in-process, in parallel: command k acts from t_k + d_k (the plant integrates [t_k, t_k + d_k] \
on the previous command), a lost command (--loss) never arrives and the command in force is held, and \
--saturation clips the total input. Episode e starts from soak's seeded perturbation (seed, e) \
(eps in [0.05, 1], between the system's two seeded directions: case1 and case3 for the plank-block, \
tcase1 and tcase3 for the tripod), or from --case/--eps, and draws its delays from (seed, e): every \
cell sees the same perturbations and the same random stream. Any registered system (--scenario \
tripod); --gains FILE (or the scenario's [control] gains) replaces the hand feedback gains by a \
designed table in every cell, RS and classic alike; a table is designed for one control rate \
(design-gains --rate HZ) and refused at any other, so run such a study at that rate.\n\n\
Per cell: the success rate (on the plank to tf with |e_R|(tf) <= --converged-below), p50 and max of \
|e_R|(tf), p50 of the peak |e_R| and of the peak |u| over [first impact, first impact + 0.2 s], the \
smallest contact force and the episodes that left the plank; per rate and controller the latency \
budget: the largest delay up to which every grid delay converges in at least 95 % of the episodes. \
|e_R| is the mode-matched error to the extended reference (3.16) for both controllers.\n\n\
Writes DIR/timing.csv (one row per episode), timing.json (cells and budget), report.md, \
timing-heatmaps.png (rate x delay -> success rate and p50 |e_R|(tf), a panel per controller) and \
timing-curves.png (metrics against delay, RS and classic on the same axes). A progress bar on stderr. \
--validate-pipeline re-runs a few cells through the three real processes in lockstep with the same \
injected delays and checks that their trajectories equal the study's bit for bit.",
    after_help = "Examples:\n  \
refspread timing --out out/timing\n  \
refspread timing --rates 500,1000 --delays 0,1ms,2ms --jitter uniform:500us --loss 0.05 --json\n  \
refspread timing --case case3 --eps 1 --controllers rs --saturation 300,600,5\n  \
refspread timing --rates 1000 --delays 0:1ms:3 --episodes 4 --validate-pipeline\n  \
refspread timing --scenario tripod --rates 1000 --delays 0,1ms --episodes 4\n  \
refspread timing --gains out/gains.toml --rates 1000 --delays 0,1ms"
)]
pub struct TimingCmd {
    /// Scenario of any registered system: a built-in name (`thesis`, `ground`, `tripod`) or a
    /// TOML file (SCENARIO.md, or TRIPOD.md with `system = "tripod"`).
    #[arg(long, short = 's', value_name = "NAME|PATH", default_value = "thesis")]
    pub scenario: String,
    #[command(flatten)]
    pub gains: GainsArg,
    /// Control rates [Hz].
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "250,500,1000,2000,4000",
        allow_negative_numbers = true
    )]
    pub rates: Vec<f64>,
    /// Command delays: LO:HI:N (N evenly spaced, e.g. 0:2ms:9) or a list (0,500us,1ms); each is
    /// the fixed delay of a cell, or the centre of --jitter.
    #[arg(long, default_value = "0:2ms:9", allow_hyphen_values = true)]
    pub delays: String,
    /// How the delay varies around the cell's: none, uniform:W (width W centred on it, clipped
    /// at 0), normal:SD (truncated at 0), exp:MEAN (added to it), hgrm:FILE (an .hgrm file that
    /// `run` or `soak` wrote, added to it), trace:RUN (the per-tick delays and losses a realtime
    /// run recorded, RUN/timing.csv, added to it: command k gets tick k's, wrapping past its end).
    #[arg(long, default_value = "none", allow_hyphen_values = true)]
    pub jitter: String,
    /// Probability in [0, 1] that a command is lost (the command in force is held).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub loss: f64,
    /// Actuator limits |u_j| <= U_j on the total input, one per input of the system (the
    /// plank-block's F_1, F_2, tau_rot; the tripod's F_x, F_y, F_z, tau_x, tau_y, tau_z; `inf`:
    /// unlimited); refused below the reference's own feedforward peak.
    #[arg(
        long,
        value_name = "U1,U2,...",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    pub saturation: Option<Vec<f64>>,
    /// Controllers to compare: rs, classic.
    #[arg(long, default_value = "rs,classic")]
    pub controllers: String,
    /// Episodes per cell [default: 20; 1 with --case].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub episodes: Option<u32>,
    /// Seed of the perturbations and of the delay and loss draws.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// One perturbation for every episode instead of seeded ones: case1 (5.27), case2 (5.28),
    /// case3 (5.32) for the plank-block; tcase1, tcase2, tcase3 for the tripod.
    #[arg(long, value_enum)]
    pub case: Option<CaseArg>,
    /// Perturbation size with --case [default: 1].
    #[arg(long, requires = "case", allow_negative_numbers = true)]
    pub eps: Option<f64>,
    /// An episode converged when it stays on the plank to tf with |e_R|(tf) at most this.
    #[arg(long, default_value_t = 0.25)]
    pub converged_below: f64,
    /// Output directory.
    #[arg(long, default_value = "refspread-out/timing")]
    pub out: PathBuf,
    /// Re-run a few cells (2 episodes each) through the three real processes in lockstep and
    /// check their plant traces against the study's bit for bit (exit code 1 if they differ).
    #[arg(long)]
    pub validate_pipeline: bool,
    /// Run id of the --validate-pipeline runs (names their iceoryx2 services and files)
    /// [default: tv<pid>].
    #[arg(long)]
    pub run_id: Option<String>,
    /// Print one JSON object: scenario, system, grid, budget, elapsed_s (and validate_pipeline
    /// when asked).
    #[arg(long)]
    pub json: bool,
}

/// One control rate's setup and Bundle, of system `Y`.
pub struct RateWorld<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
where
    Y: System<NQ, NX, NC, NU>,
{
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Reference, gains (the designed table of `--gains`, if any) and
    /// model, of the scenario on this rate's tick grid.
    pub setup: Setup<Y, NQ, NX, NC, NU>,
    /// The Bundle the components read.
    pub bundle: LoadedBundle<NX, NU>,
    /// Actuator limits checked against this Bundle's feedforward.
    pub limit: Option<SVector<f64, NU>>,
}

impl<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
    RateWorld<Y, NQ, NX, NC, NU>
where
    Y: System<NQ, NX, NC, NU>,
{
    fn new(
        base: &SystemScenario,
        rate_hz: f64,
        gains: Option<&std::path::Path>,
        saturation: Option<&[f64]>,
    ) -> Result<Self, CliError> {
        let mut scenario = base.clone();
        *scenario.control_mut().rate_hz = rate_hz;
        let typed = Y::scenario(&scenario).expect("dispatched on the scenario's own system");
        let mut setup = Setup::new(typed).map_err(|e| CliError::bad(e.to_string()))?;
        if let Some(path) = gains {
            setup.designed = Some(crate::gains_file::load_for(&setup, path, Some(rate_hz))?);
        }
        let bundle = LoadedBundle::from_bundle(&setup.bundle())
            .map_err(|e| CliError::internal(format!("the Bundle at {rate_hz} Hz: {e}")))?;
        let limit = saturation
            .map(|u| check_limits(&bundle, u, "--saturation"))
            .transpose()
            .map_err(CliError::bad)?;
        Ok(RateWorld {
            rate_hz,
            setup,
            bundle,
            limit,
        })
    }
}

/// Where episode e starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    /// Soak's seeded perturbation of (seed, e).
    Seeded(u64),
    /// The scenario's perturbation (`--case/--eps`) for every episode.
    Scenario,
}

/// What the study runs, whatever the system: the resolved options, the
/// cells and each episode's perturbation size.
pub struct Plan {
    /// The scenario's `name`.
    pub scenario: String,
    /// Its registered system.
    pub system: &'static str,
    /// Control rates [Hz], increasing (one world each).
    pub rates: Vec<f64>,
    /// Delays [s], increasing.
    pub delays: Vec<f64>,
    /// The jitter around them.
    pub jitter: Jitter,
    /// Loss probability.
    pub loss: f64,
    /// `--saturation` as given.
    pub saturation: Option<Vec<f64>>,
    /// Controllers.
    pub controllers: Vec<ControllerKind>,
    /// Episodes per cell.
    pub episodes: u32,
    /// Seed of perturbations and timing draws.
    pub seed: u64,
    /// Where episodes start.
    pub start: Start,
    /// `(eps, a)` of episode e at index e - 1: the seeded draw's size and
    /// blend, or the scenario's `eps` and no blend.
    pub perturbations: Vec<(f64, Option<f64>)>,
    /// Convergence threshold on `|e_R|(tf)`.
    pub converged_below: f64,
    /// The cells.
    pub cells: Vec<Cell>,
}

/// Everything the study runs: the plan and, per rate, the system `Y`'s
/// setup and Bundle.
pub struct Study<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
where
    Y: System<NQ, NX, NC, NU>,
{
    /// The options, cells and perturbations.
    pub plan: Plan,
    /// One world per rate, increasing.
    pub worlds: Vec<RateWorld<Y, NQ, NX, NC, NU>>,
}

/// The scenario of `cmd` with `--case`/`--eps` applied, and where its
/// episodes start.
fn scenario_of(cmd: &TimingCmd) -> Result<(SystemScenario, Start), CliError> {
    let base = load_system_scenario(&cmd.scenario, cmd.case)?;
    match cmd.case {
        Some(case) => {
            let eps = cmd.eps.unwrap_or(1.0);
            crate::common::check_eps("--eps", eps)?;
            let base = base
                .with_overrides(Some(case.as_str()), Some(eps), None)
                .map_err(|e| CliError::bad(format!("--case: {e}")))?;
            Ok((base, Start::Scenario))
        }
        None => Ok((base, Start::Seeded(cmd.seed))),
    }
}

impl<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize> Study<Y, NQ, NX, NC, NU>
where
    Y: System<NQ, NX, NC, NU>,
{
    /// Check every option (one-line errors naming the flag) and build the
    /// worlds of system `Y` from `cmd`'s scenario (refused if it is
    /// another system's), in parallel.
    pub fn resolve(cmd: &TimingCmd) -> Result<Self, CliError> {
        let rates = grid::parse_rates(&cmd.rates).map_err(CliError::bad)?;
        let delays = grid::parse_delays(&cmd.delays).map_err(CliError::bad)?;
        let jitter = Jitter::parse(&cmd.jitter).map_err(CliError::bad)?;
        let controllers = grid::parse_controllers(&cmd.controllers).map_err(CliError::bad)?;
        if !(0.0..=1.0).contains(&cmd.loss) {
            return Err(CliError::bad(format!(
                "--loss {}: must be a probability in [0, 1]",
                cmd.loss
            )));
        }
        if !(cmd.converged_below.is_finite() && cmd.converged_below > 0.0) {
            return Err(CliError::bad(format!(
                "--converged-below {}: must be a finite |e_R| > 0",
                cmd.converged_below
            )));
        }
        let (base, start) = scenario_of(cmd)?;
        if Y::scenario(&base).is_none() {
            return Err(CliError::internal(format!(
                "scenario `{}` is of system {:?}, not {:?}",
                base.name(),
                base.system().name(),
                Y::ID.name()
            )));
        }
        let cells = grid::cells(&rates, &delays, &controllers, &jitter).map_err(CliError::bad)?;
        // `--gains FILE`, else the scenario's `[control] gains`.
        let gains = cmd.gains.gains.clone().or(base.gains_file().cloned());
        let worlds = rates
            .par_iter()
            .map(|&r| RateWorld::new(&base, r, gains.as_deref(), cmd.saturation.as_deref()))
            .collect::<Result<Vec<_>, _>>()?;
        if start == Start::Scenario {
            initial_state(&worlds[0].setup, base.eps())?;
        }
        let episodes = cmd
            .episodes
            .unwrap_or(if cmd.case.is_some() { 1 } else { 20 });
        let perturbations = (1..=episodes)
            .map(|e| match start {
                Start::Seeded(seed) => {
                    let p = Perturbation::draw(seed, e, &Y::seeded_directions());
                    (p.eps, Some(p.a))
                }
                Start::Scenario => (base.eps(), None),
            })
            .collect();
        Ok(Study {
            plan: Plan {
                scenario: base.name().to_owned(),
                system: Y::ID.name(),
                rates,
                delays,
                jitter,
                loss: cmd.loss,
                saturation: cmd.saturation.clone(),
                controllers,
                episodes,
                seed: cmd.seed,
                start,
                perturbations,
                converged_below: cmd.converged_below,
                cells,
            },
            worlds,
        })
    }

    /// The in-process runner of a rate.
    pub fn runner(&self, rate: usize) -> InProcess<'_, Y, NQ, NX, NC, NU> {
        let w = &self.worlds[rate];
        InProcess {
            setup: &w.setup,
            bundle: &w.bundle,
            sim: SimOptions::default(),
            strategy: w.setup.control().unspecified,
        }
    }

    /// Episode `episode`'s initial state at `rate`, as the plant process
    /// computes it (from the Bundle's `alpha(t0)`).
    pub fn initial_state(&self, rate: usize, episode: u32) -> SVector<f64, NX> {
        let w = &self.worlds[rate];
        let alpha0 = w.bundle.initial_reference_state();
        match self.plan.start {
            Start::Seeded(seed) => {
                let p = Perturbation::draw(seed, episode, &Y::seeded_directions());
                perturbed_state(&alpha0, p.eps, &p.direction)
            }
            Start::Scenario => {
                let (direction, eps) = w.setup.perturbation();
                perturbed_state(&alpha0, eps, &direction)
            }
        }
    }

    /// What a cell runs under.
    pub fn conditions(&self, cell: &Cell) -> Conditions<NU> {
        Conditions {
            actuation: Actuation {
                controller: cell.controller,
                limit: self.worlds[cell.rate].limit,
            },
            schedule: Schedule {
                delay: cell.dist.clone(),
                loss: self.plan.loss,
                seed: self.plan.seed,
            },
        }
    }

    /// One episode of one cell, in-process.
    pub fn episode(&self, cell: &Cell, episode: u32) -> Outcome<NX, NU> {
        self.runner(cell.rate).run_direct_under(
            self.initial_state(cell.rate, episode),
            &self.conditions(cell),
            episode,
        )
    }

    /// Every episode of every cell on the current rayon pool; `[cell][episode - 1]`.
    /// The cells of one (rate, delay) run together, RS and classic sharing
    /// their common prefix ([`episode::metrics_of_group`]).
    pub fn run(&self, bar: &ProgressBar) -> Vec<Vec<EpisodeMetrics>> {
        let plan = &self.plan;
        let per_group = plan.controllers.len();
        let groups = plan.cells.len() / per_group;
        let tasks: Vec<(usize, u32)> = (0..groups)
            .flat_map(|g| (1..=plan.episodes).map(move |e| (g, e)))
            .collect();
        let flat: Vec<Vec<EpisodeMetrics>> = tasks
            .par_iter()
            .map(|&(g, e)| {
                let cells = &plan.cells[g * per_group..(g + 1) * per_group];
                let m = episode::metrics_of_group(self, cells, e);
                bar.inc(per_group as u64);
                m
            })
            .collect();
        // flat[g * episodes + e - 1][c]: cell g * per_group + c, episode e.
        (0..plan.cells.len())
            .map(|cell| {
                let (g, c) = (cell / per_group, cell % per_group);
                (0..plan.episodes as usize)
                    .map(|e| flat[g * plan.episodes as usize + e][c])
                    .collect()
            })
            .collect()
    }
}

/// What the study found.
pub struct Findings {
    /// Per cell (in [`Study::cells`] order), per episode.
    pub episodes: Vec<Vec<EpisodeMetrics>>,
    /// Per cell.
    pub cells: Vec<CellMetrics>,
    /// Wall time of the study [s] (worlds, episodes and files; not the validation).
    pub elapsed_s: f64,
}

fn progress_bar(n: u64) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(n);
    if let Ok(style) = ProgressStyle::with_template(
        "{prefix} [{bar:40}] {pos}/{len} episodes  {elapsed_precise} (eta {eta})",
    ) {
        b.set_style(style.progress_chars("=> "));
    }
    b.set_prefix("timing");
    b
}

impl TimingCmd {
    /// Run the study on the scenario's system, write its files, print the summary.
    pub fn run(&self) -> Result<(), CliError> {
        struct Typed<'a>(&'a TimingCmd, Instant);
        impl SystemVisitor for Typed<'_> {
            type Output = Result<(), CliError>;
            fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
                self,
            ) -> Self::Output
            where
                Y: System<NQ, NX, NC, NU>,
            {
                self.0.run_as::<Y, NQ, NX, NC, NU>(self.1)
            }
        }
        let started = Instant::now();
        let system = SystemScenario::load(&self.scenario)?.system();
        dispatch(system, Typed(self, started))
    }

    /// [`TimingCmd::run`] for system `Y`.
    fn run_as<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        &self,
        started: Instant,
    ) -> Result<(), CliError>
    where
        Y: System<NQ, NX, NC, NU>,
    {
        crate::output::ensure_dir(&self.out)?;
        let threads = std::thread::available_parallelism().map_or(2, |n| n.get().min(2));
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| CliError::internal(format!("cannot start worker threads: {e}")))?;
        let study = pool.install(|| Study::<Y, NQ, NX, NC, NU>::resolve(self))?;
        let plan = &study.plan;
        let bar = progress_bar(plan.cells.len() as u64 * u64::from(plan.episodes));
        let episodes = pool.install(|| study.run(&bar));
        bar.finish_and_clear();
        let cells = episodes
            .iter()
            .map(|e| CellMetrics::of(e, plan.converged_below))
            .collect();
        let mut findings = Findings {
            episodes,
            cells,
            elapsed_s: 0.0,
        };
        let files = report::write(plan, &findings, &self.out)?;
        findings.elapsed_s = started.elapsed().as_secs_f64();
        let validation = if self.validate_pipeline {
            let id = self
                .run_id
                .clone()
                .unwrap_or_else(|| format!("tv{}", std::process::id()));
            Some(validate::run(&study, &self.out, &id)?)
        } else {
            None
        };
        let mut j = report::json(plan, &findings);
        if let Some(v) = &validation {
            j["validate_pipeline"] = v.json();
        }
        if self.json {
            crate::output::print_json(&j)?;
        } else {
            print!("{}", report::text(plan, &findings, &files));
            if let Some(v) = &validation {
                println!("{}", v.text());
            }
        }
        match validation {
            Some(v) if !v.bit_identical() => Err(CliError::internal(format!(
                "--validate-pipeline: the pipeline's trajectories differ from the study's ({}); see {}",
                v.text(),
                self.out.display()
            ))),
            _ => Ok(()),
        }
    }
}
