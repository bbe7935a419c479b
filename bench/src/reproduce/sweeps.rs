//! The eps sweeps (Figures 5.12, 5.20, 5.24) with the sweep module's code:
//! solid |x - alphabar| and dashed |eps z| against eps at t = 0.8, 1.2, 1.8,
//! 3 s in the thesis's colours, and the relative first-order error.

use std::fmt::Write as _;

use indicatif::ProgressBar;
use refspread::plot::Figure;
use refspread::scenario::Case;

use super::data::{self, Config};
use super::{Ctx, KeyRow, Output, Section};
use crate::common::{LoopArg, THESIS_TIMES};
use crate::error::CliError;
use crate::output::{f, g};
use crate::sweep::{BREAKDOWN, EpsRange, Point, breakdown, compute, norm_panel, rel_panel};

/// Colour of the strip over the eps where the block leaves the plank.
const OFF_PLANK: refspread::plot::Color = refspread::plot::Color(150, 150, 150);

/// One row of a sweep figure.
struct Row {
    loop_: LoopArg,
    range: EpsRange,
    /// What the thesis reads off the figure as breakdown eps (None: not stated).
    thesis: Option<&'static str>,
    /// Domain checked, then unbounded plank.
    points: [Vec<Vec<Point>>; 2],
}

fn range(lo: f64, n: usize) -> EpsRange {
    EpsRange { lo, hi: 1.0, n }
}

/// Figure 5.12: case1 open loop.
pub fn fig_5_12(ctx: &Ctx<'_>) -> Result<Output, CliError> {
    sweep_figure(
        ctx,
        "5.12",
        Case::Case1,
        &[(LoopArg::Open, range(1e-4, 25), Some("about 0.15"))],
    )
}

/// Figure 5.20: case2, (a) open loop (= Figure 5.16), (b) closed loop K = 40.
pub fn fig_5_20(ctx: &Ctx<'_>) -> Result<Output, CliError> {
    sweep_figure(
        ctx,
        "5.20",
        Case::Case2,
        &[
            (LoopArg::Open, range(1e-5, 26), Some("about 0.002")),
            (LoopArg::Closed, range(1e-4, 25), Some("about 0.3")),
        ],
    )
}

/// Figure 5.24: case3, (a) open loop, (b) closed loop K = 40.
pub fn fig_5_24(ctx: &Ctx<'_>) -> Result<Output, CliError> {
    sweep_figure(
        ctx,
        "5.24",
        Case::Case3,
        &[
            (LoopArg::Open, range(1e-4, 25), None),
            (
                LoopArg::Closed,
                range(1e-4, 25),
                Some("accurate over the whole range"),
            ),
        ],
    )
}

fn loop_text(l: LoopArg) -> &'static str {
    match l {
        LoopArg::Open => "open loop",
        LoopArg::Closed => "closed loop, free gain 0, contact K_p = K_d = 40",
    }
}

fn sweep_figure(
    ctx: &Ctx<'_>,
    id: &'static str,
    case: Case,
    spec: &[(LoopArg, EpsRange, Option<&'static str>)],
) -> Result<Output, CliError> {
    let setup = Config::contact(case, 40.0).setup(ctx.base)?;
    let times: Vec<f64> = THESIS_TIMES.to_vec();
    let hidden = ProgressBar::hidden();
    let mut rows = Vec::new();
    for &(loop_, range, thesis) in spec {
        let traj = data::local(&setup, &setup.jump_gains, loop_ == LoopArg::Closed)?;
        let eps = range.values();
        let checked = compute(&setup, &traj, loop_, &eps, &times, true, &hidden);
        let unbounded = compute(&setup, &traj, loop_, &eps, &times, false, &hidden);
        rows.push(Row {
            loop_,
            range,
            thesis,
            points: [checked, unbounded],
        });
    }
    let name = case.as_str();
    let mut files = Vec::new();
    for (v, suffix) in [(0, ""), (1, "-unbounded-plank")] {
        let plank = if v == 1 {
            " — unbounded plank (as the thesis)"
        } else {
            " — plank checked"
        };
        let mut fig = Figure::new(
            &format!("Figure {id} (reproduced): {name}, |x - ᾱ| (solid) vs |ε z| (dashed){plank}"),
            rows.len(),
            2,
        )
        .size(1400, 40 + 560 * rows.len() as u32);
        for (i, row) in rows.iter().enumerate() {
            let letter = if rows.len() > 1 {
                format!("({}) ", ["a", "b"][i])
            } else {
                String::new()
            };
            let pts = &row.points[v];
            let np = fig.panel_mut(i, 0);
            np.title(format!("{letter}{}", loop_text(row.loop_)));
            norm_panel(np, pts, &times);
            if let Some(e) = first_invalid(pts) {
                np.band(e, row.range.hi, "off plank", OFF_PLANK);
            }
            let rp = fig.panel_mut(i, 1);
            rp.title(format!(
                "{letter}relative first-order error |e_R - ε z| / |ε z|"
            ));
            rel_panel(rp, pts, &times, (row.range.lo, row.range.hi));
            if let Some(e) = first_invalid(pts) {
                rp.band(e, row.range.hi, "off plank", OFF_PLANK);
            }
        }
        files.push(ctx.png(&fig, &format!("fig-{id}{suffix}"))?);
        let csv_rows = rows.iter().flat_map(|row| {
            row.points[v].iter().flatten().map(move |p| {
                let mut r = vec![row.loop_.as_str().to_owned(), f(p.eps), f(p.t)];
                match &p.value {
                    Ok(x) => r.extend([
                        "1".into(),
                        f(x.e_r),
                        f(x.eps_z),
                        f(x.pred),
                        f(x.rel()),
                        x.mode.clone(),
                        String::new(),
                    ]),
                    Err(reason) => r.extend([
                        "0".into(),
                        "nan".into(),
                        "nan".into(),
                        "nan".into(),
                        "nan".into(),
                        String::new(),
                        reason.clone(),
                    ]),
                }
                r
            })
        });
        files.push(ctx.csv(
            &format!("fig-{id}{suffix}"),
            &[
                "loop",
                "eps",
                "t",
                "valid",
                "abs_x_minus_alphabar",
                "abs_eps_z",
                "abs_e_R_minus_eps_z",
                "rel_err",
                "mode",
                "reason",
            ],
            csv_rows,
        )?);
    }
    let mut out = Output::default();
    let mut body = String::new();
    let _ = writeln!(
        body,
        "Breakdown eps (first grid eps with |e_R - eps z| / |eps z| > {:.0} %):\n\n\
| run | plank | t = 0.8 s | t = 1.2 s | t = 1.8 s | t = 3 s | whole horizon | thesis |\n|---|---|---|---|---|---|---|---|",
        BREAKDOWN * 100.0
    );
    let mut notes = String::new();
    for (i, row) in rows.iter().enumerate() {
        for v in [1, 0] {
            let b = breakdown(&row.points[v], &times);
            let cells: Vec<String> = b
                .iter()
                .enumerate()
                .map(|(j, (_, e))| match e {
                    Some(e) => g(*e),
                    None => match last_valid(&row.points[v], j) {
                        Some(l) if l < row.range.hi => {
                            format!("> {} (off the plank beyond)", g(l))
                        }
                        Some(_) => "> 1".to_owned(),
                        None => "no valid point".to_owned(),
                    },
                })
                .collect();
            let whole = b.iter().filter_map(|(_, e)| *e).fold(f64::NAN, f64::min);
            let whole_s = if whole.is_finite() {
                g(whole)
            } else if first_invalid(&row.points[v]).is_some() {
                "none before the block leaves the plank".into()
            } else {
                "> 1".into()
            };
            let _ = writeln!(
                body,
                "| {} ({} log-spaced eps from {} to 1) | {} | {} | {whole_s} | {} |",
                loop_text(row.loop_),
                row.range.n,
                g(row.range.lo),
                if v == 1 { "unbounded" } else { "checked" },
                cells.join(" | "),
                if v == 1 {
                    row.thesis.unwrap_or("-")
                } else {
                    ""
                }
            );
            if v == 1 {
                let t3 = b.last().and_then(|(_, e)| *e);
                out.keys.push(KeyRow::new(
                    id,
                    i as u32,
                    format!(
                        "{name} {}: breakdown eps (whole horizon; at 3 s), unbounded plank",
                        row.loop_.as_str()
                    ),
                    format!("{whole_s}; {}", t3.map_or("> 1".into(), g)),
                    row.thesis.unwrap_or("not stated"),
                ));
            }
        }
        if let Some(e) = first_invalid(&row.points[0]) {
            let reason = row.points[0]
                .iter()
                .flatten()
                .find_map(|p| p.value.as_ref().err().map(|r| (p.eps, r.clone())));
            let _ = writeln!(
                notes,
                "\n{}: with the plank checked the block leaves the plank for eps >= {} (first: \
eps = {}: {}).",
                loop_text(row.loop_),
                g(e),
                reason.as_ref().map_or("-".into(), |r| g(r.0)),
                reason.map_or(String::new(), |r| r
                    .1
                    .split(" (pass")
                    .next()
                    .unwrap_or("")
                    .to_owned())
            );
        }
    }
    body.push_str(&notes);
    let _ = writeln!(
        body,
        "\nThe thesis reads its breakdown where solid and dashed lines visibly diverge; the \
criterion here is a 10 % relative error on a log grid (three or four points per decade), so \
agreement within a factor of about two is what can be expected. {}",
        match case {
            Case::Case1 =>
                "Before and just after the impact (beige, red) the prediction holds over the whole \
range, as in the thesis; the blue (3 s) line departs first.",
            Case::Case2 =>
                "Panel (a) is also Figure 5.16. Open loop breaks down two decades earlier than case1; \
feedback extends the range by two decades, as in the thesis.",
            Case::Case3 =>
                "Closed loop keeps the prediction accurate far beyond the open-loop range.",
        }
    );
    out.sections.push(Section {
        id,
        heading: format!("{name} over eps"),
        files,
        body,
    });
    Ok(out)
}

/// The largest eps with a valid point at sample time `j`.
fn last_valid(rows: &[Vec<Point>], j: usize) -> Option<f64> {
    rows.iter()
        .rev()
        .find(|r| r[j].value.is_ok())
        .map(|r| r[j].eps)
}

/// The smallest eps with any invalid (off-plank) point.
fn first_invalid(rows: &[Vec<Point>]) -> Option<f64> {
    rows.iter()
        .find(|r| r.iter().any(|p| p.value.is_err()))
        .map(|r| r[0].eps)
}
