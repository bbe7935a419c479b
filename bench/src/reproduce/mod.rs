//! `refspread reproduce`: the figures of Chapter 5 (and F.10) regenerated as
//! PNG plus the CSV behind each, and `report.md` with the key numbers next
//! to the thesis's.
//!
//! How it works:
//! 1. The figures are grouped into tasks that share runs (e.g. Figures 5.17
//!    and 5.18 use the same closed-loop runs); `--only` selects figures, a
//!    task runs when one of its figures is selected and writes only those.
//! 2. Tasks run on a rayon pool of at most two threads (sweeps parallelize
//!    over eps inside the same pool); a progress bar counts finished tasks
//!    on stderr when it is a terminal.
//! 3. Every task returns report sections and rows of the key-number table;
//!    `report.md` lists them in figure order, with the wall time.

mod closed_loop;
mod data;
mod open_loop;
mod plots;
mod report;
mod sampled;
mod sweeps;
pub mod tripod;

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use refspread::plot::Figure;
use refspread::scenario::{Scenario, SystemScenario};
use serde_json::json;

use crate::common::ScenarioArg;
use crate::error::CliError;
use crate::output::{Csv, ensure_dir, print_json};

pub use report::{KeyRow, Section};

/// Every figure `reproduce` draws, in report order, with what it shows.
pub const FIGURES: [(&str, &str); 16] = [
    (
        "5.10",
        "|z_case1| open loop, correct vs incorrect jump gain",
    ),
    (
        "5.11",
        "|x_case1| vs |alpha + eps z|, eps = 0.01, open loop",
    ),
    (
        "5.12",
        "case1 open loop over eps (breakdown of first-order accuracy)",
    ),
    (
        "5.14",
        "|z_case2| open loop, correct vs incorrect jump gain",
    ),
    (
        "5.15",
        "|x_case2| vs |alpha + eps z|, eps = 0.0005, open loop",
    ),
    (
        "5.17",
        "case2 closed loop: |z| and |x - alphabar| for several contact gains",
    ),
    (
        "5.18",
        "case2 closed loop: |x - alphabar - eps z| for several contact gains",
    ),
    ("5.20", "case2 over eps, open and closed loop (K = 40)"),
    (
        "5.21",
        "case2 closed loop K = 40: |x| vs |alpha + eps z|, eps = 0.3 and 1",
    ),
    (
        "5.22",
        "case3 closed loop: |z| and |x - alphabar| for several contact gains",
    ),
    (
        "5.23",
        "case3 closed loop: |x - alphabar - eps z| for several contact gains",
    ),
    ("5.24", "case3 over eps, open and closed loop (K = 40)"),
    (
        "5.25",
        "case3 closed loop K = 40, eps = 1: states and errors",
    ),
    ("5.26", "case3, free and contact K = 40: (3.18) vs (3.19)"),
    (
        "F.10",
        "Euclidean error vs RS error, components, run of Figure 5.25",
    ),
    (
        "sampled",
        "sampled vs continuous control, case3 K = 40, eps = 1 (not a thesis figure)",
    ),
];

/// The contact gains K_p = K_d of Figures 5.17/5.18/5.22/5.23 (the thesis's
/// legend values are not in its text).
pub const CONTACT_GAINS: [f64; 5] = [40.0, 100.0, 200.0, 400.0, 1000.0];

/// `refspread reproduce`.
#[derive(Debug, Clone, Args)]
#[command(
    about = "Regenerate the figures of Chapter 5 (5.10-5.26, F.10) as PNG + CSV, and report.md with the numbers next to the thesis's",
    long_about = "Regenerates the thesis's Figures 5.10, 5.11, 5.14, 5.15, 5.17, 5.18, 5.20, 5.21, \
5.22, 5.23, 5.24, 5.25, 5.26 and the Euclidean-versus-RS error comparison of Figure F.10 (plus \
Figure 5.12, whose breakdown eps the report needs, and a sampled-versus-continuous control \
table), each as DIR/fig-<number>.png and the CSV behind it (DIR/fig-<number>.csv), and writes \
DIR/report.md: one section per figure with the key numbers (impact times, e_R at 1.8 s and \
3 s, the eps where first-order accuracy breaks down, the frozen feedback of (3.19), the \
Euclidean/RS peak ratio) next to the thesis's, and why they differ (ERRATA).\n\n\
Closed loop uses free-motion gain 0 and contact gains K_p = K_d in {40, 100, 200, 400, 1000} \
(Figures 5.17, 5.18, 5.22, 5.23; the thesis's legend values are not in its text). Where a run \
leaves the model's validity domain (the block slides off the plank), it is drawn up to the exit, \
which is marked, and an unbounded-plank variant (domain check off, as the thesis's own \
simulations) is written next to it as fig-<number>-unbounded-plank.png/.csv. Runs on at most \
two threads with a progress bar on stderr when it is a terminal; the wall time is in the report.\n\n\
With --scenario tripod (TRIPOD.md) it draws the tripod's figures instead (docs/tripod.md): \
tripod-z (|z| per case tcase1-3 with the selected and a wrong cone's jump gain), tripod-eps \
(|e_R| against |eps z| over eps per case), tripod-gains (closed-loop |e_R| of tcase1 for contact \
gains 40, 100, 200, 400) and tripod-timeline (the impact sequence of each case, simulated and \
as the cone predicts), each as fig-<id>.png and .csv, and report.md.",
    after_help = "Examples:\n  \
refspread reproduce --out out/chapter5\n  \
refspread reproduce --out out/quick --only 5.10,5.26\n  \
refspread reproduce --out out/rates --only sampled   # the sampled-vs-continuous table\n  \
refspread reproduce --scenario tripod --out out/tripod   # the tripod's four figures"
)]
pub struct ReproduceCmd {
    #[command(flatten)]
    scenario: ScenarioArg,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Only these figures, comma separated (e.g. 5.10,5.26,F.10,sampled); default all.
    #[arg(long, value_delimiter = ',', value_name = "FIG,...")]
    only: Option<Vec<String>>,
    /// Print a JSON summary (files, key numbers, wall time) instead of the text summary.
    #[arg(long)]
    json: bool,
}

/// What every task can use.
pub struct Ctx<'a> {
    /// The scenario the figures vary (gains, case, eps).
    pub base: &'a Scenario,
    /// Output directory.
    pub out: &'a Path,
    selected: &'a [&'static str],
}

impl Ctx<'_> {
    /// Whether figure `id` was selected.
    pub fn wants(&self, id: &str) -> bool {
        self.selected.contains(&id)
    }

    /// Write `fig` as `name`.png; returns the file name.
    pub fn png(&self, fig: &Figure, name: &str) -> Result<String, CliError> {
        let file = format!("{name}.png");
        fig.save_png(&self.out.join(&file))?;
        Ok(file)
    }

    /// Write a CSV `name`.csv; returns the file name.
    pub fn csv(
        &self,
        name: &str,
        header: &[&str],
        rows: impl IntoIterator<Item = Vec<String>>,
    ) -> Result<String, CliError> {
        let file = format!("{name}.csv");
        let mut csv = Csv::create(&self.out.join(&file), header)?;
        for r in rows {
            csv.row(&r)?;
        }
        csv.finish()?;
        Ok(file)
    }
}

/// What a task produced.
#[derive(Default)]
pub struct Output {
    /// Report sections.
    pub sections: Vec<Section>,
    /// Rows of the key-number table.
    pub keys: Vec<KeyRow>,
}

type Task = fn(&Ctx<'_>) -> Result<Output, CliError>;

/// Tasks, longest first, with the figures each one draws.
const TASKS: [(&[&str], Task); 11] = [
    (&["sampled"], sampled::sampled),
    (&["5.17", "5.18"], closed_loop::gains_case2),
    (&["5.22", "5.23"], closed_loop::gains_case3),
    (&["5.26"], closed_loop::strategies),
    (&["5.20"], sweeps::fig_5_20),
    (&["5.24"], sweeps::fig_5_24),
    (&["5.12"], sweeps::fig_5_12),
    (&["5.21"], closed_loop::fig_5_21),
    (&["5.25", "F.10"], closed_loop::case3_k40),
    (&["5.10", "5.11"], open_loop::case1),
    (&["5.14", "5.15"], open_loop::case2),
];

/// Normalize a figure name (`5.10`, `fig-5.10`, `Figure 5.10`, `f.10`)
/// against `figures`.
fn figure_id(s: &str, figures: &[&'static str]) -> Option<&'static str> {
    let t = s.trim().to_ascii_lowercase();
    let t = t
        .strip_prefix("figure")
        .or_else(|| t.strip_prefix("fig-"))
        .or_else(|| t.strip_prefix("fig"))
        .unwrap_or(&t)
        .trim();
    figures
        .iter()
        .copied()
        .find(|id| id.eq_ignore_ascii_case(t))
}

impl ReproduceCmd {
    /// Run the command.
    pub fn run(&self) -> Result<(), CliError> {
        let start = Instant::now();
        let scenario = SystemScenario::load(&self.scenario.scenario)?;
        let figures: Vec<&'static str> = match &scenario {
            SystemScenario::PlankBlock(_) => FIGURES.iter().map(|(id, _)| *id).collect(),
            SystemScenario::Tripod(_) => tripod::ids(),
        };
        let selected: Vec<&'static str> = match &self.only {
            None => figures.clone(),
            Some(list) => {
                let mut v = Vec::new();
                for s in list.iter().filter(|s| !s.trim().is_empty()) {
                    let id = figure_id(s, &figures).ok_or_else(|| {
                        CliError::bad(format!(
                            "--only: unknown figure `{s}` for scenario `{}`; choose from {}",
                            scenario.name(),
                            figures.join(", ")
                        ))
                    })?;
                    if !v.contains(&id) {
                        v.push(id);
                    }
                }
                if v.is_empty() {
                    return Err(CliError::bad("--only: no figure given"));
                }
                v
            }
        };
        ensure_dir(&self.out)?;
        let base = match scenario {
            SystemScenario::Tripod(t) => {
                return tripod::run(&t, &self.out, &selected, self.json, &self.command_line());
            }
            other => other.into_plank_block(&self.scenario.scenario)?,
        };
        let ctx = Ctx {
            base: &base,
            out: &self.out,
            selected: &selected,
        };
        let tasks: Vec<&(&[&str], Task)> = TASKS
            .iter()
            .filter(|(ids, _)| ids.iter().any(|id| selected.contains(id)))
            .collect();
        let bar = if std::io::stderr().is_terminal() && !self.json {
            let b = ProgressBar::new(tasks.len() as u64);
            if let Ok(style) = ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} figure groups  {elapsed_precise}  {msg}",
            ) {
                b.set_style(style.progress_chars("=> "));
            }
            b.set_prefix("reproduce");
            b
        } else {
            ProgressBar::hidden()
        };
        let threads = 2;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| CliError::internal(format!("cannot start worker threads: {e}")))?;
        let results: Vec<Result<Output, CliError>> = pool.install(|| {
            tasks
                .par_iter()
                .map(|(ids, task)| {
                    let r = task(&ctx);
                    bar.set_message(format!("done: {}", ids.join(", ")));
                    bar.inc(1);
                    r
                })
                .collect()
        });
        bar.finish_and_clear();
        let mut out = Output::default();
        for r in results {
            let o = r?;
            out.sections.extend(o.sections);
            out.keys.extend(o.keys);
        }
        let order = |id: &str| FIGURES.iter().position(|(f, _)| *f == id).unwrap_or(99);
        out.sections.sort_by_key(|s| order(s.id));
        out.keys.sort_by_key(|k| (order(k.figure), k.order));
        let wall = start.elapsed().as_secs_f64();
        let report_path = self.out.join("report.md");
        let text = report::render(&base, &selected, &out, wall, threads, &self.command_line());
        std::fs::write(&report_path, text).map_err(|e| crate::error::io_error(&report_path, &e))?;
        let files: Vec<String> = out
            .sections
            .iter()
            .flat_map(|s| s.files.iter().cloned())
            .collect();
        if self.json {
            return print_json(&json!({
                "out": self.out.display().to_string(),
                "figures": selected,
                "files": files,
                "report": report_path.display().to_string(),
                "wall_time_s": wall,
                "threads": threads,
                "key_numbers": out.keys.iter().map(|k| json!({
                    "figure": k.figure,
                    "quantity": k.quantity,
                    "ours": k.ours,
                    "thesis": k.thesis,
                })).collect::<Vec<_>>(),
            }));
        }
        println!(
            "reproduce: {} figures, {} files in {} ({wall:.1} s wall time on {threads} threads)",
            selected.len(),
            files.len() + 1,
            self.out.display()
        );
        print!("{}", report::key_table_text(&out.keys));
        println!("wrote {}", report_path.display());
        Ok(())
    }

    fn command_line(&self) -> String {
        let mut s = String::from("refspread reproduce");
        if self.scenario.scenario != "thesis" {
            s.push_str(&format!(" --scenario {}", self.scenario.scenario));
        }
        s.push_str(&format!(" --out {}", self.out.display()));
        if let Some(o) = &self.only {
            s.push_str(&format!(" --only {}", o.join(",")));
        }
        s
    }
}
