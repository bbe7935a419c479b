//! `refspread jump-gains`: the constant jump gains of the positive
//! homogenization (4.46), (4.49), (B.25), the a-vectors (4.39) and the jump
//! shaping condition (4.41)/(5.21)-(5.26), and the comparison with (E.5)/(E.6).

use clap::Args;
use refspread::thesis::{Agreement, GainComparison, compare_jump_gains};
use serde_json::{Map, Value, json};

use crate::common::{ScenarioArg, label, load_scenario, prepare};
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
--compare-thesis prints all 128 entries of (E.5) and (E.6) next to the computed ones as a \
markdown table with a verdict: match (to the printed digits), typo (ERRATA: (E.6) entry (4,2) \
is +0.2736), depends on unstated contact-phase accelerations (ERRATA: entries (5,2), (8,2), \
(5,3), (8,3) depend on the reference's accelerations at tau+, which Table 5.3 sets to 0), or \
mismatch.",
    after_help = "Examples:\n  refspread jump-gains\n  refspread jump-gains --json\n  refspread jump-gains --compare-thesis > comparison.md"
)]
pub struct JumpGainsCmd {
    #[command(flatten)]
    scenario: ScenarioArg,
    /// Print one JSON object: tau, sequences [{modes, G}], a, shaping (and comparison).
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

impl JumpGainsCmd {
    /// Run the command.
    pub fn run(&self) -> Result<(), CliError> {
        let scenario = load_scenario(&self.scenario.scenario, None)?;
        let setup = prepare(&scenario)?;
        let jg = &setup.jump_gains;
        let find = |labels: [&str; 3]| {
            jg.sequences
                .iter()
                .find(|s| s.sequence.labels(2) == labels)
                .map(|s| s.gain)
        };
        let comparison: Option<Vec<GainComparison>> = if self.compare_thesis {
            match (find(["00", "01", "11"]), find(["00", "10", "11"])) {
                (Some(l), Some(r)) => Some(compare_jump_gains(&l, &r)),
                _ => {
                    return Err(CliError::bad(
                        "--compare-thesis needs the thesis's nominal event 11<-00 with both corners",
                    ));
                }
            }
        } else {
            None
        };
        let shaping = jg.shaping();
        if self.json {
            let sequences: Vec<Value> = jg
                .sequences
                .iter()
                .map(|s| {
                    json!({
                        "modes": s.sequence.labels(2),
                        "notation": s.sequence.notation(2),
                        "G": mat_json(&s.gain),
                    })
                })
                .collect();
            let mut a = Map::new();
            for ig in &jg.individual {
                a.insert(
                    format!("{}<-{}", label(ig.to), label(ig.from)),
                    vec_json(&ig.a),
                );
            }
            let mut obj = json!({
                "scenario": scenario.name,
                "tau": num(jg.tau),
                "sequences": sequences,
                "a": a,
                "shaping": shaping.map_or(Value::Null, |v| vec_json(&v)),
            });
            if let Some(rows) = &comparison {
                obj["comparison"] = rows
                    .iter()
                    .map(|r| {
                        json!({
                            "matrix": r.matrix, "row": r.row, "col": r.col,
                            "printed": r.printed, "computed": num(r.computed),
                            "difference": num(r.difference), "verdict": verdict(r.agreement),
                        })
                    })
                    .collect::<Vec<_>>()
                    .into();
            }
            return print_json(&obj);
        }
        if let Some(rows) = &comparison {
            print_comparison(rows);
            return Ok(());
        }
        println!(
            "Jump gains of the nominal event {}<-{} at tau = {} s (scenario `{}`)",
            label(jg.after),
            label(jg.before),
            jg.tau,
            scenario.name
        );
        println!(
            "state order (5.19): (x_l, y_l, theta_l, phi, xdot_l, ydot_l, thetadot_l, phidot)"
        );
        for s in &jg.sequences {
            println!();
            println!("G of {} (4.49):", s.sequence.notation(2));
            for r in 0..8 {
                let row: Vec<String> = (0..8)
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
                label(ig.to),
                label(ig.from),
                vec_text(&ig.a, 4)
            );
        }
        if let Some(v) = shaping {
            println!();
            println!(
                "jump shaping (5.21): ({})^T z(tau-) <= 0 selects 11<-01<-00 (left corner first)",
                vec_text(&v, 4).trim_matches(['(', ')'])
            );
            println!("  the thesis's (5.26): (0, 0, -0.2, 0, 0, 0, 0, 0), i.e. -0.2 z_theta <= 0");
        }
        Ok(())
    }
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
