//! Section 5.4: closed loop with the RS law (Figures 5.17, 5.18, 5.21-5.23,
//! 5.25, 5.26) and Appendix F.4's Figure F.10.

use std::fmt::Write as _;

use rayon::prelude::*;
use refspread::control::RsLaw;
use refspread::homogenization::LocalTrajectory;
use refspread::plot::{Color, Figure, Series, Style};
use refspread::scenario::{Case, ContactMapping, UnspecifiedStrategy};
use refspread::sim::EventSimulator;
use refspread::study::{PlankBlockSetup, run_episode};
use refspread::thesis::{FROZEN_FEEDBACK_CASE3, IMPACT_TIMES_CASE2, IMPACT_TIMES_CASE3};

use super::data::{self, Config, LocalPt, PlantRun};
use super::open_loop::impacts_text;
use super::plots::{self, GREEN, PINK, PURPLE, STATE_HEADER, STATE_UNITS, StatePanel, gain_color};
use super::{CONTACT_GAINS, Ctx, KeyRow, Output, Section};
use crate::common::{SIMULTANEITY, sim_options};
use crate::error::CliError;
use crate::output::{f, g, vec_text};
use crate::simulate::{STATE_NAMES, event_rows};

/// One contact gain: its setup, closed-loop local model and plant runs at eps = 1.
struct GainRun {
    k: f64,
    setup: PlankBlockSetup,
    traj: LocalTrajectory<8>,
    series: Vec<LocalPt>,
    /// Domain checked.
    checked: PlantRun,
    /// Unbounded plank (only when the checked run left the plank).
    unbounded: Option<PlantRun>,
}

impl GainRun {
    fn new(ctx: &Ctx<'_>, case: Case, k: f64, eps: f64) -> Result<Self, CliError> {
        let setup = Config::contact(case, k).setup(ctx.base)?;
        let traj = data::local(&setup, &setup.jump_gains, true)?;
        let series = data::local_series(&setup, &traj);
        let checked = data::plant(&setup, true, eps, true, Some(&traj));
        let unbounded = checked
            .exit_time()
            .map(|_| data::plant(&setup, true, eps, false, Some(&traj)));
        Ok(GainRun {
            k,
            setup,
            traj,
            series,
            checked,
            unbounded,
        })
    }

    /// The run of a variant: the unbounded one falls back to the checked run (it stayed on the plank).
    fn run(&self, unbounded: bool) -> &PlantRun {
        match (&self.unbounded, unbounded) {
            (Some(u), true) => u,
            _ => &self.checked,
        }
    }
}

fn gain_runs(ctx: &Ctx<'_>, case: Case, eps: f64) -> Result<Vec<GainRun>, CliError> {
    CONTACT_GAINS
        .par_iter()
        .map(|&k| GainRun::new(ctx, case, k, eps))
        .collect()
}

fn legend(k: f64, run: &PlantRun) -> String {
    match (run.stop_short(), run.exit_time()) {
        (Some(t), Some(_)) => format!("K = {k} (× {t})"),
        (Some(_), None) => format!("K = {k} (× diverges, off scale)"),
        _ => format!("K = {k}"),
    }
}

fn at_text(run: &PlantRun, t: f64, f: impl Fn(&data::PlantPt) -> f64) -> String {
    run.at(t).map_or("-".to_owned(), |p| g(f(p)))
}

/// Figures 5.17 and 5.18 (case2, eps = 1).
pub fn gains_case2(ctx: &Ctx<'_>) -> Result<Output, CliError> {
    gains(ctx, Case::Case2, ["5.17", "5.18"])
}

/// Figures 5.22 and 5.23 (case3, eps = 1).
pub fn gains_case3(ctx: &Ctx<'_>) -> Result<Output, CliError> {
    gains(ctx, Case::Case3, ["5.22", "5.23"])
}

fn gains(ctx: &Ctx<'_>, case: Case, [zid, pid]: [&'static str; 2]) -> Result<Output, CliError> {
    let eps = 1.0;
    let runs = gain_runs(ctx, case, eps)?;
    let name = case.as_str();
    let tau = runs[0].setup.reference.events[0].tau;
    let from = 0.8;
    let any_exit = runs.iter().any(|r| r.unbounded.is_some());
    let variants: &[bool] = if any_exit { &[false, true] } else { &[false] };
    let mut out = Output::default();
    // The y range of the error panels: the runs on the plank, so a diverging
    // run of the unbounded variant leaves the panel instead of squashing the rest.
    let e_lines: Vec<Vec<(f64, f64)>> = runs
        .iter()
        .map(|r| plots::error_line(&r.checked, from, |p| p.e_r.norm()))
        .collect();
    let e_top = plots::y_max(e_lines.iter().map(Vec::as_slice)) * 1.1;

    if ctx.wants(zid) {
        let mut files = Vec::new();
        for &unb in variants {
            let suffix = if unb { "-unbounded-plank" } else { "" };
            let plank = if unb {
                " — unbounded plank (domain check off, as in the thesis)"
            } else {
                ""
            };
            let mut fig = Figure::new(
                &format!("Figure {zid} (reproduced): {name} closed loop, free-motion gain 0, contact gains K_p = K_d = K{plank}"),
                1,
                2,
            )
            .size(1400, 650);
            {
                let p = fig.panel_mut(0, 0);
                p.title(format!("(a) |z_{name}| of the closed-loop local model"))
                    .x_label("t [s]")
                    .y_label(format!("|z| {STATE_UNITS}"));
                plots::tau_line(p, tau);
                let mut top = 0.0_f64;
                for (i, r) in runs.iter().enumerate() {
                    let line =
                        plots::local_line(&plots::local_from(&r.series, from), |q| q.z.norm());
                    top = top.max(plots::y_max([line.as_slice()]));
                    p.add(Series::new(
                        format!("K = {}", r.k),
                        line,
                        Style::solid(gain_color(i)).width(2),
                    ));
                }
                p.y_range(0.0, top * 1.4);
            }
            {
                let p = fig.panel_mut(0, 1);
                p.title(format!("(b) |x_{name} - ᾱ| of the plant, ε = {eps}"))
                    .x_label("t [s]")
                    .y_label(format!("|x - ᾱ| {STATE_UNITS}"))
                    .y_range(0.0, e_top * 1.3);
                plots::tau_line(p, tau);
                for (i, r) in runs.iter().enumerate() {
                    let run = r.run(unb);
                    let line = plots::error_line(run, from, |q| q.e_r.norm());
                    p.add(Series::new(
                        legend(r.k, run),
                        line.clone(),
                        Style::solid(gain_color(i)).width(2),
                    ));
                    if run.stopped.is_some() {
                        let last = line
                            .iter()
                            .rev()
                            .find(|q| q.0.is_finite() && q.1.is_finite() && q.1 <= e_top * 1.3)
                            .copied();
                        if let Some(last) = last {
                            p.add(Series::new(
                                "",
                                vec![last],
                                Style::markers(gain_color(i), refspread::plot::Marker::Cross)
                                    .width(4),
                            ));
                        }
                    }
                }
            }
            files.push(ctx.png(&fig, &format!("fig-{zid}{suffix}"))?);
            let mut rows = Vec::new();
            for r in &runs {
                if !unb {
                    for q in plots::local_from(&r.series, from) {
                        rows.push(vec![
                            "abs_z".into(),
                            f(r.k),
                            f(q.t),
                            if q.jump { "1" } else { "0" }.into(),
                            String::new(),
                            f(q.z.norm()),
                        ]);
                    }
                }
                for q in r.run(unb).pts.iter().filter(|q| q.t >= from) {
                    rows.push(vec![
                        "abs_e_R".into(),
                        f(r.k),
                        f(q.t),
                        if q.jump { "1" } else { "0" }.into(),
                        crate::common::label(q.mode),
                        f(q.e_r.norm()),
                    ]);
                }
            }
            files.push(ctx.csv(
                &format!("fig-{zid}{suffix}"),
                &["series", "K", "t", "post_jump", "mode", "value"],
                rows,
            )?);
        }
        let mut body = String::new();
        let _ = writeln!(body, "{}\n", impacts_text(&runs[0].checked));
        let thesis_t = if case == Case::Case2 {
            IMPACT_TIMES_CASE2
        } else {
            IMPACT_TIMES_CASE3
        };
        let _ = writeln!(
            body,
            "Thesis impact times (ode45 at 1e-3): {} s and {} s. The free-motion gain is zero, \
so the impacts do not depend on K.\n",
            thesis_t[0], thesis_t[1]
        );
        let _ = writeln!(
            body,
            "| K_p = K_d | on the plank | \\|e_R\\| at 1.8 s | \\|e_R\\| at 3 s | unbounded plank: \\|e_R\\| at 1.8 s / 3 s | \\|z\\| at 3 s | min contact force per mode [N] |\n|---|---|---|---|---|---|---|"
        );
        for r in &runs {
            let c = &r.checked;
            let unb = r.unbounded.as_ref().map_or("same".to_owned(), |u| {
                format!(
                    "{} / {}{}",
                    at_text(u, 1.8, |p| p.e_r.norm()),
                    at_text(u, 3.0, |p| p.e_r.norm()),
                    u.stop_text().map_or(String::new(), |t| format!(" ({t})"))
                )
            });
            let forces: Vec<String> = c
                .min_forces()
                .iter()
                .map(|(m, v)| format!("{m}: {v:.2}"))
                .collect();
            let _ = writeln!(
                body,
                "| {} | {} | {} | {} | {} | {} | {} |",
                r.k,
                c.stop_text().unwrap_or_else(|| "tracks to tf".into()),
                at_text(c, 1.8, |p| p.e_r.norm()),
                at_text(c, 3.0, |p| p.e_r.norm()),
                unb,
                g(r.traj.z(r.setup.reference.tf).norm()),
                forces.join(", ")
            );
            let thesis = match (case, r.k as u32) {
                (Case::Case2, 40) => "converges (Figure 5.17(b)); printed numbers: none",
                (Case::Case2, 200) => "ERRATA (independent computation): about 0.27 at 3 s",
                (Case::Case2, 400) => "ERRATA (independent computation): about 0.14 at 3 s",
                (Case::Case2, 1000) => "ERRATA (independent computation): about 0.09 at 3 s",
                (Case::Case2, _) => "converges (figure only)",
                (Case::Case3, 40) => "converges, with less effort than case2 (figure only)",
                (Case::Case3, _) => "converges (figure only)",
                _ => "",
            };
            let ours = match c.stop_text() {
                Some(t) => format!(
                    "{t}; unbounded plank: {} / {}{}",
                    r.unbounded
                        .as_ref()
                        .map_or("-".into(), |u| at_text(u, 1.8, |p| p.e_r.norm())),
                    r.unbounded
                        .as_ref()
                        .map_or("-".into(), |u| at_text(u, 3.0, |p| p.e_r.norm())),
                    r.unbounded
                        .as_ref()
                        .and_then(PlantRun::stop_text)
                        .map_or(String::new(), |t| format!(" ({t})"))
                ),
                None => format!(
                    "{} / {}",
                    at_text(c, 1.8, |p| p.e_r.norm()),
                    at_text(c, 3.0, |p| p.e_r.norm())
                ),
            };
            out.keys.push(KeyRow::new(
                zid,
                10 + r.k as u32,
                format!("{name} eps = 1, K = {}: |e_R| at 1.8 s / 3 s", r.k),
                ours,
                thesis,
            ));
        }
        let first = &runs[0].checked;
        let ev = event_rows(&first.events, 2);
        if ev.len() == 2 {
            out.keys.push(KeyRow::new(
                zid,
                0,
                format!("{name} eps = 1: impact times [s]"),
                format!("{:.4} (guard {}) / {:.4}", ev[0].t, ev[0].guard, ev[1].t),
                format!(
                    "{} ({} corner) / {}",
                    thesis_t[0],
                    if case == Case::Case2 { "right" } else { "left" },
                    thesis_t[1]
                ),
            ));
        }
        if let Some((m, v)) = first
            .min_forces()
            .into_iter()
            .find(|(m, _)| m == "01" || m == "10")
        {
            out.keys.push(KeyRow::new(
                zid,
                1,
                format!("{name} eps = 1: smallest contact force in the single-contact mode {m}"),
                format!("{v:.2} N (the held corner pulls)"),
                format!(
                    "not stated; ERRATA: about {} N",
                    if case == Case::Case2 { -5 } else { -3 }
                ),
            ));
        }
        if case == Case::Case2 {
            printed_mapping(ctx, &mut body, &mut out)?;
        }
        let list = |f: &dyn Fn(&GainRun) -> bool| -> String {
            let v: Vec<String> = runs
                .iter()
                .filter(|r| f(r))
                .map(|r| format!("{}", r.k))
                .collect();
            if v.is_empty() {
                "none".into()
            } else {
                v.join(", ")
            }
        };
        let on_plank = list(&|r| r.checked.stopped.is_none());
        let unbounded_ok = list(&|r| r.run(true).stopped.is_none());
        let diverging = list(&|r| r.run(true).stopped.is_some());
        let (zpeak, tpeak) = runs[0]
            .series
            .iter()
            .filter(|q| q.t > tau)
            .map(|q| (q.z.norm(), q.t))
            .fold((0.0, f64::NAN), |a, b| if b.0 > a.0 { b } else { a });
        let best = runs
            .iter()
            .filter_map(|r| r.checked.at(3.0).map(|p| (p.e_r.norm(), r.k)))
            .fold(
                (f64::INFINITY, f64::NAN),
                |a, b| if b.0 < a.0 { b } else { a },
            );
        let _ = writeln!(
            body,
            "\nThe contact gains are {} (legend colours beige, magenta, red, blue, black): the \
thesis's legend values are not in its text. Panel (a) is the local model (4.31) with \
v = -K z (B.51), started from z(t0) = z_{name}; panel (b) the plant at eps = 1 (the \
thesis's setting); |x - alphabar| is not drawn in the unspecified mode, where it is not \
defined (Section 3.2.3). Gains that track to tf on the plank: {on_plank}; on an unbounded \
plank: {unbounded_ok}{}. Smallest |e_R(3 s)| on the plank: {} for K = {}. The local model \
stays bounded for every gain; for K = {} it peaks at |z| = {} (t = {:.2} s) and is {} at 3 s.",
            CONTACT_GAINS.map(|k| k.to_string()).join(", "),
            if diverging == "none" {
                String::new()
            } else {
                format!(" (not: {diverging})")
            },
            if best.0.is_finite() {
                g(best.0)
            } else {
                "-".into()
            },
            best.1,
            runs[0].k,
            g(zpeak),
            tpeak,
            g(runs[0].traj.z(runs[0].setup.reference.tf).norm()),
        );
        if case == Case::Case2 {
            let _ = writeln!(
                body,
                "\nUnlike Figure 5.17(b), the low gains do not converge on the plank with the corrected \
(F.22) mapping, and on an unbounded plank K = 40 diverges (the plank rotates past vertical, \
`fig-5.17-unbounded-plank.csv`). With K = 200, 400, 1000 the values at 3 s are those of \
ERRATA's independent computation (about 0.27, 0.14, 0.09). Already the local model predicts \
slow convergence for K = 40."
            );
        }
        out.sections.push(Section {
            id: zid,
            heading: format!("{name} closed loop for several contact gains, eps = 1"),
            files,
            body,
        });
    }

    if ctx.wants(pid) {
        let mut files = Vec::new();
        let mut body = String::new();
        let start = |r: &PlantRun| {
            if case == Case::Case2 {
                tau
            } else {
                r.completion().unwrap_or(tau).max(tau)
            }
        };
        let p_lines: Vec<Vec<(f64, f64)>> = runs
            .iter()
            .map(|r| pred_line(&r.checked, start(&r.checked)))
            .collect();
        let p_top = plots::y_max(p_lines.iter().map(Vec::as_slice)) * 1.1;
        for &unb in variants {
            let suffix = if unb { "-unbounded-plank" } else { "" };
            let plank = if unb { " — unbounded plank" } else { "" };
            let mut fig = Figure::new(
                &format!("Figure {pid} (reproduced): |x_{name} - ᾱ - ε z_{name}|, ε = {eps}, closed loop{plank}"),
                1,
                1,
            )
            .size(1000, 650);
            let p = fig.panel_mut(0, 0);
            p.title(if case == Case::Case2 {
                "after t = τ = 1 s, free-motion gain 0, contact gains K_p = K_d = K"
            } else {
                "after the plant's final impact, free-motion gain 0, contact gains K_p = K_d = K"
            })
            .x_label("t [s]")
            .y_label(format!("|x - ᾱ - ε z| {STATE_UNITS}"))
            .y_range(0.0, p_top);
            let mut rows = Vec::new();
            for (i, r) in runs.iter().enumerate() {
                let run = r.run(unb);
                let line = pred_line(run, start(run));
                p.add(Series::new(
                    legend(r.k, run),
                    line.clone(),
                    Style::solid(gain_color(i)).width(2),
                ));
                if run.stopped.is_some()
                    && let Some(&last) = line
                        .iter()
                        .rev()
                        .find(|q| q.0.is_finite() && q.1.is_finite() && q.1 <= p_top)
                {
                    p.add(Series::new(
                        "",
                        vec![last],
                        Style::markers(gain_color(i), refspread::plot::Marker::Cross).width(4),
                    ));
                }
                for (t, v) in line.iter().filter(|q| q.0.is_finite()) {
                    rows.push(vec![f(r.k), f(*t), f(*v)]);
                }
            }
            files.push(ctx.png(&fig, &format!("fig-{pid}{suffix}"))?);
            files.push(ctx.csv(
                &format!("fig-{pid}{suffix}"),
                &["K", "t", "abs_e_R_minus_eps_z"],
                rows,
            )?);
        }
        let _ = writeln!(
            body,
            "| K_p = K_d | \\|e_R - eps z\\| at 1.2 s | at 1.8 s | at 3 s | trend after 1.8 s |\n|---|---|---|---|---|"
        );
        for r in &runs {
            let run = r.run(true);
            let pe = |t| at_text(run, t, |p| p.eps_z.map_or(f64::NAN, |z| (p.e_r - z).norm()));
            let v = |t| {
                run.at(t)
                    .and_then(|p| p.eps_z.map(|z| (p.e_r - z).norm()))
                    .unwrap_or(f64::NAN)
            };
            let trend = if !(v(1.8).is_finite() && v(3.0).is_finite()) {
                "-"
            } else if v(3.0) < v(1.8) {
                "decreasing"
            } else {
                "growing"
            };
            let _ = writeln!(
                body,
                "| {} | {} | {} | {} | {} |",
                r.k,
                pe(1.2),
                pe(1.8),
                pe(3.0),
                trend
            );
        }
        let _ = writeln!(
            body,
            "\n(Values on the plank where the run stays on it, else on the unbounded plank.) {}",
            if case == Case::Case2 {
                "The thesis: the prediction error of the three higher gains converges to 0 while that \
of the two lowest grows; higher gains give better approximations. Here the low gains leave \
the plank (or diverge) instead."
            } else {
                "The thesis: the approximation is quite accurate for all gains and better for high K_p \
(the plank's position matters to the feedforward); the same trend is seen here."
            }
        );
        out.sections.push(Section {
            id: pid,
            heading: format!("first-order error of {name} for several contact gains, eps = 1"),
            files,
            body,
        });
    }
    Ok(out)
}

fn pred_line(run: &PlantRun, from: f64) -> Vec<(f64, f64)> {
    plots::error_line(run, from, |p| {
        p.eps_z.map_or(f64::NAN, |z| (p.e_r - z).norm())
    })
}

/// ERRATA's open question: case2, K = 40, with the printed (F.22) matrix.
fn printed_mapping(ctx: &Ctx<'_>, body: &mut String, out: &mut Output) -> Result<(), CliError> {
    let mut cfg = Config::contact(Case::Case2, 40.0);
    cfg.mapping = ContactMapping::Printed;
    let setup = cfg.setup(ctx.base)?;
    let _ = writeln!(
        body,
        "\nThe printed (F.22) matrix instead of the corrected inverse (K_p = K_d = 40; the \
closed-loop local model is not computed: with the positive x_l feedback it grows without bound):\n\n\
| eps | on the plank | unbounded plank |\n|---|---|---|"
    );
    let mut on_plank_1 = String::new();
    for eps in [1.0, 0.3] {
        let c = data::plant(&setup, true, eps, true, None);
        let u = data::plant(&setup, true, eps, false, None);
        let txt = |r: &PlantRun| {
            r.stop_text().unwrap_or_else(|| {
                format!("tracks, |e_R(3)| = {}", at_text(r, 3.0, |p| p.e_r.norm()))
            })
        };
        let _ = writeln!(body, "| {eps} | {} | {} |", txt(&c), txt(&u));
        if eps == 1.0 {
            on_plank_1 = format!("{}; unbounded plank: {}", txt(&c), txt(&u));
        }
    }
    let corrected = Config::contact(Case::Case2, 40.0).setup(ctx.base)?;
    let c3 = data::plant(&corrected, true, 0.3, true, None);
    let u3 = data::plant(&corrected, true, 0.3, false, None);
    let _ = writeln!(
        body,
        "\nWith the corrected matrix at eps = 0.3 (K = 40): on the plank the block {}; on an \
unbounded plank {}.",
        c3.stop_text().unwrap_or_else(|| "tracks".into()),
        u3.stop_text().unwrap_or_else(|| format!(
            "it reaches tf with |e_R(3)| = {}",
            at_text(&u3, 3.0, |p| p.e_r.norm())
        ))
    );
    out.keys.push(KeyRow::new(
        "5.17",
        5,
        "case2 eps = 1, K = 40, printed (F.22) matrix",
        on_plank_1,
        "not distinguished (the thesis prints this matrix)",
    ));
    Ok(())
}

/// Figure 5.21: case2, K = 40, eps = 0.3 and 1.
pub fn fig_5_21(ctx: &Ctx<'_>) -> Result<Output, CliError> {
    let setup = Config::contact(Case::Case2, 40.0).setup(ctx.base)?;
    let traj = data::local(&setup, &setup.jump_gains, true)?;
    let series = data::local_series(&setup, &traj);
    let tau = setup.reference.events[0].tau;
    let eps_list = [0.3, 1.0];
    let checked: Vec<PlantRun> = eps_list
        .iter()
        .map(|&e| data::plant(&setup, true, e, true, Some(&traj)))
        .collect();
    let any_exit = checked.iter().any(|r| r.stopped.is_some());
    let unbounded: Vec<PlantRun> = if any_exit {
        eps_list
            .iter()
            .map(|&e| data::plant(&setup, true, e, false, Some(&traj)))
            .collect()
    } else {
        Vec::new()
    };
    let mut files = Vec::new();
    let top = {
        let mut lines: Vec<Vec<(f64, f64)>> = checked
            .iter()
            .map(|r| plots::plant_line(r, 0.0, |p| p.x.norm()))
            .collect();
        lines.push(plots::local_line(&series, |q| (q.alpha + q.z).norm()));
        plots::y_max(lines.iter().map(Vec::as_slice)) * 1.15
    };
    for (unb, runs) in [(false, &checked), (true, &unbounded)] {
        if runs.is_empty() {
            continue;
        }
        let suffix = if unb { "-unbounded-plank" } else { "" };
        let plank = if unb {
            " — unbounded plank (domain check off)"
        } else {
            ""
        };
        let mut fig = Figure::new(
            &format!("Figure 5.21 (reproduced): case2 closed loop, free gain 0, contact K_p = K_d = 40: |x| (red) vs |α + ε z| (blue){plank}"),
            1,
            2,
        )
        .size(1400, 650);
        let mut rows = Vec::new();
        for (j, run) in runs.iter().enumerate() {
            StatePanel {
                title: format!("({}) ε = {}", ["a", "b"][j], run.eps),
                run,
                approx: &series,
                tau,
                approx_name: "|α + ε z| (closed-loop local model)",
                y_top: Some(top),
            }
            .draw(fig.panel_mut(0, j));
            rows.extend(plots::state_rows(
                &format!("eps_{}", run.eps),
                run,
                &setup,
                &traj,
            ));
        }
        files.push(ctx.png(&fig, &format!("fig-5.21{suffix}"))?);
        files.push(ctx.csv(&format!("fig-5.21{suffix}"), &STATE_HEADER, rows)?);
    }
    let mut body = String::new();
    let mut out = Output::default();
    for (i, run) in checked.iter().enumerate() {
        let _ = writeln!(body, "{}\n", impacts_text(run));
        let u = unbounded.get(i);
        let _ = writeln!(
            body,
            "eps = {}: |e_R| at 1.2 / 1.8 / 3 s on the plank {} / {} / {}{}.\n",
            run.eps,
            at_text(run, 1.2, |p| p.e_r.norm()),
            at_text(run, 1.8, |p| p.e_r.norm()),
            at_text(run, 3.0, |p| p.e_r.norm()),
            u.map_or(String::new(), |u| format!(
                "; unbounded plank {} / {} / {}{}",
                at_text(u, 1.2, |p| p.e_r.norm()),
                at_text(u, 1.8, |p| p.e_r.norm()),
                at_text(u, 3.0, |p| p.e_r.norm()),
                u.stop_text().map_or(String::new(), |t| format!(" ({t})"))
            ))
        );
        out.keys.push(KeyRow::new(
            "5.21",
            i as u32,
            format!("case2 K = 40, eps = {}: state trajectory", run.eps),
            format!(
                "on the plank: {}; unbounded: {}",
                run.stop_text().unwrap_or_else(|| "tracks".into()),
                u.map_or("same".into(), |u| u.stop_text().unwrap_or_else(|| format!(
                    "reaches tf, |e_R(3)| = {}",
                    at_text(u, 3.0, |p| p.e_r.norm())
                )))
            ),
            if run.eps < 0.5 {
                "well described after the impacts"
            } else {
                "less accurate, similar behaviour"
            },
        ));
    }
    let off: Vec<String> = checked
        .iter()
        .filter(|r| r.stopped.is_some())
        .map(|r| format!("{}", r.eps))
        .collect();
    let finish: Vec<String> = unbounded
        .iter()
        .filter(|r| r.stopped.is_none())
        .map(|r| format!("{}", r.eps))
        .collect();
    let _ = writeln!(
        body,
        "The thesis: at eps = 0.3 the state is well described after both impacts (the mode bars show \
the unspecified mode `10` in orange), at eps = 1 less so. Here the runs with eps = {} leave the \
plank; on an unbounded plank the runs with eps = {} reach tf (ERRATA, open question).",
        if off.is_empty() {
            "none".into()
        } else {
            off.join(", ")
        },
        if finish.is_empty() {
            "none".into()
        } else {
            finish.join(", ")
        },
    );
    out.sections.push(Section {
        id: "5.21",
        heading: "case2 closed loop, K_p = K_d = 40, eps = 0.3 and 1".into(),
        files,
        body,
    });
    Ok(out)
}

/// Figures 5.25 and F.10: case3, K = 40, eps = 1.
pub fn case3_k40(ctx: &Ctx<'_>) -> Result<Output, CliError> {
    let setup = Config::contact(Case::Case3, 40.0).setup(ctx.base)?;
    let traj = data::local(&setup, &setup.jump_gains, true)?;
    let series = data::local_series(&setup, &traj);
    let tau = setup.reference.events[0].tau;
    let run = data::plant(&setup, true, 1.0, true, Some(&traj));
    let mut out = Output::default();
    if ctx.wants("5.25") {
        let mut fig = Figure::new(
            "Figure 5.25 (reproduced): case3 closed loop, ε = 1, free gain 0, contact K_p = K_d = 40",
            1,
            2,
        )
        .size(1400, 650);
        StatePanel {
            title: "(a) |x| (red) vs |α + ε z| (blue)".into(),
            run: &run,
            approx: &series,
            tau,
            approx_name: "|α + ε z|",
            y_top: None,
        }
        .draw(fig.panel_mut(0, 0));
        {
            let p = fig.panel_mut(0, 1);
            p.title("(b) |x - ᾱ| (pink) vs |ε z| (green)")
                .x_label("t [s]")
                .y_label(format!("norm {STATE_UNITS}"));
            plots::mode_bands(p, &run, f64::NEG_INFINITY);
            plots::tau_line(p, tau);
            p.add(Series::new(
                "|x - ᾱ|",
                plots::error_line(&run, 0.0, |q| q.e_r.norm()),
                Style::solid(PINK).width(2),
            ));
            p.add(Series::new(
                "|ε z|",
                plots::local_line(&series, |q| q.z.norm()),
                Style::dashed(GREEN).width(2),
            ));
        }
        let files = vec![
            ctx.png(&fig, "fig-5.25")?,
            ctx.csv(
                "fig-5.25",
                &STATE_HEADER,
                plots::state_rows("case3_eps1", &run, &setup, &traj),
            )?,
        ];
        let mut body = String::new();
        let _ = writeln!(body, "{}\n", impacts_text(&run));
        let after = run
            .pts
            .iter()
            .find(|p| Some(p.t) > run.completion() && !p.unspecified)
            .map(|p| p.e_r.norm());
        let _ = writeln!(
            body,
            "| t [s] | \\|e_R\\| | \\|eps z\\| | \\|e_R - eps z\\| |\n|---|---|---|---|"
        );
        for t in [0.8, 1.2, 1.8, 3.0] {
            let _ = writeln!(
                body,
                "| {t} | {} | {} | {} |",
                at_text(&run, t, |p| p.e_r.norm()),
                at_text(&run, t, |p| p.eps_z.map_or(f64::NAN, |z| z.norm())),
                at_text(&run, t, |p| p
                    .eps_z
                    .map_or(f64::NAN, |z| (p.e_r - z).norm())),
            );
        }
        let below = run
            .pts
            .iter()
            .rev()
            .find(|p| p.eps_z.is_some_and(|z| p.e_r.norm() >= z.norm()))
            .map(|p| p.t);
        let _ = writeln!(
            body,
            "\n|e_R| just after the final impact: {}; at tf: {}. The thesis: the two trajectories \
coincide well although they jump at different times. Here they coincide in shape; at eps = 1 \
the plant's error converges faster than the local model predicts (|e_R| < |eps z| from \
t = {} s on), which the thesis also observes for case2 (discussion of Figures 5.19 and 5.20).",
            after.map_or("-".into(), g),
            at_text(&run, 3.0, |p| p.e_r.norm()),
            below.map_or("-".into(), |t| format!("{t:.3}"))
        );
        out.keys.push(KeyRow::new(
            "5.25",
            0,
            "case3 eps = 1, K = 40: |e_R| after the impacts -> at 3 s",
            format!(
                "{} -> {}",
                after.map_or("-".into(), g),
                at_text(&run, 3.0, |p| p.e_r.norm())
            ),
            "converges (figure only)",
        ));
        out.sections.push(Section {
            id: "5.25",
            heading: "case3 closed loop, K_p = K_d = 40, eps = 1".into(),
            files,
            body,
        });
    }
    if ctx.wants("F.10") {
        out.sections.push(fig_f10(ctx, &run, tau, &mut out.keys)?);
    }
    Ok(out)
}

fn fig_f10(
    ctx: &Ctx<'_>,
    run: &PlantRun,
    tau: f64,
    keys: &mut Vec<KeyRow>,
) -> Result<Section, CliError> {
    let mut fig = Figure::new(
        "Figure F.10 (reproduced): Euclidean error x - α (black) vs RS error x - ᾱ (purple), run of Figure 5.25",
        3,
        3,
    )
    .size(1500, 1150);
    let units = ["m", "m", "rad", "rad", "m/s", "m/s", "rad/s", "rad/s"];
    for (c, (name, unit)) in STATE_NAMES.iter().zip(units).enumerate() {
        let p = fig.panel_mut(c / 3, c % 3);
        p.title(format!("({}) {name}", (b'a' + c as u8) as char))
            .x_label("t [s]")
            .y_label(format!("error [{unit}]"));
        plots::mode_bands(p, run, f64::NEG_INFINITY);
        plots::tau_line(p, tau);
        p.add(Series::new(
            "Euclidean e_C",
            plots::plant_line(run, 0.0, |q| q.e_c[c]),
            Style::solid(Color::BLACK).width(2),
        ));
        p.add(Series::new(
            "RS e_R",
            plots::error_line(run, 0.0, |q| q.e_r[c]),
            Style::dashed(PURPLE).width(2),
        ));
    }
    {
        let p = fig.panel_mut(2, 2);
        p.title("(i) norms: peaking in |e_C| only")
            .x_label("t [s]")
            .y_label(format!("norm {STATE_UNITS}"));
        plots::mode_bands(p, run, f64::NEG_INFINITY);
        plots::tau_line(p, tau);
        p.add(Series::new(
            "|e_C|",
            plots::plant_line(run, 0.0, |q| q.e_c.norm()),
            Style::solid(Color::BLACK).width(2),
        ));
        p.add(Series::new(
            "|e_R|",
            plots::error_line(run, 0.0, |q| q.e_r.norm()),
            Style::dashed(PURPLE).width(2),
        ));
    }
    let mut rows = Vec::new();
    for q in &run.pts {
        let mut r = vec![
            f(q.t),
            if q.jump { "1" } else { "0" }.into(),
            crate::common::label(q.mode),
            if q.unspecified { "1" } else { "0" }.into(),
        ];
        r.extend(q.e_c.iter().map(|&v| f(v)));
        r.extend(q.e_r.iter().map(|&v| f(v)));
        r.push(f(q.e_c.norm()));
        r.push(f(q.e_r.norm()));
        rows.push(r);
    }
    let mut header: Vec<String> = ["t", "post_event", "mode", "unspecified"]
        .iter()
        .map(|s| (*s).to_owned())
        .collect();
    for pre in ["e_C", "e_R"] {
        for s in STATE_NAMES {
            header.push(format!("{pre}_{s}"));
        }
    }
    header.push("abs_e_C".into());
    header.push("abs_e_R".into());
    let h: Vec<&str> = header.iter().map(String::as_str).collect();
    let files = vec![ctx.png(&fig, "fig-F.10")?, ctx.csv("fig-F.10", &h, rows)?];
    let (tc, max_c) = run
        .pts
        .iter()
        .map(|p| (p.t, p.e_c.norm()))
        .fold((f64::NAN, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    let (tr, max_r) = run
        .pts
        .iter()
        .filter(|p| !p.unspecified)
        .map(|p| (p.t, p.e_r.norm()))
        .filter(|p| p.1.is_finite())
        .fold((f64::NAN, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    let mut body = String::new();
    let _ = writeln!(
        body,
        "Peak of the Euclidean error |x - alpha|: {} at t = {tc:.3} s (between tau = 1 s and the \
plant's completing impact at {} s, while the reference is already in contact and the plant is \
not, or only with one corner); peak of the RS error |x - alphabar| outside the unspecified \
modes: {} at t = {tr:.3} s; ratio {:.1}. The thesis: the Euclidean error shows multiple jumps \
with much higher peaks, the RS error does not (peaking, Section 3.1). The velocities carry the \
peak: (f) ydot_l (the reference rests on the plank after tau while the block still falls at \
about 3 m/s) and (g) thetadot_l (the block rotates about its first contact corner).",
        g(max_c),
        run.completion().map_or("-".into(), |t| format!("{t:.4}")),
        g(max_r),
        max_c / max_r
    );
    keys.push(KeyRow::new(
        "F.10",
        0,
        "case3 eps = 1, K = 40: peak |e_C| / peak |e_R| (peaking)",
        format!("{} / {} = {:.1}", g(max_c), g(max_r), max_c / max_r),
        "Euclidean error peaks, RS error does not (figure only)",
    ));
    Ok(Section {
        id: "F.10",
        heading: "Euclidean versus reference-spreading error, components".into(),
        files,
        body,
    })
}

/// Figure 5.26: (3.18) vs (3.19), free and contact gains 40, case3, eps = 1.
pub fn strategies(ctx: &Ctx<'_>) -> Result<Output, CliError> {
    let mk = |s| {
        let mut c = Config::contact(Case::Case3, 40.0);
        c.free = 40.0;
        c.strategy = s;
        c.setup(ctx.base)
    };
    let a = mk(UnspecifiedStrategy::Feedforward)?;
    let b = mk(UnspecifiedStrategy::HoldFeedback)?;
    let traj = data::local(&a, &a.jump_gains, true)?;
    let series = data::local_series(&a, &traj);
    let tau = a.reference.events[0].tau;
    let ra = data::plant(&a, true, 1.0, true, Some(&traj));
    let rb = data::plant(&b, true, 1.0, true, Some(&traj));
    let mut fig = Figure::new(
        "Figure 5.26 (reproduced): case3, ε = 1, free and contact gains K_p = K_d = 40: |x| (red) vs |α + ε z| (blue)",
        1,
        2,
    )
    .size(1400, 650);
    for (j, (title, run)) in [
        ("(a) unspecified modes: feedforward only (3.18)", &ra),
        ("(b) unspecified modes: frozen feedback (3.19)", &rb),
    ]
    .into_iter()
    .enumerate()
    {
        StatePanel {
            title: title.into(),
            run,
            approx: &series,
            tau,
            approx_name: "|α + ε z| (closed-loop local model)",
            y_top: None,
        }
        .draw(fig.panel_mut(0, j));
    }
    let mut rows = plots::state_rows("a_3.18", &ra, &a, &traj);
    rows.extend(plots::state_rows("b_3.19", &rb, &b, &traj));
    let files = vec![
        ctx.png(&fig, "fig-5.26")?,
        ctx.csv("fig-5.26", &STATE_HEADER, rows)?,
    ];
    let diff = ra
        .pts
        .iter()
        .filter(|p| !p.jump)
        .filter_map(|p| rb.at(p.t).map(|q| (p.x - q.x).norm()))
        .fold(0.0, f64::max);
    let scale = ra.pts.iter().map(|p| p.x.norm()).fold(0.0, f64::max);
    // The frozen feedback of (3.19) at the first impact.
    let mut sim = EventSimulator::new(b.model.clone(), sim_options(true, SIMULTANEITY));
    let mut law = RsLaw::new(&b.reference, &b.gains, UnspecifiedStrategy::HoldFeedback);
    let x0 = b.initial_state(1.0, &b.scenario.perturbation.direction);
    let _ = run_episode(&mut sim, &b.reference, &mut law, &x0, &[tau + 0.2]);
    let frozen = law.frozen_feedback();
    let thesis = nalgebra::SVector::<f64, 3>::from(FROZEN_FEEDBACK_CASE3);
    let mut body = String::new();
    let _ = writeln!(body, "{}\n", impacts_text(&ra));
    let _ = writeln!(
        body,
        "Largest state difference between (a) and (b) over the horizon: {} (state norm up to {}): \
indistinguishable, as in the thesis. |e_R| at 1.8 / 3 s: (3.18) {} / {}, (3.19) {} / {}.\n",
        g(diff),
        g(scale),
        at_text(&ra, 1.8, |p| p.e_r.norm()),
        at_text(&ra, 3.0, |p| p.e_r.norm()),
        at_text(&rb, 1.8, |p| p.e_r.norm()),
        at_text(&rb, 3.0, |p| p.e_r.norm()),
    );
    let dev: Vec<String> = (0..3)
        .map(|i| format!("{:.4}", (frozen[i].abs() - thesis[i].abs()).abs()))
        .collect();
    let _ = writeln!(
        body,
        "Frozen feedback of (3.19) at the first impact t_1 = {} s, -K(t_1) (x(t_1) - alphabar(t_1)) \
= {} (N, N, N m); the thesis prints {}. The sign: the thesis prints K e, refspread stores the \
applied -K e. The magnitudes differ by ({}): the forces to the printed digits; the torque \
entry depends on the impact time and state, which the thesis computed with ode45 at 1e-3.",
        ra.events
            .first()
            .map_or("-".into(), |e| format!("{:.4}", e.t)),
        vec_text(&frozen, 4),
        vec_text(&thesis, 4),
        dev.join(", ")
    );
    let keys = vec![
        KeyRow::new(
            "5.26",
            0,
            "case3 eps = 1, free + contact K = 40: frozen feedback (3.19) at the first impact",
            vec_text(&frozen, 4),
            format!("{} (prints K e; we store -K e)", vec_text(&thesis, 4)),
        ),
        KeyRow::new(
            "5.26",
            1,
            "(3.18) vs (3.19): largest state difference",
            g(diff),
            "indistinguishable",
        ),
    ];
    Ok(Output {
        sections: vec![Section {
            id: "5.26",
            heading: "unspecified-mode strategies (3.18) and (3.19)".into(),
            files,
            body,
        }],
        keys,
    })
}
