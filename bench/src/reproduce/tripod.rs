//! `refspread reproduce --scenario tripod`: the tripod's figures (issue 14,
//! TRIPOD.md) as PNG plus the CSV behind each, and `report.md`.
//!
//! * `tripod-z`: `|z(t)|` of the open-loop local model (4.31) for tcase1-3
//!   with the jump gain of the selected cone and with a wrong one (every
//!   sequence's gain swapped for that of the reversed order of the feet);
//! * `tripod-eps`: `|e_R|` against `|eps z|` over eps, and the relative
//!   first-order error, per case (open loop, as `sweep`);
//! * `tripod-gains`: closed-loop `|e_R(t)|` of tcase1 for several contact gains;
//! * `tripod-timeline`: the impact sequence of each case on a timeline,
//!   simulated and as the cone predicts (`tau + eps Delta`, (4.36)).

use std::fmt::Write as _;
use std::path::Path;

use indicatif::ProgressBar;
use nalgebra::SVector;
use rayon::prelude::*;
use refspread::homogenization::{EventGains, LocalModel, LocalTrajectory};
use refspread::hybrid::Mode;
use refspread::plot::{Color, Figure, Marker, Scale, Series, Style, palette};
use refspread::scenario::{Gains, TripodCase, TripodScenario};
use refspread::sim::EventSimulator;
use refspread::study::{TripodSetup, run_episode};
use serde_json::json;

use crate::common::{
    LOCAL_TOL, LoopArg, SIMULTANEITY, initial_state, local_trajectory, sim_options,
};
use crate::error::CliError;
use crate::output::{Csv, f, g, print_json};
use crate::sweep::{Point, breakdown, compute, norm_panel, rel_panel};

/// The tripod's figures, in report order, with what each shows.
pub const FIGURES: [(&str, &str); 4] = [
    (
        "tripod-z",
        "|z| per case, open loop, with the selected and a wrong cone's jump gain",
    ),
    (
        "tripod-eps",
        "|e_R| vs |eps z| over eps per case, open loop (first-order accuracy)",
    ),
    (
        "tripod-gains",
        "closed-loop |e_R(t)| of tcase1, eps = 0.1, for several contact gains",
    ),
    (
        "tripod-timeline",
        "the impact sequence of each case, simulated and predicted by the cone",
    ),
];

/// Contact gains `K_p = K_d` of `tripod-gains` (the scenario's is 100).
pub const CONTACT_GAINS: [f64; 4] = [40.0, 100.0, 200.0, 400.0];

/// eps of the timeline and of the `tripod-z` comparison.
const EPS_TIMELINE: f64 = 0.01;
/// eps of the closed-loop gain study.
const EPS_GAINS: f64 = 0.1;
/// The eps values of `tripod-eps`.
const EPS_SWEEP: [f64; 5] = [1e-4, 1e-3, 1e-2, 3e-2, 1e-1];
/// Sample times of `tripod-eps` [s].
const SWEEP_TIMES: [f64; 4] = [0.8, 1.2, 1.8, 3.0];

/// What one figure produced: its files and the markdown of its section.
struct Part {
    id: &'static str,
    files: Vec<String>,
    body: String,
}

/// Every figure id, for `--only`.
pub fn ids() -> Vec<&'static str> {
    FIGURES.iter().map(|(id, _)| *id).collect()
}

/// Run the selected figures on `base` into `out`, write `report.md`.
pub fn run(
    base: &TripodScenario,
    out: &Path,
    selected: &[&'static str],
    json_summary: bool,
    command_line: &str,
) -> Result<(), CliError> {
    let start = std::time::Instant::now();
    type Task = fn(&TripodScenario, &Path) -> Result<Part, CliError>;
    let tasks: [(&str, Task); 4] = [
        ("tripod-eps", eps_figure),
        ("tripod-z", z_figure),
        ("tripod-gains", gains_figure),
        ("tripod-timeline", timeline_figure),
    ];
    let threads = 2;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| CliError::internal(format!("cannot start worker threads: {e}")))?;
    let results: Vec<Result<Part, CliError>> = pool.install(|| {
        tasks
            .par_iter()
            .filter(|(id, _)| selected.contains(id))
            .map(|(id, task)| {
                let r = task(base, out);
                if !json_summary {
                    eprintln!("reproduce: {id} done");
                }
                r
            })
            .collect()
    });
    let mut parts = results
        .into_iter()
        .collect::<Result<Vec<Part>, CliError>>()?;
    let order = |id: &str| FIGURES.iter().position(|(f, _)| *f == id).unwrap_or(99);
    parts.sort_by_key(|p| order(p.id));
    let wall = start.elapsed().as_secs_f64();
    let mut md = format!(
        "# The tripod on a plank (TRIPOD.md): reproduced figures\n\n\
         `{command_line}`, scenario `{}`, {wall:.1} s wall time on {threads} threads. \
         Not thesis figures: the thesis's Section 6.2 asks for a 3-D model with more than two \
         jumps; these are the plank-block's Figures 5.10, 5.12, 5.17 and the impact times, \
         for three feet.\n\n",
        base.name
    );
    for p in &parts {
        let heading = FIGURES.iter().find(|(f, _)| *f == p.id).map_or("", |f| f.1);
        let _ = writeln!(md, "## {}: {heading}\n", p.id);
        let _ = writeln!(md, "Files: {}\n", p.files.join(", "));
        let _ = writeln!(md, "{}\n", p.body.trim_end());
    }
    let report = out.join("report.md");
    std::fs::write(&report, md).map_err(|e| crate::error::io_error(&report, &e))?;
    let files: Vec<&String> = parts.iter().flat_map(|p| &p.files).collect();
    if json_summary {
        return print_json(&json!({
            "out": out.display().to_string(),
            "system": "tripod",
            "figures": selected,
            "files": files,
            "report": report.display().to_string(),
            "wall_time_s": wall,
            "threads": threads,
        }));
    }
    println!(
        "reproduce (tripod): {} figures, {} files in {} ({wall:.1} s wall time on {threads} threads)",
        parts.len(),
        files.len() + 1,
        out.display()
    );
    println!("wrote {}", report.display());
    Ok(())
}

fn setup_of(base: &TripodScenario, case: TripodCase) -> Result<TripodSetup, CliError> {
    Ok(TripodSetup::new(&base.clone().with_case(case))?)
}

fn csv(
    out: &Path,
    name: &str,
    header: &[&str],
    rows: Vec<Vec<String>>,
) -> Result<String, CliError> {
    let file = format!("{name}.csv");
    let mut c = Csv::create(&out.join(&file), header)?;
    for r in rows {
        c.row(&r)?;
    }
    c.finish()?;
    Ok(file)
}

fn png(out: &Path, fig: &Figure, name: &str) -> Result<String, CliError> {
    let file = format!("{name}.png");
    fig.save_png(&out.join(&file))?;
    Ok(file)
}

/// The order in which the feet close along a sequence of modes.
fn foot_order(modes: &[Mode]) -> Vec<u32> {
    modes
        .windows(2)
        .map(|w| (w[1].0 & !w[0].0).trailing_zeros())
        .collect()
}

/// The jump gains with every sequence's gain replaced by that of the
/// reversed order of the feet: a wrong cone everywhere.
pub fn reversed(gains: &EventGains<14>) -> EventGains<14> {
    let mut wrong = gains.clone();
    for s in &mut wrong.sequences {
        let mut order = foot_order(&s.sequence.0);
        order.reverse();
        if let Some(r) = gains
            .sequences
            .iter()
            .find(|o| foot_order(&o.sequence.0) == order)
        {
            s.gain = r.gain;
        }
    }
    wrong
}

fn local_with(
    setup: &TripodSetup,
    gains: &EventGains<14>,
) -> Result<LocalTrajectory<14>, CliError> {
    let lm = LocalModel {
        gains: std::slice::from_ref(gains),
        ..setup.local_model(false)
    };
    Ok(lm.simulate(&SVector::from(setup.perturbation().0), LOCAL_TOL)?)
}

/// The 10 ms grid of the horizon, with both sides of `tau`.
fn grid(t0: f64, tf: f64) -> Vec<f64> {
    let n = ((tf - t0) / 0.01).round() as usize;
    (0..=n)
        .map(|k| t0 + (tf - t0) * k as f64 / n as f64)
        .collect()
}

fn z_figure(base: &TripodScenario, out: &Path) -> Result<Part, CliError> {
    let mut fig = Figure::new(
        "tripod: |z(t)| of the open-loop local model, selected cone (solid) vs a wrong one (dashed)",
        1,
        3,
    )
    .size(1800, 600);
    let mut rows = Vec::new();
    let mut body = String::from(
        "| case | selected sequence | margin [s per unit eps] | wrong sequence's gain | max \\|z_right - z_wrong\\| after tau |\n|---|---|---|---|---|\n",
    );
    for (j, case) in TripodCase::ALL.into_iter().enumerate() {
        let setup = setup_of(base, case)?;
        let right = local_with(&setup, &setup.jump_gains)?;
        let wrong_gains = reversed(&setup.jump_gains);
        let wrong = local_with(&setup, &wrong_gains)?;
        let tau = setup.reference.events[0].tau;
        let sel = right.jumps[0].2;
        let seq = &setup.jump_gains.sequences[sel.sequence].sequence;
        let mut rev = foot_order(&seq.0);
        rev.reverse();
        let wrong_seq = setup
            .jump_gains
            .sequences
            .iter()
            .find(|o| foot_order(&o.sequence.0) == rev)
            .map_or("?".to_owned(), |o| o.sequence.notation(3));
        let (mut a, mut b, mut gap) = (Vec::new(), Vec::new(), 0.0f64);
        for t in grid(setup.reference.t0, setup.reference.tf) {
            let (zr, zw) = (right.z(t).norm(), wrong.z(t).norm());
            a.push((t, zr));
            b.push((t, zw));
            if t > tau {
                gap = gap.max((right.z(t) - wrong.z(t)).norm());
            }
            rows.push(vec![case.as_str().into(), f(t), f(zr), f(zw)]);
        }
        let _ = writeln!(
            body,
            "| {case} | `{}` | {} | `{wrong_seq}` | {} |",
            seq.notation(3),
            g(sel.margin),
            g(gap)
        );
        let p = fig.panel_mut(0, j);
        p.title(format!("{case}: {}", seq.notation(3)))
            .x_label("t [s]")
            .y_label("|z|, log scale")
            .y_scale(Scale::Log10);
        p.vline(tau, "τ");
        p.add(Series::new(
            "selected cone",
            a,
            Style::solid(Color::BLUE).width(2),
        ));
        p.add(Series::new(
            format!("wrong: gain of {wrong_seq}"),
            b,
            Style::dashed(Color::RED).width(2),
        ));
    }
    body.push_str(
        "\nBefore `tau` both are the same flow; after it the wrong cone's gain sends `z` elsewhere: \
         the jump gain is conewise, and which cone `z(tau-)` lies in matters.\n",
    );
    let files = vec![
        png(out, &fig, "fig-tripod-z")?,
        csv(
            out,
            "fig-tripod-z",
            &["case", "t", "abs_z_selected", "abs_z_wrong"],
            rows,
        )?,
    ];
    Ok(Part {
        id: "tripod-z",
        files,
        body,
    })
}

fn eps_figure(base: &TripodScenario, out: &Path) -> Result<Part, CliError> {
    let mut fig = Figure::new(
        "tripod, open loop: |x - ᾱ| (solid) vs |ε z| (dashed) over ε, and the relative first-order error",
        2,
        3,
    )
    .size(1800, 1100);
    let mut rows = Vec::new();
    let mut body = String::from(
        "| case | t [s] | \\|e_R - eps z\\| / \\|eps z\\| at eps = 1e-4 | at 1e-3 | first eps above 10 % |\n|---|---|---|---|---|\n",
    );
    let hidden = ProgressBar::hidden();
    for (j, case) in TripodCase::ALL.into_iter().enumerate() {
        let setup = setup_of(base, case)?;
        let traj = local_trajectory(&setup, false)?;
        let pts: Vec<Vec<Point>> = compute(
            &setup,
            &traj,
            LoopArg::Open,
            &EPS_SWEEP,
            &SWEEP_TIMES,
            true,
            &hidden,
        );
        let br = breakdown(&pts, &SWEEP_TIMES);
        for (k, &t) in SWEEP_TIMES.iter().enumerate() {
            let rel = |i: usize| pts[i][k].value.as_ref().map_or(f64::NAN, |v| v.rel());
            let _ = writeln!(
                body,
                "| {case} | {t} | {} | {} | {} |",
                g(rel(0)),
                g(rel(1)),
                br[k].1.map_or("not reached".into(), g)
            );
        }
        for p in pts.iter().flatten() {
            let (e, z, r) = p
                .value
                .as_ref()
                .map_or((f64::NAN, f64::NAN, f64::NAN), |v| {
                    (v.e_r, v.eps_z, v.rel())
                });
            rows.push(vec![
                case.as_str().into(),
                f(p.eps),
                f(p.t),
                f(e),
                f(z),
                f(r),
            ]);
        }
        norm_panel(
            fig.panel_mut(0, j).title(format!("{case}")),
            &pts,
            &SWEEP_TIMES,
        );
        rel_panel(
            fig.panel_mut(1, j)
                .title(format!("{case}: |e_R - ε z| / |ε z|")),
            &pts,
            &SWEEP_TIMES,
            (EPS_SWEEP[0], EPS_SWEEP[EPS_SWEEP.len() - 1]),
        );
    }
    body.push_str(
        "\nThe relative error falls a decade per decade of eps: `|e_R - eps z| = O(eps^2)`, the \
         plank-block's criterion (Figure 5.12), for three feet.\n",
    );
    let files = vec![
        png(out, &fig, "fig-tripod-eps")?,
        csv(
            out,
            "fig-tripod-eps",
            &["case", "eps", "t", "abs_e_R", "abs_eps_z", "rel_err"],
            rows,
        )?,
    ];
    Ok(Part {
        id: "tripod-eps",
        files,
        body,
    })
}

fn gains_figure(base: &TripodScenario, out: &Path) -> Result<Part, CliError> {
    let mut fig = Figure::new(
        "tripod tcase1, ε = 0.1, RS control: |e_R(t)| for several contact gains K_p = K_d",
        1,
        1,
    )
    .size(1100, 650);
    let p = fig.panel_mut(0, 0);
    p.x_label("t [s]")
        .y_label("|x - ᾱ|, log scale")
        .y_scale(Scale::Log10);
    let mut rows = Vec::new();
    let mut body = String::from(
        "| K_p = K_d | \\|e_R(1.2 s)\\| | \\|e_R(3 s)\\| | ratio |\n|---|---|---|---|\n",
    );
    for (i, k) in CONTACT_GAINS.into_iter().enumerate() {
        let mut sc = base.clone().with_case(TripodCase::TCase1);
        sc.control.contact = Gains { kp: k, kd: k };
        let setup = TripodSetup::new(&sc)?;
        let x0 = initial_state(&setup, EPS_GAINS)?;
        let times = grid(setup.reference.t0, setup.reference.tf);
        let mut sim = EventSimulator::new(setup.model.clone(), sim_options(true, SIMULTANEITY));
        let mut law = setup.law(true);
        let ep = run_episode(&mut sim, &setup.reference, &mut law, &x0, &times[1..]);
        if let Some(e) = &ep.stopped {
            return Err(crate::error::sim_error(e));
        }
        let line: Vec<(f64, f64)> = ep.samples.iter().map(|s| (s.t, s.e_r.norm())).collect();
        let at = |t: f64| {
            ep.samples
                .iter()
                .find(|s| (s.t - t).abs() < 1e-9)
                .map_or(f64::NAN, |s| s.e_r.norm())
        };
        let _ = writeln!(
            body,
            "| {k} | {} | {} | {} |",
            g(at(1.2)),
            g(at(3.0)),
            g(at(3.0) / at(1.2))
        );
        rows.extend(line.iter().map(|(t, e)| vec![f(k), f(*t), f(*e)]));
        p.add(Series::new(
            format!("K = {k}"),
            line,
            Style::solid(palette(i)).width(2),
        ));
    }
    p.vline(base.reference.tau, "τ");
    body.push_str(
        "\nHigher contact gains pull the contact error down faster after the impacts; free \
         flight has gain 0 (TRIPOD.md), so the curves agree before `tau`.\n",
    );
    let files = vec![
        png(out, &fig, "fig-tripod-gains")?,
        csv(
            out,
            "fig-tripod-gains",
            &["contact_gain", "t", "abs_e_R"],
            rows,
        )?,
    ];
    Ok(Part {
        id: "tripod-gains",
        files,
        body,
    })
}

fn timeline_figure(base: &TripodScenario, out: &Path) -> Result<Part, CliError> {
    let mut fig = Figure::new(
        &format!(
            "tripod, ε = {EPS_TIMELINE}, open loop: impacts per case (circles: simulated; crosses: tau + ε Δ of the cone)"
        ),
        1,
        1,
    )
    .size(1200, 500);
    let p = fig.panel_mut(0, 0);
    p.x_label("t - τ [ms]").y_label("case");
    p.y_ticks(
        TripodCase::ALL
            .iter()
            .enumerate()
            .map(|(i, c)| (i as f64 + 1.0, c.as_str().to_owned()))
            .collect(),
    );
    let colors = [Color::BLUE, Color::RED, Color::MAGENTA];
    let mut simulated: [Vec<(f64, f64)>; 3] = Default::default();
    let mut predicted: Vec<(f64, f64)> = Vec::new();
    let mut rows = Vec::new();
    let mut body = String::from(
        "| case | sequence (cone) | simulated impacts (foot: t - tau [ms]) | predicted first / last [ms] |\n|---|---|---|---|\n",
    );
    for (i, case) in TripodCase::ALL.into_iter().enumerate() {
        let setup = setup_of(base, case)?;
        let traj = local_trajectory(&setup, false)?;
        let tau = setup.reference.events[0].tau;
        let sel = traj.jumps[0].2;
        let x0 = initial_state(&setup, EPS_TIMELINE)?;
        let mut sim = EventSimulator::new(setup.model.clone(), sim_options(true, 1e-12));
        let mut law = setup.law(false);
        let ep = run_episode(&mut sim, &setup.reference, &mut law, &x0, &[tau + 0.1]);
        let y = i as f64 + 1.0;
        let mut cells = Vec::new();
        for e in &ep.events {
            for foot in (0..3).filter(|&k| e.guards.is_closed(k)) {
                let ms = (e.t - tau) * 1e3;
                simulated[foot].push((ms, y));
                cells.push(format!("{}: {ms:.4}", foot + 1));
                rows.push(vec![
                    case.as_str().into(),
                    (foot + 1).to_string(),
                    f(e.t),
                    "simulated".into(),
                ]);
            }
        }
        for (shift, what) in [
            (sel.first_shift, "predicted first"),
            (sel.completion_shift, "predicted last"),
        ] {
            let t = tau + EPS_TIMELINE * shift;
            predicted.push(((t - tau) * 1e3, y));
            rows.push(vec![case.as_str().into(), String::new(), f(t), what.into()]);
        }
        let _ = writeln!(
            body,
            "| {case} | `{}` | {} | {:.4} / {:.4} |",
            setup.jump_gains.sequences[sel.sequence]
                .sequence
                .notation(3),
            cells.join(", "),
            EPS_TIMELINE * sel.first_shift * 1e3,
            EPS_TIMELINE * sel.completion_shift * 1e3
        );
    }
    for (foot, pts) in simulated.into_iter().enumerate() {
        p.add(Series::new(
            format!("foot {}", foot + 1),
            pts,
            Style::markers(colors[foot], Marker::Circle),
        ));
    }
    p.add(Series::new(
        "cone: first / last",
        predicted,
        Style::markers(Color::BLACK, Marker::Cross),
    ));
    // Room above the cases for the legend (upper right).
    p.y_range(0.5, 4.6);
    body.push_str(
        "\nThe cone selected by the local model at `z(tau-)` names the order of the feet; its \
         first-order times `tau + eps Delta` (4.36) match the simulated first and last impacts \
         to O(eps^2). tcase2's feet 1 and 2 close within tens of microseconds of each other at this eps (a near tie).\n",
    );
    let files = vec![
        png(out, &fig, "fig-tripod-timeline")?,
        csv(
            out,
            "fig-tripod-timeline",
            &["case", "foot", "t", "kind"],
            rows,
        )?,
    ];
    Ok(Part {
        id: "tripod-timeline",
        files,
        body,
    })
}
