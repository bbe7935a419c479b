//! `refspread sweep`: the first-order accuracy of the positive homogenization
//! over a range of eps (Figures 5.12, 5.16, 5.20, 5.24).

use std::io::IsTerminal;
use std::path::PathBuf;
use std::str::FromStr;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use refspread::homogenization::LocalTrajectory;
use refspread::plot::{Color, Figure, Marker, Panel, Scale, Series, Style};
use refspread::sim::EventSimulator;
use refspread::study::run_episode;
use refspread::system::{Setup, SetupVisitor, System, prepare};
use serde_json::json;

use crate::common::{
    CaseArg, LoopArg, SWEEP_SIMULTANEITY, ScenarioArg, THESIS_TIMES, case_name, check_times,
    default_times, eps_z, initial_state, law, load_system_scenario, local_trajectory, sim_options,
};
use crate::error::{CliError, sim_error};
use crate::output::{Csv, ensure_dir, f, g, num, print_json, table};

/// `LO:HI:N`: N log-spaced values from LO to HI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpsRange {
    /// Smallest eps.
    pub lo: f64,
    /// Largest eps.
    pub hi: f64,
    /// Number of values.
    pub n: usize,
}

/// Most eps values a sweep accepts.
const MAX_POINTS: usize = 2000;

impl FromStr for EpsRange {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let parts: Vec<&str> = s.split(':').collect();
        let [lo, hi, n] = parts[..] else {
            return Err(format!("expected LO:HI:N, e.g. 1e-4:1:25 (got `{s}`)"));
        };
        let num = |x: &str, what: &str| {
            x.trim().parse::<f64>().map_err(|_| {
                format!("{what} `{x}` is not a number (expected LO:HI:N, e.g. 1e-4:1:25)")
            })
        };
        let (lo, hi) = (num(lo, "LO")?, num(hi, "HI")?);
        let n: usize = n.trim().parse().map_err(|_| {
            format!("N `{n}` is not a whole number (expected LO:HI:N, e.g. 1e-4:1:25)")
        })?;
        if !(lo.is_finite() && hi.is_finite()) || lo <= 0.0 || hi <= 0.0 {
            return Err(format!(
                "LO and HI must be finite and > 0 for log spacing (got {lo}:{hi})"
            ));
        }
        if hi < lo {
            return Err(format!("HI must be >= LO (got {lo}:{hi})"));
        }
        if n == 0 || n > MAX_POINTS || (n == 1 && hi != lo) {
            return Err(format!(
                "N must be in 2..={MAX_POINTS} (or 1 with LO = HI) (got {n})"
            ));
        }
        Ok(EpsRange { lo, hi, n })
    }
}

impl EpsRange {
    /// The values, increasing.
    pub fn values(&self) -> Vec<f64> {
        if self.n == 1 {
            return vec![self.lo];
        }
        let (a, b) = (self.lo.log10(), self.hi.log10());
        (0..self.n)
            .map(|k| {
                if k == self.n - 1 {
                    self.hi
                } else if k == 0 {
                    self.lo
                } else {
                    // 12 significant digits, so decades land on round numbers.
                    let v = 10f64.powf(a + (b - a) * k as f64 / (self.n - 1) as f64);
                    format!("{v:.11e}").parse().unwrap_or(v)
                }
            })
            .collect()
    }
}

/// `refspread sweep`.
#[derive(Debug, Clone, Args)]
#[command(
    about = "First-order accuracy of eps z over a range of eps (Figures 5.12, 5.16, 5.20, 5.24): CSV + PNG",
    long_about = "For N log-spaced eps values simulates the plant from x(t0) = alpha(t0) + eps * \
direction (event-based, tolerance 1e-10), open or closed loop, and compares at t = 0.8, 1.2, \
1.8, 3.0 s the mode-matched error |x - alphabar| (3.16) with the first-order prediction \
|eps z| of the positive homogenization (4.31) (z is computed once: it does not depend on \
eps). Writes DIR/sweep.csv (one row per eps and time) and DIR/sweep.png: (a) solid \
|x - alphabar| and dashed |eps z| against eps, log-log, beige/red/magenta/blue for the four \
times as in the thesis (Figure 5.12: case1 open loop; 5.16 and 5.20(a): case2 open loop; \
5.20(b): case2 closed loop; 5.24(a)/(b): case3 open/closed loop); (b) the relative \
first-order error |e_R - eps z| / |eps z|, where the breakdown is visible. Prints the eps at \
which the relative error at each time first exceeds 10% (the thesis reads about 0.15 for \
case1 open loop, 0.002 for case2 open loop, 0.3 for case2 closed loop).\n\n\
Runs in parallel on at most 2 threads, with a progress bar on stderr when it is a terminal. \
Points where the plant left the validity domain are marked invalid in the CSV, with the \
reason, and left out of the plot; --ignore-domain treats the plank as unbounded (as the \
thesis's simulations did), which case2 open loop needs for every eps >= 1e-4.",
    after_help = "Examples:\n  \
refspread sweep --case case1 --eps-range 1e-4:1:25 --out out/sweep-case1-open\n  \
refspread sweep --case case2 --eps-range 1e-5:1:25 --ignore-domain --out out/sweep-case2-open\n  \
refspread sweep --case case2 --loop closed --eps-range 1e-3:1:19 --out out/sweep-case2-closed"
)]
pub struct SweepCmd {
    #[command(flatten)]
    scenario: ScenarioArg,
    /// Perturbation direction of Section 5.2.
    #[arg(long, value_enum)]
    case: CaseArg,
    /// N log-spaced eps values from LO to HI, e.g. 1e-4:1:25.
    #[arg(long, value_name = "LO:HI:N")]
    eps_range: EpsRange,
    /// open: feedforward only; closed: RS feedback (3.15)-(3.19); the local model matches.
    #[arg(
        long = "loop",
        value_enum,
        default_value = "open",
        value_name = "open|closed"
    )]
    loop_: LoopArg,
    /// Treat the plank as unbounded (no validity-domain stop).
    #[arg(long)]
    ignore_domain: bool,
    /// Sample times [s], comma separated (default 0.8,1.2,1.8,3.0).
    #[arg(long, value_delimiter = ',', value_name = "T,T,...")]
    times: Option<Vec<f64>>,
    /// Output directory for sweep.csv and sweep.png.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
}

/// One (eps, t) point.
#[derive(Debug, Clone)]
pub struct Point {
    /// Perturbation size.
    pub eps: f64,
    /// Sample time [s].
    pub t: f64,
    /// `Err` when the plant had stopped before `t` (the reason).
    pub value: Result<Values, String>,
}

/// What the plant and the local model give at one (eps, t).
#[derive(Debug, Clone)]
pub struct Values {
    /// `|x - alphabar|` (mode-matched, 3.16).
    pub e_r: f64,
    /// `|eps z|`.
    pub eps_z: f64,
    /// `|e_R - eps z|`.
    pub pred: f64,
    /// Plant mode (its label, guard 1 rightmost).
    pub mode: String,
    /// Inside the unspecified modes.
    pub unspecified: bool,
}

impl Values {
    /// The relative first-order error `|e_R - eps z| / |eps z|`.
    pub fn rel(&self) -> f64 {
        if self.eps_z > 0.0 {
            self.pred / self.eps_z
        } else {
            f64::NAN
        }
    }
}

/// The relative error above which first-order accuracy is said to break down.
pub const BREAKDOWN: f64 = 0.1;

/// The sweep on the scenario's prepared system.
struct Sweep<'a>(&'a SweepCmd);

impl SetupVisitor for Sweep<'_> {
    type Output = Result<(), CliError>;
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
        setup: Setup<Y, NQ, NX, NC, NU>,
    ) -> Self::Output
    where
        Y: System<NQ, NX, NC, NU>,
    {
        self.0.sweep(&setup)
    }
}

impl SweepCmd {
    /// Run the command.
    pub fn run(&self) -> Result<(), CliError> {
        let scenario = load_system_scenario(&self.scenario.scenario, Some(self.case))?;
        prepare(&scenario, Sweep(self))?
    }

    fn sweep<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        &self,
        setup: &Setup<Y, NQ, NX, NC, NU>,
    ) -> Result<(), CliError>
    where
        Y: System<NQ, NX, NC, NU>,
    {
        let (t0, tf) = (setup.reference.t0, setup.reference.tf);
        let times = match &self.times {
            Some(t) => check_times(t, t0, tf)?,
            None => default_times(t0, tf),
        };
        if times.is_empty() {
            return Err(CliError::bad(format!(
                "no sample time inside the horizon ({t0}, {tf}]; pass --times"
            )));
        }
        ensure_dir(&self.out)?;
        let closed = self.loop_ == LoopArg::Closed;
        let traj = local_trajectory(setup, closed)?;
        let eps_values = self.eps_range.values();

        let bar = if std::io::stderr().is_terminal() {
            let b = ProgressBar::new(eps_values.len() as u64);
            if let Ok(style) = ProgressStyle::with_template(
                "{prefix} [{bar:40}] {pos}/{len} eps  {elapsed_precise} (eta {eta})",
            ) {
                b.set_style(style.progress_chars("=> "));
            }
            b.set_prefix("sweep");
            b
        } else {
            ProgressBar::hidden()
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .map_err(|e| CliError::internal(format!("cannot start worker threads: {e}")))?;
        let rows = pool.install(|| {
            compute(
                setup,
                &traj,
                self.loop_,
                &eps_values,
                &times,
                !self.ignore_domain,
                &bar,
            )
        });
        bar.finish_and_clear();

        let csv_path = self.out.join("sweep.csv");
        write_csv(&csv_path, &rows)?;

        let png_path = self.out.join("sweep.png");
        self.plot(&rows, &times).save_png(&png_path)?;

        let breakdown = breakdown(&rows, &times);
        let invalid = rows.iter().flatten().filter(|p| p.value.is_err()).count();
        let first_reason = rows
            .iter()
            .flatten()
            .find_map(|p| p.value.as_ref().err().map(|r| (p.eps, r.clone())));
        if self.json {
            return print_json(&json!({
                "scenario": Y::name(&setup.scenario),
                "system": Y::ID.name(),
                "case": case_name(self.case),
                "loop": self.loop_.as_str(),
                "ignore_domain": self.ignore_domain,
                "eps": eps_values.iter().map(|&e| num(e)).collect::<Vec<_>>(),
                "times": times,
                "breakdown_eps": breakdown.iter().map(|(t, e)| json!({"t": t, "eps": e.map(num)})).collect::<Vec<_>>(),
                "invalid_points": invalid,
                "csv": csv_path.display().to_string(),
                "png": png_path.display().to_string(),
            }));
        }
        println!(
            "sweep: scenario `{}`, {}{}, {} loop, {} eps values in [{}, {}]{}",
            Y::name(&setup.scenario),
            case_name(self.case),
            self.case
                .plank_block()
                .map_or(String::new(), |c| format!(" {}", c.source())),
            self.loop_.as_str(),
            eps_values.len(),
            self.eps_range.lo,
            self.eps_range.hi,
            if self.ignore_domain {
                ", plank unbounded (--ignore-domain)"
            } else {
                ""
            }
        );
        let table_rows: Vec<Vec<String>> = breakdown
            .iter()
            .map(|(t, e)| {
                vec![
                    format!("{t}"),
                    e.map_or(format!("> {} (not reached)", g(self.eps_range.hi)), g),
                ]
            })
            .collect();
        println!("first eps at which |e_R - eps z| / |eps z| exceeds 10%:");
        print!("{}", table(&["t [s]", "breakdown eps"], &table_rows));
        if invalid > 0 {
            println!(
                "{invalid} of {} points invalid (the run stopped before that time; marked in the CSV, left out of the plot){}",
                rows.len() * times.len(),
                first_reason.map_or(String::new(), |(e, r)| format!(
                    "; first at eps = {}: {r}",
                    g(e)
                ))
            );
        }
        println!("wrote {} and {}", csv_path.display(), png_path.display());
        Ok(())
    }

    fn plot(&self, rows: &[Vec<Point>], times: &[f64]) -> Figure {
        let figure = match (self.case, self.loop_) {
            (CaseArg::Case1, LoopArg::Open) => "cf. Figure 5.12",
            (CaseArg::Case2, LoopArg::Open) => "cf. Figures 5.16, 5.20(a)",
            (CaseArg::Case2, LoopArg::Closed) => "cf. Figure 5.20(b)",
            (CaseArg::Case3, LoopArg::Open) => "cf. Figure 5.24(a)",
            (CaseArg::Case3, LoopArg::Closed) => "cf. Figure 5.24(b)",
            (CaseArg::Case1, LoopArg::Closed) => "closed loop",
            (_, l) => l.as_str(),
        };
        let title = format!(
            "{} {} loop: |x - ᾱ| (solid) vs |ε z| (dashed), {}",
            case_name(self.case),
            self.loop_.as_str(),
            figure
        );
        let mut fig = Figure::new(&title, 1, 2).size(1400, 600);
        norm_panel(
            fig.panel_mut(0, 0)
                .title("(a) error and first-order prediction"),
            rows,
            times,
        );
        rel_panel(
            fig.panel_mut(0, 1)
                .title("(b) relative first-order error |e_R - ε z| / |ε z|"),
            rows,
            times,
            (self.eps_range.lo, self.eps_range.hi),
        );
        fig
    }
}

/// Simulate every eps (in parallel on the current rayon pool) and compare
/// with the local model trajectory `traj` at `times`. `bar` ticks once per eps.
pub fn compute<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
    traj: &LocalTrajectory<NX>,
    loop_: LoopArg,
    eps_values: &[f64],
    times: &[f64],
    check_domain: bool,
    bar: &ProgressBar,
) -> Vec<Vec<Point>>
where
    Y: System<NQ, NX, NC, NU>,
{
    eps_values
        .par_iter()
        .map(|&eps| {
            let pts = match initial_state(setup, eps) {
                Err(e) => times
                    .iter()
                    .map(|&t| Point {
                        eps,
                        t,
                        value: Err(e.to_string()),
                    })
                    .collect(),
                Ok(x0) => {
                    let mut sim = EventSimulator::new(
                        setup.model.clone(),
                        sim_options(check_domain, SWEEP_SIMULTANEITY),
                    );
                    let mut law = law(setup, loop_);
                    let ep = run_episode(&mut sim, &setup.reference, &mut law, &x0, times);
                    let reason = ep.stopped.as_ref().map(|e| sim_error(e).to_string());
                    times
                        .iter()
                        .map(|&t| {
                            let value = match ep.samples.iter().find(|s| s.t == t) {
                                Some(s) => {
                                    let ez = eps_z(traj, s.key, t, eps);
                                    Ok(Values {
                                        e_r: s.e_r.norm(),
                                        eps_z: ez.norm(),
                                        pred: (s.e_r - ez).norm(),
                                        mode: s.mode.label(NC),
                                        unspecified: s.unspecified,
                                    })
                                }
                                None => Err(reason.clone().unwrap_or_else(|| "no sample".into())),
                            };
                            Point { eps, t, value }
                        })
                        .collect()
                }
            };
            bar.inc(1);
            pts
        })
        .collect()
}

/// One CSV row per (eps, t); invalid points carry the reason.
pub fn write_csv(path: &std::path::Path, rows: &[Vec<Point>]) -> Result<(), CliError> {
    let mut csv = Csv::create(
        path,
        &[
            "eps",
            "t",
            "valid",
            "abs_x_minus_alphabar",
            "abs_eps_z",
            "abs_e_R_minus_eps_z",
            "rel_err",
            "mode",
            "unspecified",
            "reason",
        ],
    )?;
    for p in rows.iter().flatten() {
        let row = match &p.value {
            Ok(v) => vec![
                f(p.eps),
                f(p.t),
                "1".into(),
                f(v.e_r),
                f(v.eps_z),
                f(v.pred),
                f(v.rel()),
                v.mode.clone(),
                if v.unspecified { "1" } else { "0" }.into(),
                String::new(),
            ],
            Err(reason) => vec![
                f(p.eps),
                f(p.t),
                "0".into(),
                "nan".into(),
                "nan".into(),
                "nan".into(),
                "nan".into(),
                String::new(),
                String::new(),
                reason.clone(),
            ],
        };
        csv.row(&row)?;
    }
    csv.finish()
}

/// Per time: the first eps (increasing) whose valid relative error exceeds [`BREAKDOWN`].
pub fn breakdown(rows: &[Vec<Point>], times: &[f64]) -> Vec<(f64, Option<f64>)> {
    times
        .iter()
        .enumerate()
        .map(|(j, &t)| {
            let first = rows.iter().find_map(|r| match &r[j].value {
                Ok(v) if v.rel() > BREAKDOWN => Some(r[j].eps),
                _ => None,
            });
            (t, first)
        })
        .collect()
}

/// The thesis colour of sample time `t` (beige/red/magenta/blue for 0.8/1.2/1.8/3 s).
pub fn time_color(j: usize, t: f64) -> Color {
    THESIS_TIMES
        .iter()
        .position(|&x| x == t)
        .map_or(Color::THESIS[j % 4], |k| Color::THESIS[k])
}

/// The thesis's sweep panel: solid `|x - alphabar|`, dashed `|eps z|` against eps, log-log.
pub fn norm_panel(p: &mut Panel, rows: &[Vec<Point>], times: &[f64]) {
    p.x_label("ε")
        .y_label("norm")
        .x_scale(Scale::Log10)
        .y_scale(Scale::Log10);
    let mut all: Vec<(f64, f64)> = Vec::new();
    for (j, &t) in times.iter().enumerate() {
        let pts = |sel: fn(&Values) -> f64| -> Vec<(f64, f64)> {
            rows.iter()
                .filter_map(|r| r[j].value.as_ref().ok().map(|v| (r[j].eps, sel(v))))
                .collect()
        };
        let (solid, dashed) = (pts(|v| v.e_r), pts(|v| v.eps_z));
        all.extend(solid.iter().chain(&dashed));
        p.add(Series::new(
            format!("t = {t} s"),
            solid,
            Style::solid(time_color(j, t)).width(2),
        ));
        p.add(Series::new(
            "",
            dashed,
            Style::dashed(time_color(j, t)).width(2),
        ));
    }
    p.add(Series::new(
        "|x - ᾱ|",
        Vec::new(),
        Style::solid(Color::BLACK),
    ));
    p.add(Series::new(
        "|ε z|",
        Vec::new(),
        Style::dashed(Color::BLACK),
    ));
    if let Some((lo, hi)) = headroom(&all) {
        p.y_range(lo, hi);
    }
}

/// The relative first-order error against eps with the breakdown threshold.
pub fn rel_panel(p: &mut Panel, rows: &[Vec<Point>], times: &[f64], (lo, hi): (f64, f64)) {
    p.x_label("ε")
        .y_label("relative error")
        .x_scale(Scale::Log10)
        .y_scale(Scale::Log10);
    let mut all: Vec<(f64, f64)> = vec![(lo, BREAKDOWN)];
    for (j, &t) in times.iter().enumerate() {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter_map(|r| r[j].value.as_ref().ok().map(|v| (r[j].eps, v.rel())))
            .collect();
        all.extend(&pts);
        p.add(Series::new(
            format!("t = {t} s"),
            pts,
            Style::solid(time_color(j, t))
                .width(2)
                .marker(Marker::Circle),
        ));
    }
    p.add(Series::new(
        "10 %",
        vec![(lo, BREAKDOWN), (hi, BREAKDOWN)],
        Style::dotted(Color::GREY).width(2),
    ));
    if let Some((lo, hi)) = headroom(&all) {
        p.y_range(lo, hi);
    }
}

/// A log-scale y range with room above the data for the legend (upper right).
pub fn headroom(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let ys: Vec<f64> = points
        .iter()
        .map(|p| p.1)
        .filter(|y| y.is_finite() && *y > 0.0)
        .collect();
    let lo = ys.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = ys.iter().copied().fold(0.0, f64::max);
    if !(lo.is_finite() && hi > 0.0) {
        return None;
    }
    let (a, b) = (lo.log10(), hi.log10());
    let span = (b - a).max(1.0);
    Some((10f64.powf(a - 0.05 * span), 10f64.powf(b + 1.0 * span)))
}
