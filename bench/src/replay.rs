//! `refspread replay --from RUN_DIR`: deterministic replay of a realtime
//! run. The run's plant recorded, tick by tick, when each command came into
//! force, which ticks ran on the feedforward alone and the pacing flags
//! (`timing.csv`); replaying that schedule in-process through the same
//! components must give the recorded `plant-trace.csv` bit for bit.
//!
//! How it works:
//! 1. Read `plant.json` (controller, actuator limits, episodes and their
//!    perturbations, the Bundle), `timing.csv` and `plant-trace.csv`.
//! 2. Per episode: the plant and controller components from the recorded
//!    initial state; the controller answers every sample; command k comes
//!    due where `timing.csv` says (`due_tick`, `due_t`), or never (lost,
//!    never sent); fallback ticks run on the feedforward alone.
//! 3. Compare every replayed sample's science digest (every field but the
//!    wall-clock stamps) with the recorded one; at the first difference
//!    name the episode, tick and field.
//!
//! A controller restarted mid-run that holds its feedback in the
//! unspecified modes ((3.19)) starts with no held feedback; a replay
//! cannot know what it held, and says where the trajectories part.

use crate::error::CliError;
use crate::inprocess::{Feed, drive_episode};
use refspread::bundle::LoadedBundle;
use refspread::control::ControllerKind;
use refspread::model::MechanicalSystem;
use refspread::sim::SimOptions;
use refspread::study::perturbed_state;
use refspread::system::{Setup, System};
use refspread::transport::{BundleVisitor, with_bundle};
use refspread::wire::StateSample;
use refspread_controller::AnyController;
use refspread_plant::shell::{is_trace_header, trace_row};
use refspread_plant::timing::Recorded;
use refspread_plant::{Actuation, Plant};
use serde_json::{Value, json};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `refspread replay`.
#[derive(Debug, Clone, clap::Args)]
#[command(
    about = "Replay a realtime run in-process from the schedule it recorded and check it bit for bit",
    long_about = "Replays a run directory that `refspread run` wrote (realtime or lockstep): the plant and \
controller components in one process, each command coming into force exactly where the run's plant \
recorded it in timing.csv (its measured arrival plus any --inject delay), lost commands never, fallback \
ticks on the feedforward alone. Every replayed sample is compared with plant-trace.csv by its science \
digest (every field but the wall-clock stamps): `bit_identical: true`, or the first episode, tick and \
field that differ (exit code 1). This is deterministic replay of a realtime run.",
    after_help = "Examples:\n  \
refspread run --pacing realtime --out out/rt\n  \
refspread replay --from out/rt\n  \
refspread replay --from out/rt --json | jq .bit_identical"
)]
pub struct ReplayArgs {
    /// The run directory (plant.json, timing.csv, plant-trace.csv and the Bundle).
    #[arg(long, value_name = "RUN_DIR")]
    pub from: PathBuf,
    /// Print one JSON object: bit_identical, first_difference, episodes, ticks, elapsed_s.
    #[arg(long)]
    pub json: bool,
}

/// The first replayed sample that differs from the recording.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Difference {
    /// Episode (1-based).
    pub episode: u32,
    /// Tick.
    pub tick: u64,
    /// The first trace column that differs (or what else does).
    pub field: String,
    /// The recorded value.
    pub recorded: String,
    /// The replayed value.
    pub replayed: String,
}

/// What the recorded run was.
struct RunDir {
    bundle: PathBuf,
    controller: ControllerKind,
    saturation: Option<Vec<f64>>,
    /// Initial states' perturbations (eps, direction) per episode, when seeded.
    perturbations: Vec<(f64, Vec<f64>)>,
    timing: Recorded,
    /// The run was lockstep: its plant knew each next command's fate ahead.
    lockstep: bool,
    /// The trace's header (its column names).
    header: String,
    /// Trace rows (the CSV text) per episode.
    trace: Vec<Vec<String>>,
}

fn read_run_dir(dir: &Path) -> Result<RunDir, CliError> {
    if !dir.is_dir() {
        return Err(CliError::bad(format!(
            "--from {}: not a directory; give the --out directory of a `refspread run`",
            dir.display()
        )));
    }
    let missing = |f: &str, e: std::io::Error| {
        CliError::bad(format!(
            "--from {}: cannot read {f} ({e}): not a run directory that `refspread run` wrote",
            dir.display()
        ))
    };
    let plant: Value = std::fs::read_to_string(dir.join("plant.json"))
        .map_err(|e| missing("plant.json", e))
        .and_then(|t| {
            serde_json::from_str(&t)
                .map_err(|e| CliError::bad(format!("{}: {e}", dir.join("plant.json").display())))
        })?;
    let bundle = match plant["bundle"].as_str() {
        Some(b) => PathBuf::from(b),
        None => find_bundle(dir)?,
    };
    let controller = plant["controller"]
        .as_str()
        .unwrap_or("rs")
        .parse()
        .map_err(|e: String| CliError::bad(format!("{}: {e}", dir.join("plant.json").display())))?;
    let saturation = plant["saturation"].as_array().map(|v| {
        v.iter()
            .map(|x| x.as_f64().unwrap_or(f64::INFINITY))
            .collect()
    });
    let perturbations = plant["perturbations"]
        .as_array()
        .map(|ps| {
            ps.iter()
                .map(|p| {
                    let direction: Vec<f64> = p["direction"]
                        .as_array()
                        .map(|d| d.iter().filter_map(Value::as_f64).collect())
                        .unwrap_or_default();
                    (p["eps"].as_f64().unwrap_or(0.0), direction)
                })
                .collect()
        })
        .unwrap_or_default();
    let timing = Recorded::read(&dir.join("timing.csv")).map_err(CliError::bad)?;
    let text = std::fs::read_to_string(dir.join("plant-trace.csv"))
        .map_err(|e| missing("plant-trace.csv", e))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or("").to_owned();
    if !is_trace_header(&header) {
        return Err(CliError::bad(format!(
            "{}: line 1 is not the plant trace header",
            dir.join("plant-trace.csv").display()
        )));
    }
    let mut trace: Vec<Vec<String>> = vec![];
    for (i, line) in lines.enumerate() {
        let ep: usize = line
            .split(',')
            .next()
            .and_then(|e| e.parse().ok())
            .filter(|&e| e > 0)
            .ok_or_else(|| {
                CliError::bad(format!(
                    "{}: line {} is malformed",
                    dir.join("plant-trace.csv").display(),
                    i + 2
                ))
            })?;
        trace.resize(trace.len().max(ep), vec![]);
        trace[ep - 1].push(line.to_owned());
    }
    Ok(RunDir {
        bundle,
        controller,
        saturation,
        perturbations,
        timing,
        lockstep: plant["pacing"].as_str() == Some("lockstep"),
        header,
        trace,
    })
}

/// The one Bundle in a run directory (plant.json of older runs does not name it).
fn find_bundle(dir: &Path) -> Result<PathBuf, CliError> {
    let found: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| CliError::bad(format!("--from {}: {e}", dir.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "rkyv"))
        .collect();
    match found.as_slice() {
        [one] => Ok(one.clone()),
        _ => Err(CliError::bad(format!(
            "--from {}: plant.json names no Bundle and the directory holds {} .rkyv files",
            dir.display(),
            found.len()
        ))),
    }
}

/// The first column in which `replayed` (a trace row) differs from
/// `recorded`, the wall-clock stamps aside (the digest last: it also covers
/// the fields the trace does not print).
fn first_difference(
    header: &str,
    recorded: &str,
    replayed: &str,
) -> Option<(String, String, String)> {
    let names: Vec<&str> = header.split(',').collect();
    let (a, b): (Vec<&str>, Vec<&str>) =
        (recorded.split(',').collect(), replayed.split(',').collect());
    let differs = |i: usize| a.get(i) != b.get(i);
    let value = |v: &[&str], i: usize| v.get(i).copied().unwrap_or("").to_owned();
    let printed = (0..names.len().max(a.len()))
        .filter(|&i| {
            !matches!(
                names.get(i),
                Some(&("sent_ns" | "command_received_ns" | "digest"))
            )
        })
        .find(|&i| differs(i));
    let digest = names
        .iter()
        .position(|n| *n == "digest")
        .filter(|&i| differs(i));
    match (printed, digest) {
        (Some(i), _) => Some((
            names.get(i).unwrap_or(&"extra column").to_string(),
            value(&a, i),
            value(&b, i),
        )),
        (None, Some(i)) => Some((
            "digest (events, feedback_applied or min_contact_force: not printed in the trace)"
                .into(),
            value(&a, i),
            value(&b, i),
        )),
        (None, None) => None,
    }
}

/// Replay one episode; the first difference, if any, and the ticks compared.
fn replay_episode<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    plant: &mut Plant<'_, S, NQ, NX, NC, NU>,
    controller: &mut AnyController<'_, NX, NU>,
    timing: &Recorded,
    lockstep: bool,
    header: &str,
    episode: u32,
    recorded: &[String],
) -> (Option<Difference>, u64)
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    let rows = timing
        .episodes
        .get(episode as usize - 1)
        .map_or(&[][..], Vec::as_slice);
    let mut diff = None;
    let mut compared = 0u64;
    let mut check = |s: &StateSample<NX, NU>| -> ControlFlow<()> {
        let ours = trace_row(episode, s);
        let Some(theirs) = recorded.get(s.tick as usize) else {
            diff = Some(Difference {
                episode,
                tick: s.tick,
                field: "tick (the recording ends before it: the run stopped here)".into(),
                recorded: String::new(),
                replayed: ours,
            });
            return ControlFlow::Break(());
        };
        compared += 1;
        let Some((field, recorded, replayed)) = first_difference(header, theirs, &ours) else {
            return ControlFlow::Continue(());
        };
        diff = Some(Difference {
            episode,
            tick: s.tick,
            field,
            recorded,
            replayed,
        });
        ControlFlow::Break(())
    };
    let mut feed = Feed::Recorded { rows, lockstep };
    let stopped = drive_episode(plant, controller, &mut feed, |s, _| check(s));
    if diff.is_none() && (compared as usize) < recorded.len() {
        diff = Some(Difference {
            episode,
            tick: compared,
            field: format!(
                "tick (the replay stopped here{})",
                stopped.map_or(String::new(), |e| format!(": {e}"))
            ),
            recorded: recorded[compared as usize].clone(),
            replayed: String::new(),
        });
    }
    (diff, compared)
}

/// The replay of a run directory, on its Bundle's system.
struct Replay<'a>(&'a RunDir, &'a Path);

/// The first difference, if any, and the samples compared.
type Replayed = (Option<Difference>, u64);

impl BundleVisitor for Replay<'_> {
    type Output = Result<Replayed, CliError>;
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
        bundle: LoadedBundle<NX, NU>,
        scenario: Y::Scenario,
    ) -> refspread::transport::Result<Self::Output>
    where
        Y: System<NQ, NX, NC, NU>,
    {
        Ok(replay_run::<Y, NQ, NX, NC, NU>(
            self.0, self.1, &bundle, &scenario,
        ))
    }
}

/// Replay every episode of `run` on `bundle` (of system `Y`, built from
/// `scenario`), up to the first difference.
fn replay_run<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    run: &RunDir,
    dir: &Path,
    bundle: &LoadedBundle<NX, NU>,
    scenario: &Y::Scenario,
) -> Result<Replayed, CliError>
where
    Y: System<NQ, NX, NC, NU>,
{
    let plant_json = || dir.join("plant.json").display().to_string();
    let model =
        Setup::<Y, NQ, NX, NC, NU>::model_of(scenario).map_err(|e| CliError::bad(e.to_string()))?;
    let limit = match &run.saturation {
        Some(u) => Some(
            refspread_plant::check_limits(bundle, u, "saturation in plant.json")
                .map_err(CliError::bad)?,
        ),
        None => None,
    };
    let actuation = Actuation {
        controller: run.controller,
        limit,
    };
    let alpha0 = bundle.initial_reference_state();
    let (direction, eps) = Y::perturbation(scenario);
    let strategy = Y::control(scenario).unspecified;
    let mut ticks = 0;
    for (e, recorded) in run.trace.iter().enumerate() {
        let episode = e as u32 + 1;
        let (eps, direction) = match run.perturbations.get(e) {
            None => (eps, direction),
            Some((eps, d)) => (
                *eps,
                <[f64; NX]>::try_from(d.as_slice()).map_err(|_| {
                    CliError::bad(format!(
                        "{}: episode {episode}'s perturbation direction has {} entries; the Bundle's system has {NX} states",
                        plant_json(),
                        d.len()
                    ))
                })?,
            ),
        };
        let x0 = perturbed_state(&alpha0, eps, &direction);
        let mut plant = Plant::with(model.clone(), SimOptions::default(), bundle, x0, actuation);
        let mut controller = AnyController::new(run.controller, bundle, strategy);
        let (diff, n) = replay_episode(
            &mut plant,
            &mut controller,
            &run.timing,
            run.lockstep,
            &run.header,
            episode,
            recorded,
        );
        ticks += n;
        if diff.is_some() {
            return Ok((diff, ticks));
        }
    }
    Ok((None, ticks))
}

/// `refspread replay`.
pub fn main(args: &ReplayArgs) -> Result<(), CliError> {
    let started = Instant::now();
    let run = read_run_dir(&args.from)?;
    let (first, ticks) = with_bundle(&run.bundle, Replay(&run, &args.from))??;
    let j = json!({
        "from": args.from.display().to_string(),
        "controller": run.controller.as_str(),
        "episodes": run.trace.len(),
        "ticks": ticks,
        "bit_identical": first.is_none() && ticks > 0,
        "first_difference": first,
        "elapsed_s": started.elapsed().as_secs_f64(),
    });
    if args.json {
        println!("{j}");
    } else {
        match &first {
            None => println!(
                "replay {}: {} episode(s), {ticks} samples replayed from timing.csv: bit-identical to plant-trace.csv",
                args.from.display(),
                run.trace.len()
            ),
            Some(d) => println!(
                "replay {}: NOT bit-identical: episode {} tick {} differs first in {} (recorded {}, replayed {})",
                args.from.display(),
                d.episode,
                d.tick,
                d.field,
                d.recorded,
                d.replayed
            ),
        }
    }
    match &first {
        None => Ok(()),
        Some(d) => Err(CliError::internal(format!(
            "replay {}: not bit-identical from episode {} tick {} ({})",
            args.from.display(),
            d.episode,
            d.tick,
            d.field
        ))),
    }
}
