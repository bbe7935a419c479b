//! `refspread compare-timestep`: Moreau-Jean time-stepping (F.2) against the
//! event-based simulator on the open-loop drop (F.5).

use clap::Args;
use nalgebra::SVector;
use refspread::sim::{SimOptions, Tolerances};
use serde_json::json;

use crate::simulate::free::{self, ContactsArg};

use crate::common::{ScenarioArg, load_system_scenario, prepare};
use crate::error::{CliError, sim_error};
use crate::output::{g, num, print_json, table};
use refspread::scenario::{Scenario, ScenarioError, SystemScenario};

/// The initial state of (F.5): the block dropped from rest, rotated by 0.4 rad.
pub const F5_X0: [f64; 8] = [0.8, 2.0, 0.4, -0.2, 0.0, 0.0, 0.0, 0.0];
/// The horizon of the comparison [s].
pub const F5_T_END: f64 = 1.5;

/// `refspread compare-timestep`.
#[derive(Debug, Clone, Args)]
#[command(
    about = "Moreau-Jean (F.2) vs event-based on the open-loop drop (F.5): convergence in h",
    long_about = "Drops the block open loop (mu = 0) from x0 = (0.8, 2, 0.4, -0.2, 0, 0, 0, 0) \
as in (F.5) and compares Moreau-Jean time-stepping (F.2) (midpoint scheme, inelastic impact \
law at velocity level, contact LCP solved exactly) with the event-based simulator at \
tolerance 1e-12: the largest position error over [0, 1.5] s on a 10 ms grid, for each step \
size. It also prints the event-based impact sequence: with (5.7) and theta_l = 0.4 > 0 the \
left corner C_L (guard 1) hits first, then both close (mode 01, then 11), although the text \
at (F.5) says the right corner hits first.",
    after_help = "Examples:\n  refspread compare-timestep\n  refspread compare-timestep --dt 1e-2,1e-3,5e-4,1e-4 --json\n  refspread compare-timestep --contacts complementary   # C_L releases before C_R lands, as in Moreau-Jean"
)]
pub struct CompareTimestepCmd {
    #[command(flatten)]
    scenario: ScenarioArg,
    /// Step sizes [s], comma separated.
    #[arg(
        long,
        value_delimiter = ',',
        value_name = "H,H,...",
        default_value = "1e-2,1e-3,5e-4,1e-4"
    )]
    dt: Vec<f64>,
    /// Closed contacts of the event-based engine: held (Assumption 3.2) or
    /// complementary (released when their force crosses zero, as Moreau-Jean does).
    #[arg(
        long,
        value_enum,
        default_value = "held",
        value_name = "held|complementary"
    )]
    contacts: ContactsArg,
    /// Print one JSON object: events (event-based, {t, guard, mode, kind}),
    /// errors [{h, max_position_error}], and for both engines the events and
    /// the state at the end of the horizon: event_based {events, end: {t,
    /// mode, x}}, moreau_jean [{h, events, end}].
    #[arg(long)]
    json: bool,
}

impl CompareTimestepCmd {
    /// Run the command.
    pub fn run(&self) -> Result<(), CliError> {
        for &h in &self.dt {
            if !h.is_finite() || h <= 0.0 || h > 0.01 {
                return Err(CliError::bad(format!(
                    "--dt: each step must be in (0, 0.01] s (got {h})"
                )));
            }
            if h < 1e-6 {
                return Err(CliError::bad(format!(
                    "--dt {h}: more than 1.5e6 steps; use steps >= 1e-6 s"
                )));
            }
        }
        let scenario = plank_block_drop(&self.scenario.scenario)?;
        let setup = prepare(&scenario)?;
        let x0 = SVector::<f64, 8>::from(F5_X0);
        let grid: Vec<f64> = (1..=150).map(|k| k as f64 * 0.01).collect();

        let options = SimOptions {
            tol: Tolerances {
                rtol: 1e-12,
                atol: 1e-12,
            },
            contacts: self.contacts.law(),
            ..SimOptions::default()
        };
        let event_based = free::event_based(&setup.model, options, 0.0, &x0, &grid);
        if let Some(e) = &event_based.stopped {
            return Err(sim_error(e));
        }
        let runs: Vec<(f64, free::FreeRun<8>)> = self
            .dt
            .iter()
            .map(|&h| {
                (
                    h,
                    free::moreau_jean(&setup.model, h, 0.0, &x0, &grid, false),
                )
            })
            .collect();
        let errors: Vec<(f64, f64)> = runs
            .iter()
            .map(|(h, run)| {
                let err = run
                    .states
                    .iter()
                    .zip(&event_based.states)
                    .map(|(mj, ev)| (mj.1.fixed_rows::<4>(0) - ev.1.fixed_rows::<4>(0)).amax())
                    .fold(0.0, f64::max);
                (*h, err)
            })
            .collect();
        let events = &event_based.events;
        let rows = crate::simulate::event_rows(events, 2);
        if self.json {
            return print_json(&json!({
                "scenario": scenario.name,
                "x0": F5_X0,
                "t_end": F5_T_END,
                "contacts": self.contacts.as_str(),
                "events": free::events_json(events, 2),
                "errors": errors.iter().map(|&(h, e)| json!({"h": h, "max_position_error": num(e)})).collect::<Vec<_>>(),
                "event_based": free::run_json(&event_based, F5_T_END),
                "moreau_jean": runs.iter().map(|(h, run)| {
                    let mut v = free::run_json(run, F5_T_END);
                    v["h"] = json!(h);
                    v
                }).collect::<Vec<_>>(),
            }));
        }
        println!(
            "(F.5): open-loop drop from x0 = (0.8, 2, 0.4, -0.2, 0, 0, 0, 0), scenario `{}`",
            scenario.name
        );
        println!(
            "event-based (tolerance 1e-12, {} contacts) events:",
            self.contacts.as_str()
        );
        let ev: Vec<Vec<String>> = rows
            .iter()
            .map(|e| {
                vec![
                    format!("{:.6}", e.t),
                    e.guard.to_string(),
                    e.kind.into(),
                    e.mode.clone(),
                ]
            })
            .collect();
        print!(
            "{}",
            table(&["t [s]", "guard", "kind", "mode entered"], &ev)
        );
        if rows.first().is_some_and(|e| e.guard == 1) {
            println!(
                "the left corner C_L (guard 1, h_l,1) hits first: theta_l > 0 lowers C_L in (5.7); the text at (F.5) says the right corner"
            );
        }
        println!();
        println!(
            "Moreau-Jean (F.2) vs event-based, largest position error on a 10 ms grid over [0, 1.5] s:"
        );
        let er: Vec<Vec<String>> = errors
            .iter()
            .map(|&(h, e)| vec![g(h), format!("{e:.3e}")])
            .collect();
        print!("{}", table(&["h [s]", "max |q_MJ - q_event|"], &er));
        Ok(())
    }
}

/// The plank-block scenario `name`, or a one-line refusal naming `system`:
/// the comparison is the thesis's (F.5) drop, whose `x0` is a plank-block
/// state. The Moreau-Jean scheme itself is generic in the system
/// (`simulate --engine timestep` runs it for the tripod).
fn plank_block_drop(name: &str) -> Result<Scenario, CliError> {
    match load_system_scenario(name, None)? {
        SystemScenario::PlankBlock(s) => Ok(*s),
        other => Err(ScenarioError::new(
            name,
            Some("system"),
            format!(
                "compare-timestep compares the engines on the thesis's open-loop drop (F.5), \
                 whose x0 = (0.8, 2, 0.4, -0.2, 0, 0, 0, 0) is a plank-block state; system = {:?} \
                 has no (F.5): run its Moreau-Jean scheme with `simulate --scenario {name} \
                 --engine timestep` against `simulate --scenario {name}`",
                other.system().name()
            ),
        )
        .into()),
    }
}
