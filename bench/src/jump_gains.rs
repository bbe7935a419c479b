//! `refspread jump-gains`: the constant jump gains of the positive
//! homogenization (4.46), (4.49), (B.25), the a-vectors (4.39) and the jump
//! shaping condition (4.41)/(5.21)-(5.26), and the comparison with (E.5)/(E.6).
//! Generic in the system: the plank-block's two guards and the tripod's three.

use clap::Args;
use nalgebra::SVector;
use refspread::homogenization::{EventGains, Selection};
use refspread::hybrid::Mode;
use refspread::model::MechanicalSystem;
use refspread::scenario::SystemScenario;
use refspread::system::{Setup, SetupVisitor, System, prepare};
use refspread::thesis::{Agreement, GainComparison, compare_jump_gains};
use serde_json::{Map, Value, json};

use crate::common::{LOCAL_TOL, ScenarioArg};
use crate::error::CliError;
use crate::output::{fixed, mat_json, num, print_json, vec_json, vec_text};

/// `refspread jump-gains`.
#[derive(Debug, Clone, Args)]
#[command(
    about = "Jump gains of the positive homogenization (4.49), a-vectors (4.39), shaping (5.26); --compare-thesis for (E.5)/(E.6)",
    long_about = "Computes the jump gains of the nominal simultaneous impact 11<-00 at tau: one \
8x8 sequence gain G = G_2 G_1 (4.49) per mode sequence (11<-01<-00: left corner C_L first, \
(E.5); 11<-10<-00: right corner C_R first, (E.6)), each the product of individual gains \
(4.46)/(B.25); the a-vectors a = -D1 gamma / gamma_dot (4.39) of the first events 01<-00 \
and 10<-00 (and of the second events), which predict the event time shift eps a^T z; and the \
jump shaping vector a^{01<-00} - a^{10<-00} of the first-event condition \
(a^{01<-00} - a^{10<-00})^T z(tau-) <= 0 => sequence 11<-01<-00 (5.21); (5.26) reduces it to \
-0.2 z_theta <= 0.\n\n\
With --scenario tripod (TRIPOD.md, three feet): all 3! = 6 sequence gains (14x14), the 12 \
a-vectors (keys such as \"001<-000\"), and the shaping conditions (4.41) of every sequence: \
iterated over the steps, each sequence's cone is {z : n^T z <= 0} for its c(c-1)/2 = 3 normals \
(`shaping`). Every system's report also gives the cone of the scenario's perturbation \
(`selection`: the open-loop local model's z(tau-) from z(t0) = perturbation.direction, the \
sequence selected by (4.41) and its margin, the gap between the first and the second a^T z).\n\n\
--compare-thesis prints all 128 entries of (E.5) and (E.6) next to the computed ones as a \
markdown table with a verdict: match (to the printed digits), typo (ERRATA: (E.6) entry (4,2) \
is +0.2736), depends on unstated contact-phase accelerations (ERRATA: entries (5,2), (8,2), \
(5,3), (8,3) depend on the reference's accelerations at tau+, which Table 5.3 sets to 0), or \
mismatch.",
    after_help = "Examples:\n  refspread jump-gains\n  refspread jump-gains --json\n  refspread jump-gains --compare-thesis > comparison.md\n  refspread jump-gains --scenario tripod --json"
)]
pub struct JumpGainsCmd {
    #[command(flatten)]
    scenario: ScenarioArg,
    /// Print one JSON object: tau, sequences [{modes, G}], a, shaping, selection (and comparison).
    #[arg(long)]
    json: bool,
    /// Compare every entry with the printed (E.5)/(E.6) (markdown table; thesis scenario).
    #[arg(long)]
    compare_thesis: bool,
}

fn verdict(a: Agreement) -> &'static str {
    match a {
        Agreement::Match => "match",
        Agreement::Typo => "typo (ERRATA)",
        Agreement::UnstatedChoice => "depends on unstated contact-phase accelerations (ERRATA)",
        Agreement::Mismatch => "mismatch",
    }
}

/// The number of guards of an event and the label of a mode with them.
fn label<const NX: usize>(jg: &EventGains<NX>, m: Mode) -> String {
    m.label(jg.guards)
}

/// The report of any system: sequences, a-vectors, shaping, selection.
struct Report<'a> {
    cmd: &'a JumpGainsCmd,
    name: &'a str,
}

impl SetupVisitor for Report<'_> {
    type Output = Result<(), CliError>;
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
        setup: Setup<Y, NQ, NX, NC, NU>,
    ) -> Self::Output
    where
        Y: System<NQ, NX, NC, NU>,
    {
        if self.cmd.json {
            return print_json(&report_json(self.name, &setup)?);
        }
        print_text(self.name, &setup)
    }
}

/// The selection of the scenario's perturbation direction: the open-loop
/// local model's `z(tau-)` and the cone it falls in.
fn selection<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
) -> Result<(SVector<f64, NX>, Selection), CliError>
where
    Y: System<NQ, NX, NC, NU>,
{
    let (direction, _) = setup.perturbation();
    let traj = setup
        .local_model(false)
        .simulate(&SVector::from(direction), LOCAL_TOL)?;
    let (z_pre, _, sel) = traj.jumps[0];
    Ok((z_pre, sel))
}

/// The JSON object of the report.
fn report_json<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    name: &str,
    setup: &Setup<Y, NQ, NX, NC, NU>,
) -> Result<Value, CliError>
where
    Y: System<NQ, NX, NC, NU>,
{
    let jg = &setup.jump_gains;
    let sequences: Vec<Value> = jg
        .sequences
        .iter()
        .map(|s| {
            json!({
                "modes": s.sequence.labels(NC),
                "notation": s.sequence.notation(NC),
                "G": mat_json(&s.gain),
            })
        })
        .collect();
    let mut a = Map::new();
    for ig in &jg.individual {
        a.insert(
            format!("{}<-{}", label(jg, ig.to), label(jg, ig.from)),
            vec_json(&ig.a),
        );
    }
    let cones: Vec<Value> = jg
        .shaping_cones()
        .iter()
        .map(|c| {
            let s = &jg.sequences[c.sequence].sequence;
            json!({
                "modes": s.labels(NC),
                "notation": s.notation(NC),
                "normals": c.normals.iter().map(vec_json).collect::<Vec<_>>(),
            })
        })
        .collect();
    let (z_pre, sel) = selection(setup)?;
    let chosen = &jg.sequences[sel.sequence].sequence;
    Ok(json!({
        "scenario": name,
        "system": Y::ID.name(),
        "tau": num(jg.tau),
        "sequences": sequences,
        "a": a,
        // Two guards: the one shaping vector of (4.42)/(5.21); more: every sequence's cone.
        "shaping": jg.shaping().map_or(Value::Array(cones), |v| vec_json(&v)),
        "selection": {
            "z_pre": vec_json(&z_pre),
            "modes": chosen.labels(NC),
            "notation": chosen.notation(NC),
            "margin": num(sel.margin),
            "min_margin": num(sel.min_margin),
            "tie": sel.tie,
            "first_shift": num(sel.first_shift),
            "completion_shift": num(sel.completion_shift),
        },
    }))
}

/// The plain-text report.
fn print_text<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    name: &str,
    setup: &Setup<Y, NQ, NX, NC, NU>,
) -> Result<(), CliError>
where
    Y: System<NQ, NX, NC, NU>,
{
    let jg = &setup.jump_gains;
    println!(
        "Jump gains of the nominal event {}<-{} at tau = {} s (scenario `{name}`)",
        label(jg, jg.after),
        label(jg, jg.before),
        jg.tau,
    );
    let names = setup.model.system.coordinate_names();
    println!("state order: ({}) and their rates", names.join(", "));
    for s in &jg.sequences {
        println!();
        println!("G of {} (4.49):", s.sequence.notation(NC));
        for r in 0..NX {
            let row: Vec<String> = (0..NX)
                .map(|c| format!("{:>9}", fixed(s.gain[(r, c)], 4)))
                .collect();
            println!("  {}", row.join(" "));
        }
    }
    println!();
    println!("a-vectors (4.39), event time shift = eps a^T z:");
    for ig in &jg.individual {
        println!(
            "  a^{{{}<-{}}} = {}",
            label(jg, ig.to),
            label(jg, ig.from),
            vec_text(&ig.a, 4)
        );
    }
    println!();
    match jg.shaping() {
        Some(v) => {
            println!(
                "jump shaping (5.21): ({})^T z(tau-) <= 0 selects {}",
                vec_text(&v, 4).trim_matches(['(', ')']),
                jg.sequences[0].sequence.notation(NC)
            );
            println!("  the thesis's (5.26): (0, 0, -0.2, 0, 0, 0, 0, 0), i.e. -0.2 z_theta <= 0");
        }
        None => {
            println!(
                "jump shaping (4.41), sequence by sequence: selected when n^T z(tau-) <= 0 for every n"
            );
            for c in jg.shaping_cones() {
                println!("  {}:", jg.sequences[c.sequence].sequence.notation(NC));
                for n in &c.normals {
                    println!("    n = {}", vec_text(n, 4));
                }
            }
        }
    }
    let (_, sel) = selection(setup)?;
    println!();
    println!(
        "the scenario's perturbation selects {} (margin {:.3e} s per unit eps, tightest step {:.3e}; first event at tau {:+.4} eps s)",
        jg.sequences[sel.sequence].sequence.notation(NC),
        sel.margin,
        sel.min_margin,
        sel.first_shift
    );
    Ok(())
}

impl JumpGainsCmd {
    /// Run the command.
    pub fn run(&self) -> Result<(), CliError> {
        let origin = &self.scenario.scenario;
        let scenario = SystemScenario::load(origin)?;
        if !self.compare_thesis {
            return prepare(
                &scenario,
                Report {
                    cmd: self,
                    name: scenario.name(),
                },
            )?;
        }
        let scenario = scenario.into_plank_block(origin)?;
        let setup = crate::common::prepare(&scenario)?;
        let jg = &setup.jump_gains;
        let find = |labels: [&str; 3]| {
            jg.sequences
                .iter()
                .find(|s| s.sequence.labels(2) == labels)
                .map(|s| s.gain)
        };
        let rows = match (find(["00", "01", "11"]), find(["00", "10", "11"])) {
            (Some(l), Some(r)) => compare_jump_gains(&l, &r),
            _ => {
                return Err(CliError::bad(
                    "--compare-thesis needs the thesis's nominal event 11<-00 with both corners",
                ));
            }
        };
        if self.json {
            let mut obj = report_json(&scenario.name, &setup)?;
            obj["comparison"] = comparison_json(&rows);
            return print_json(&obj);
        }
        print_comparison(&rows);
        Ok(())
    }
}

fn comparison_json(rows: &[GainComparison]) -> Value {
    rows.iter()
        .map(|r| {
            json!({
                "matrix": r.matrix, "row": r.row, "col": r.col,
                "printed": r.printed, "computed": num(r.computed),
                "difference": num(r.difference), "verdict": verdict(r.agreement),
            })
        })
        .collect::<Vec<_>>()
        .into()
}

fn print_comparison(rows: &[GainComparison]) {
    println!("| matrix | row | col | printed | computed | difference | verdict |");
    println!("|---|---:|---:|---:|---:|---:|---|");
    for r in rows {
        println!(
            "| ({}) | {} | {} | {} | {} | {} | {} |",
            r.matrix,
            r.row,
            r.col,
            r.printed,
            fixed(r.computed, 4),
            signed(r.difference),
            verdict(r.agreement)
        );
    }
    let count = |a: Agreement| rows.iter().filter(|r| r.agreement == a).count();
    println!();
    println!(
        "{} entries: {} match, {} typo (ERRATA), {} depend on unstated contact-phase accelerations (ERRATA), {} mismatch",
        rows.len(),
        count(Agreement::Match),
        count(Agreement::Typo),
        count(Agreement::UnstatedChoice),
        count(Agreement::Mismatch)
    );
}

/// `+0.1234` / `-0.1234` / `0.0000`.
fn signed(x: f64) -> String {
    let s = fixed(x, 4);
    if s.starts_with('-') || s.chars().all(|c| c == '0' || c == '.') {
        s
    } else {
        format!("+{s}")
    }
}
