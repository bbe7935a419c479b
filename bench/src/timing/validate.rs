//! `refspread timing --validate-pipeline`: a few grid cells again, through
//! the three real processes in lockstep (`refspread run`'s launcher) with
//! the cell's `--inject` distribution, loss, limits, controller and seeds.
//! Their plant traces must equal the in-process study's episodes digest by
//! digest (every sample field but the wall-clock stamps): then the study's
//! numbers are the pipeline's numbers.

use super::grid::duration;
use super::{Plan, Start, Study};
use crate::error::CliError;
use crate::pipeline::prepare::ScenarioArgs;
use crate::pipeline::report::read_plant_trace;
use crate::pipeline::run::{ProcessArgs, RunArgs, launch};
use refspread::system::System;
use refspread::transport::{Pacing, install_signal_handlers, validate_run_id};
use refspread_plant::shell::TimingArgs;
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;

/// Episodes re-run per validated cell.
pub const EPISODES: u32 = 2;

/// One validated cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Checked {
    /// Index into the study's cells.
    pub cell: usize,
    /// A description (rate, delay, controller).
    pub label: String,
    /// Episodes compared.
    pub episodes: u32,
    /// The first episode and tick whose sample differs, if any.
    pub first_difference: Option<(u32, u64)>,
}

/// What the validation found.
#[derive(Debug, Clone, PartialEq)]
pub struct Validation {
    /// Per cell.
    pub cells: Vec<Checked>,
    /// Wall time [s].
    pub elapsed_s: f64,
}

impl Validation {
    /// True when every validated episode was bit-identical.
    pub fn bit_identical(&self) -> bool {
        self.cells.iter().all(|c| c.first_difference.is_none())
    }

    /// The `validate_pipeline` JSON value.
    pub fn json(&self) -> Value {
        json!({
            "bit_identical": self.bit_identical(),
            "cells": self.cells.iter().map(|c| json!({
                "cell": c.label,
                "episodes": c.episodes,
                "bit_identical": c.first_difference.is_none(),
                "first_difference": c.first_difference.map(|(e, k)| json!({"episode": e, "tick": k})),
            })).collect::<Vec<_>>(),
            "elapsed_s": self.elapsed_s,
        })
    }

    /// One line per cell.
    pub fn text(&self) -> String {
        let lines: Vec<String> = self
            .cells
            .iter()
            .map(|c| match c.first_difference {
                None => format!("{}: {} episode(s) bit-identical", c.label, c.episodes),
                Some((e, k)) => format!("{}: DIFFERS at episode {e}, tick {k}", c.label),
            })
            .collect();
        format!(
            "validate-pipeline ({:.1} s): {}",
            self.elapsed_s,
            lines.join("; ")
        )
    }
}

/// The cells to validate: the largest delay at the middle rate with the
/// first controller, the middle delay at the lowest rate with the last
/// controller, and the smallest non-zero delay at the highest rate with
/// the first controller (distinct cells only).
pub fn pick(study: &Plan) -> Vec<usize> {
    let (nr, nd) = (study.rates.len(), study.delays.len());
    let first = study.controllers[0];
    let last = *study.controllers.last().expect("at least one controller");
    let wanted = [
        (nr / 2, nd - 1, first),
        (0, nd / 2, last),
        (nr - 1, 1.min(nd - 1), first),
    ];
    let mut out: Vec<usize> = vec![];
    for (r, d, c) in wanted {
        if let Some(i) = study
            .cells
            .iter()
            .position(|x| x.rate == r && x.delay == d && x.controller == c)
            && !out.contains(&i)
        {
            out.push(i);
        }
    }
    out
}

/// Run the validation; files go to `out/validate-pipeline/`.
pub fn run<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    study: &Study<Y, NQ, NX, NC, NU>,
    out: &Path,
    run_id: &str,
) -> Result<Validation, CliError>
where
    Y: System<NQ, NX, NC, NU>,
{
    let plan = &study.plan;
    install_signal_handlers();
    validate_run_id(run_id)?;
    let started = Instant::now();
    let dir = out.join("validate-pipeline");
    crate::output::ensure_dir(&dir)?;
    let episodes = EPISODES.min(plan.episodes);
    let mut cells = vec![];
    for i in pick(plan) {
        let cell = &plan.cells[i];
        let world = &study.worlds[cell.rate];
        let label = format!(
            "{} Hz, delay {}, {}",
            world.rate_hz,
            duration(plan.delays[cell.delay]),
            cell.controller
        );
        refspread::say!("timing --validate-pipeline: {label} through the three processes");
        let bundle_path = dir.join(format!("bundle-{}hz.rkyv", world.rate_hz));
        if !bundle_path.exists() {
            world
                .setup
                .bundle()
                .write(&bundle_path)
                .map_err(|e| CliError::internal(e.to_string()))?;
        }
        let cell_out = dir.join(format!("cell-{i}"));
        crate::output::ensure_dir(&cell_out)?;
        let args = RunArgs {
            scenario: ScenarioArgs::default(),
            pacing: Pacing::Lockstep,
            episodes,
            out: Some(cell_out.clone()),
            run_id: Some(run_id.to_owned()),
            bundle: Some(bundle_path.clone()),
            process: ProcessArgs {
                pin: "auto".into(),
                spin_us: 0.0,
                wait_spin_us: None,
                rt_priority: None,
            },
            connect_timeout: 30.0,
            no_restart: true,
            max_restarts: 0,
            timing: TimingArgs {
                controller: cell.controller,
                inject: Some(cell.inject.clone()),
                loss: Some(plan.loss),
                saturation: plan.saturation.clone(),
                timing_seed: plan.seed,
                apply_at: None,
            },
            json: false,
            transport: Default::default(),
        };
        let pins = args.process.apply()?;
        let plant_extra = match plan.start {
            Start::Seeded(seed) => vec!["--perturb-seed".to_owned(), seed.to_string()],
            Start::Scenario => vec![],
        };
        launch(&args, run_id, &bundle_path, &cell_out, pins, &plant_extra)?;
        let trace = read_plant_trace(&cell_out.join("plant-trace.csv"))?;
        let mut first_difference = None;
        for e in 1..=episodes {
            let ours = study.episode(cell, e).digests();
            let theirs = trace
                .digests
                .get(e as usize - 1)
                .map_or(&[][..], Vec::as_slice);
            let at = (0..ours.len().max(theirs.len())).find(|&k| ours.get(k) != theirs.get(k));
            if let Some(k) = at {
                first_difference = Some((e, k as u64));
                break;
            }
        }
        cells.push(Checked {
            cell: i,
            label,
            episodes,
            first_difference,
        });
    }
    Ok(Validation {
        cells,
        elapsed_s: started.elapsed().as_secs_f64(),
    })
}
