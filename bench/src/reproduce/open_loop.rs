//! Section 5.3: the open-loop local model with the correct and the
//! incorrect jump gain (Figures 5.10, 5.11, 5.14, 5.15).

use std::fmt::Write as _;

use refspread::homogenization::LocalTrajectory;
use refspread::plot::{Color, Figure, Scale, Series, Style};
use refspread::scenario::Case;

use super::data::{self, Config, LocalPt, PlantRun};
use super::plots::{self, APPROX, STATE_HEADER, STATE_UNITS, StatePanel};
use super::{Ctx, KeyRow, Output, Section};
use crate::output::{f, g};
use crate::simulate::event_rows;

/// Figures 5.10 and 5.11 (case1, eps = 0.01).
pub fn case1(ctx: &Ctx<'_>) -> Result<Output, crate::error::CliError> {
    open(ctx, Case::Case1, ["5.10", "5.11"], 0.01)
}

/// Figures 5.14 and 5.15 (case2, eps = 0.0005).
pub fn case2(ctx: &Ctx<'_>) -> Result<Output, crate::error::CliError> {
    open(ctx, Case::Case2, ["5.14", "5.15"], 0.0005)
}

struct Local {
    traj: LocalTrajectory<8>,
    series: Vec<LocalPt>,
}

fn open(
    ctx: &Ctx<'_>,
    case: Case,
    [zid, xid]: [&'static str; 2],
    eps: f64,
) -> Result<Output, crate::error::CliError> {
    let setup = Config::contact(case, 0.0).setup(ctx.base)?;
    let wrong_gains = data::swapped(&setup.jump_gains);
    let mk = |gains| -> Result<Local, crate::error::CliError> {
        let traj = data::local(&setup, gains, false)?;
        let series = data::local_series(&setup, &traj);
        Ok(Local { traj, series })
    };
    let right = mk(&setup.jump_gains)?;
    let wrong = mk(&wrong_gains)?;
    let mut out = Output::default();
    let name = case.as_str();
    let tau = setup.reference.events[0].tau;
    let seq = |l: &Local| {
        let sel = l.traj.jumps[0].2;
        setup.jump_gains.sequences[sel.sequence]
            .sequence
            .notation(2)
    };

    if ctx.wants(zid) {
        let mut fig = Figure::new(
            &format!(
                "Figure {zid} (reproduced): |z_{name}(t)| of the open-loop positive homogenization"
            ),
            1,
            3,
        )
        .size(1800, 620);
        let lines: Vec<Vec<(f64, f64)>> = [&right, &wrong]
            .iter()
            .map(|l| plots::local_line(&l.series, |p| p.z.norm()))
            .collect();
        let top = plots::y_max(lines.iter().map(Vec::as_slice)) * 30.0;
        let bottom = lines
            .iter()
            .flatten()
            .map(|p| p.1)
            .filter(|y| y.is_finite() && *y > 0.0)
            .fold(f64::INFINITY, f64::min)
            * 0.7;
        for (j, title) in [
            "(a) correct jump gain (5.26)",
            "(b) incorrect jump gain (reversed shaping condition)",
        ]
        .iter()
        .enumerate()
        {
            let p = fig.panel_mut(0, j);
            p.title(*title)
                .x_label("t [s]")
                .y_label(format!("|z| {STATE_UNITS}, log scale"))
                .y_scale(Scale::Log10)
                .y_range(bottom, top);
            plots::tau_line(p, tau);
            p.add(Series::new(
                if j == 0 { "gain of (b)" } else { "gain of (a)" },
                lines[1 - j].clone(),
                Style::dotted(Color::GREY).width(2),
            ));
            p.add(Series::new(
                format!("|z_{name}|"),
                lines[j].clone(),
                Style::solid(APPROX).width(2),
            ));
        }
        {
            let diff: Vec<(f64, f64)> = right
                .series
                .iter()
                .zip(&wrong.series)
                .map(|(a, b)| (a.t, (a.z - b.z).norm()))
                .collect();
            let p = fig.panel_mut(0, 2);
            p.title("(c) difference |z_correct - z_incorrect|")
                .x_label("t [s]")
                .y_label(format!("|Δz| {STATE_UNITS}, log scale"))
                .y_scale(Scale::Log10);
            let (lo, hi) = diff
                .iter()
                .map(|p| p.1)
                .filter(|y| y.is_finite() && *y > 0.0)
                .fold((f64::INFINITY, 0.0_f64), |(a, b), y| (a.min(y), b.max(y)));
            if hi > 0.0 {
                p.y_range(lo * 0.5, hi * 30.0);
            }
            plots::tau_line(p, tau);
            p.add(Series::new(
                "|Δz| (0 before τ)",
                diff,
                Style::solid(Color::BLACK).width(2),
            ));
        }
        let mut files = vec![ctx.png(&fig, &format!("fig-{zid}"))?];
        let rows = right.series.iter().zip(&wrong.series).map(|(a, b)| {
            let mut r = vec![
                f(a.t),
                if a.jump { "1" } else { "0" }.to_owned(),
                f(a.z.norm()),
                f(b.z.norm()),
            ];
            r.extend(a.z.iter().map(|&v| f(v)));
            r.extend(b.z.iter().map(|&v| f(v)));
            r
        });
        let mut header = vec![
            "t".to_owned(),
            "post_jump".into(),
            "abs_z_correct".into(),
            "abs_z_incorrect".into(),
        ];
        for which in ["correct", "incorrect"] {
            for s in crate::simulate::STATE_NAMES {
                header.push(format!("z_{s}_{which}"));
            }
        }
        let h: Vec<&str> = header.iter().map(String::as_str).collect();
        files.push(ctx.csv(&format!("fig-{zid}"), &h, rows)?);

        let (pre, post) = (right.traj.jumps[0].0, right.traj.jumps[0].1);
        let post_wrong = wrong.traj.jumps[0].1;
        let end = |l: &Local| l.traj.z(setup.reference.tf).norm();
        let shaping = setup.jump_gains.shaping().map_or(f64::NAN, |a| a.dot(&pre));
        let mut body = String::new();
        let _ = writeln!(
            body,
            "| quantity | correct gain | incorrect gain |\n|---|---|---|\n\
| sequence applied at tau | `{}` | the other sequence's gain |\n\
| \\|z(tau-)\\| | {} | {} |\n| \\|z(tau+)\\| | {} | {} |\n| \\|z(3 s)\\| | {} | {} |\n",
            seq(&right),
            g(pre.norm()),
            g(pre.norm()),
            g(post.norm()),
            g(post_wrong.norm()),
            g(end(&right)),
            g(end(&wrong)),
        );
        let _ = writeln!(
            body,
            "The jump shaping condition (5.26) evaluates to (a^{{01<-00}} - a^{{10<-00}})^T z(tau-) \
= -0.2 z_theta = {} ({}: the {} corner is predicted to hit first). Before tau both \
trajectories coincide; after the jump they separate, as in the thesis. The thesis prints no \
numbers for this figure{}.",
            g(shaping),
            if shaping <= 0.0 { "<= 0" } else { "> 0" },
            if shaping <= 0.0 { "left" } else { "right" },
            if case == Case::Case1 {
                "; it notes that z_case1 is unchanged up to the impact (|z(tau-)| = |z(t0)| = 0.3, \
here exactly so), and the post-jump velocity entries inherit the (E.5)/(E.6) difference"
            } else {
                "; it notes that the pre-jump norm is not constant (the plank perturbation) and that \
the post-jump norm grows much faster than for case1, which is what is seen here"
            }
        );
        out.sections.push(Section {
            id: zid,
            heading: format!("|z_{name}|, correct vs incorrect jump gain"),
            files,
            body,
        });
        out.keys.push(KeyRow::new(
            zid,
            0,
            format!("{name}: sequence selected by (5.26), |z(tau+)| correct / incorrect"),
            format!(
                "{}, {} / {}",
                seq(&right),
                g(post.norm()),
                g(post_wrong.norm())
            ),
            if case == Case::Case1 {
                "11<-01<-00 (left corner first)"
            } else {
                "11<-10<-00 (right corner first)"
            },
        ));
    }

    if ctx.wants(xid) {
        let checked = data::plant(&setup, false, eps, true, Some(&right.traj));
        let checked_wrong = data::plant(&setup, false, eps, true, Some(&wrong.traj));
        let exit = checked.exit_time();
        let mut variants = vec![(true, checked, checked_wrong)];
        if exit.is_some() || variants[0].2.exit_time().is_some() {
            variants.push((
                false,
                data::plant(&setup, false, eps, false, Some(&right.traj)),
                data::plant(&setup, false, eps, false, Some(&wrong.traj)),
            ));
        }
        let mut files = Vec::new();
        let mut body = String::new();
        for (check, run, wrong_run) in &variants {
            let suffix = if *check { "" } else { "-unbounded-plank" };
            let plank = if *check {
                ""
            } else {
                " — unbounded plank (domain check off, as in the thesis)"
            };
            let mut fig = Figure::new(
                &format!(
                    "Figure {xid} (reproduced): |x_{name}| (red) vs |α + ε z_{name}| (blue), ε = {eps}, open loop{plank}"
                ),
                1,
                2,
            )
            .size(1400, 620);
            StatePanel {
                title: "(a) correct jump gain".into(),
                run,
                approx: &right.series,
                tau,
                approx_name: "|α + ε z|",
                y_top: None,
            }
            .draw(fig.panel_mut(0, 0));
            StatePanel {
                title: "(b) incorrect jump gain".into(),
                run: wrong_run,
                approx: &wrong.series,
                tau,
                approx_name: "|α + ε z| (incorrect gain)",
                y_top: None,
            }
            .draw(fig.panel_mut(0, 1));
            files.push(ctx.png(&fig, &format!("fig-{xid}{suffix}"))?);
            let mut rows = plots::state_rows("a_correct", run, &setup, &right.traj);
            rows.extend(plots::state_rows(
                "b_incorrect",
                wrong_run,
                &setup,
                &wrong.traj,
            ));
            files.push(ctx.csv(&format!("fig-{xid}{suffix}"), &STATE_HEADER, rows)?);
        }
        let (_, run, wrong_run) = variants.last().expect("one variant");
        let _ = writeln!(body, "{}", impacts_text(run));
        let _ = writeln!(
            body,
            "\nFirst-order error |x - alphabar - eps z| with eps = {eps}{}:\n\n\
| t [s] | correct gain | incorrect gain |\n|---|---|---|",
            if variants.len() > 1 {
                " (unbounded plank)"
            } else {
                ""
            }
        );
        for t in [1.2, 1.8, 3.0] {
            let e = |r: &PlantRun| {
                r.at(t)
                    .and_then(|p| p.eps_z.map(|z| (p.e_r - z).norm()))
                    .map_or("-".to_owned(), g)
            };
            let _ = writeln!(body, "| {t} | {} | {} |", e(run), e(wrong_run));
        }
        let peak = run
            .pts
            .iter()
            .filter(|p| p.unspecified)
            .map(|p| p.x.norm())
            .fold(f64::NAN, f64::max);
        if let Some(exit) = exit {
            let _ = writeln!(
                body,
                "\nOn the plank (domain checked) the block slides off at t = {exit:.3} s: the \
curves stop there (cross). The `-unbounded-plank` files repeat the run without the check, as \
the thesis's simulations did."
            );
            out.keys.push(KeyRow::new(
                xid,
                1,
                format!("{name} open loop, eps = {eps}: block on the plank"),
                format!("slides off at t = {exit:.3} s"),
                "not checked (unbounded plank)",
            ));
        }
        if peak.is_finite() && case == Case::Case1 {
            let _ = writeln!(
                body,
                "\nIn the unspecified single-contact mode |x| reaches {} (the thesis's \"disjoint \
red dot\" at |x(t ~ 1)| ~ 7).",
                g(peak)
            );
        }
        let corr = run
            .at(3.0)
            .and_then(|p| p.eps_z.map(|z| (p.e_r - z).norm()));
        let inc = wrong_run
            .at(3.0)
            .and_then(|p| p.eps_z.map(|z| (p.e_r - z).norm()));
        out.keys.push(KeyRow::new(
            xid,
            0,
            format!("{name}, eps = {eps}: |x - alphabar - eps z| at 3 s, correct / incorrect gain"),
            format!(
                "{} / {}",
                corr.map_or("-".into(), g),
                inc.map_or("-".into(), g)
            ),
            "coincide only with the correct gain",
        ));
        out.sections.push(Section {
            id: xid,
            heading: format!("|x_{name}| vs |alpha + eps z_{name}|, eps = {eps}"),
            files,
            body,
        });
    }
    Ok(out)
}

/// "Impacts: 0.8507 s guard 2 (10), ..." with the stop reason.
pub fn impacts_text(run: &PlantRun) -> String {
    let ev: Vec<String> = event_rows(&run.events, 2)
        .iter()
        .map(|e| {
            let digits = if run.eps < 0.01 { 6 } else { 4 };
            format!("{:.digits$} s (guard {}, mode {})", e.t, e.guard, e.mode)
        })
        .collect();
    let mut s = format!(
        "Plant impacts (eps = {}): {}.",
        run.eps,
        if ev.is_empty() {
            "none".to_owned()
        } else {
            ev.join(", ")
        }
    );
    if let Some(t) = run.stop_text() {
        let _ = write!(s, " The run {t}.");
    }
    s
}
