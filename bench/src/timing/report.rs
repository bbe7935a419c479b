//! What the timing study writes: timing.csv (one row per episode),
//! timing.json (cells and budget, as `--json` prints it), report.md, and
//! two figures: heatmaps of rate × delay per controller, and the metrics
//! against delay with RS and classic on the same axes.

use super::grid::{duration, micros};
use super::metrics::{self, CellMetrics};
use super::{Findings, Plan, Start};
use crate::error::{CliError, io_error};
use crate::output::{Csv, f, g, num, table};
use refspread::control::ControllerKind;
use refspread::plot::{Figure, Heatmap, Marker, Style, palette};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// One number of a cell's summary, for a figure.
type Metric = fn(&CellMetrics) -> f64;

/// The files written.
pub struct Files {
    /// Their paths.
    pub paths: Vec<PathBuf>,
}

/// `timing.csv`'s columns.
pub const CSV_HEADER: [&str; 17] = [
    "rate_hz",
    "delay_us",
    "jitter",
    "loss",
    "controller",
    "inject",
    "episode",
    "eps",
    "a",
    "converged",
    "e_final",
    "first_impact_s",
    "peak_e",
    "peak_u",
    "min_contact_force",
    "left_domain",
    "saturated_ticks",
];

/// Write every file into `dir`.
pub fn write(study: &Plan, found: &Findings, dir: &Path) -> Result<Files, CliError> {
    let mut paths = vec![];
    let csv_path = dir.join("timing.csv");
    let mut csv = Csv::create(&csv_path, &CSV_HEADER)?;
    for (cell, eps) in study.cells.iter().zip(&found.episodes) {
        for (i, m) in eps.iter().enumerate() {
            let episode = i as u32 + 1;
            let (eps_size, a) = study.perturbations[i];
            csv.row(&[
                f(study.rates[cell.rate]),
                f(micros(study.delays[cell.delay])),
                study.jitter.label(),
                f(study.loss),
                cell.controller.to_string(),
                cell.inject.clone(),
                episode.to_string(),
                f(eps_size),
                a.map_or(String::new(), f),
                u8::from(m.converged(study.converged_below)).to_string(),
                f(m.e_final),
                f(m.first_impact),
                f(m.peak_e),
                f(m.peak_u),
                f(m.min_contact_force),
                u8::from(m.left_domain).to_string(),
                m.saturated_ticks.to_string(),
            ])?;
        }
    }
    csv.finish()?;
    paths.push(csv_path);

    let json_path = dir.join("timing.json");
    let text = serde_json::to_string_pretty(&json(study, found))
        .map_err(|e| CliError::internal(format!("cannot format JSON: {e}")))?;
    std::fs::write(&json_path, text + "\n").map_err(|e| io_error(&json_path, &e))?;
    paths.push(json_path);

    let heat = dir.join("timing-heatmaps.png");
    heatmaps(study, &found.cells).save_png(&heat)?;
    paths.push(heat);
    let curves_path = dir.join("timing-curves.png");
    curves(study, &found.cells).save_png(&curves_path)?;
    paths.push(curves_path);

    let md = dir.join("report.md");
    std::fs::write(&md, markdown(study, found)).map_err(|e| io_error(&md, &e))?;
    paths.push(md);
    Ok(Files { paths })
}

/// The cell of (rate, delay, controller).
fn cell_of(
    study: &Plan,
    cells: &[CellMetrics],
    r: usize,
    d: usize,
    c: ControllerKind,
) -> CellMetrics {
    let i = study
        .cells
        .iter()
        .position(|x| x.rate == r && x.delay == d && x.controller == c)
        .expect("every combination is a cell");
    cells[i]
}

/// `(rate_hz, controller, max_delay_s)` per rate and controller.
pub fn budgets(study: &Plan, cells: &[CellMetrics]) -> Vec<(f64, ControllerKind, Option<f64>)> {
    let mut out = vec![];
    for (r, &rate_hz) in study.rates.iter().enumerate() {
        for &c in &study.controllers {
            let success: Vec<f64> = (0..study.delays.len())
                .map(|d| cell_of(study, cells, r, d, c).success_rate)
                .collect();
            out.push((rate_hz, c, metrics::budget(&study.delays, &success)));
        }
    }
    out
}

/// The `--json` object (and timing.json): `grid`, `budget`, `elapsed_s`.
pub fn json(study: &Plan, found: &Findings) -> Value {
    let grid: Vec<Value> = study
        .cells
        .iter()
        .zip(&found.cells)
        .map(|(cell, m)| {
            json!({
                "rate_hz": study.rates[cell.rate],
                "delay_us": micros(study.delays[cell.delay]),
                "jitter": study.jitter.label(),
                "loss": study.loss,
                "controller": cell.controller.as_str(),
                "episodes": m.episodes,
                "success_rate": num(m.success_rate),
                "e_final_p50": num(m.e_final_p50),
                "e_final_max": num(m.e_final_max),
                "peak_e_p50": num(m.peak_e_p50),
                "peak_u_p50": num(m.peak_u_p50),
                "min_contact_force": num(m.min_contact_force),
                "left_domain": m.left_domain,
            })
        })
        .collect();
    let budget: Vec<Value> = budgets(study, &found.cells)
        .into_iter()
        .map(|(rate, c, d)| {
            json!({
                "rate_hz": rate,
                "controller": c.as_str(),
                "max_delay_us": d.map(micros),
            })
        })
        .collect();
    json!({
        "scenario": study.scenario,
        "system": study.system,
        "grid": grid,
        "budget": budget,
        "elapsed_s": found.elapsed_s,
    })
}

/// Row/column edges and labelled ticks for a heatmap over indices.
fn index_axis(labels: &[String]) -> (Vec<f64>, Vec<(f64, String)>) {
    let edges = (0..=labels.len()).map(|i| i as f64 - 0.5).collect();
    let ticks = labels
        .iter()
        .enumerate()
        .map(|(i, l)| (i as f64, l.clone()))
        .collect();
    (edges, ticks)
}

fn delay_labels(study: &Plan) -> Vec<String> {
    study.delays.iter().map(|&d| duration(d)).collect()
}

fn rate_labels(study: &Plan) -> Vec<String> {
    study.rates.iter().map(|r| format!("{r}")).collect()
}

/// Rate × delay → success rate (top row) and p50 `|e_R|(tf)` (bottom), a
/// column per controller.
pub fn heatmaps(study: &Plan, cells: &[CellMetrics]) -> Figure {
    let nc = study.controllers.len();
    let mut fig = Figure::new(
        &format!(
            "Timing study: {} episodes per cell, jitter {}, loss {}",
            study.episodes,
            study.jitter.label(),
            study.loss
        ),
        2,
        nc,
    )
    .size(560 * nc as u32 + 80, 900);
    let (x_edges, x_ticks) = index_axis(&delay_labels(study));
    let (y_edges, y_ticks) = index_axis(&rate_labels(study));
    let e_max = cells
        .iter()
        .map(|c| c.e_final_p50)
        .filter(|x| x.is_finite())
        .fold(study.converged_below, f64::max);
    for (col, &c) in study.controllers.iter().enumerate() {
        let grid = |pick: Metric| -> Vec<Vec<f64>> {
            (0..study.rates.len())
                .map(|r| {
                    (0..study.delays.len())
                        .map(|d| pick(&cell_of(study, cells, r, d, c)))
                        .collect()
                })
                .collect()
        };
        let rows = [
            (
                format!("{c}: success rate"),
                grid(|m| m.success_rate),
                1.0,
                2,
            ),
            (
                format!("{c}: p50 |e_R|(tf) (bright: large)"),
                grid(|m| m.e_final_p50),
                e_max,
                3,
            ),
        ];
        for (row, (title, values, hi, decimals)) in rows.into_iter().enumerate() {
            fig.panel_mut(row, col)
                .title(title)
                .x_label("command delay")
                .y_label("control rate [Hz]")
                .x_range(-0.5, study.delays.len() as f64 - 0.5)
                .y_range(-0.5, study.rates.len() as f64 - 0.5)
                .x_ticks(x_ticks.clone())
                .y_ticks(y_ticks.clone())
                .heatmap(Heatmap {
                    x_edges: x_edges.clone(),
                    y_edges: y_edges.clone(),
                    values,
                    lo: 0.0,
                    hi,
                    decimals,
                });
        }
    }
    fig
}

/// Success rate, p50 `|e_R|(tf)`, p50 peak `|e_R|` and p50 peak `|u|`
/// against delay: a colour per rate, solid RS, dashed classic.
pub fn curves(study: &Plan, cells: &[CellMetrics]) -> Figure {
    let mut fig = Figure::new(
        "Timing study: metrics against command delay (solid RS, dashed classic)",
        2,
        2,
    )
    .size(1400, 1000);
    let panels: [(&str, Metric); 4] = [
        ("success rate", |m| m.success_rate),
        ("p50 |e_R|(tf)", |m| m.e_final_p50),
        ("p50 peak |e_R| after the first impact", |m| m.peak_e_p50),
        ("p50 peak |u| after the first impact", |m| m.peak_u_p50),
    ];
    let ms: Vec<f64> = study.delays.iter().map(|d| d * 1e3).collect();
    for (i, (title, pick)) in panels.iter().enumerate() {
        let p = fig.panel_mut(i / 2, i % 2);
        p.title(*title).x_label("command delay [ms]");
        for (r, &rate_hz) in study.rates.iter().enumerate() {
            for &c in &study.controllers {
                let ys: Vec<f64> = (0..study.delays.len())
                    .map(|d| pick(&cell_of(study, cells, r, d, c)))
                    .collect();
                let color = palette(r);
                let style = match c {
                    ControllerKind::Rs => Style::solid(color),
                    ControllerKind::Classic => Style::dashed(color),
                }
                .marker(Marker::Circle);
                p.add(refspread::plot::Series::from_xy(
                    format!("{c} {rate_hz} Hz"),
                    &ms,
                    &ys,
                    style,
                ));
            }
        }
    }
    fig
}

/// report.md: what ran, the budget, the cells, the figures.
pub fn markdown(study: &Plan, found: &Findings) -> String {
    let mut s = String::from("# Timing study\n\n");
    s.push_str(&format!(
        "{} rates x {} delays x {} controllers, {} episodes per cell ({}), jitter `{}`, loss {}, \
saturation {}; converged: on the plank to tf with |e_R|(tf) <= {}.\n\n",
        study.rates.len(),
        study.delays.len(),
        study.controllers.len(),
        study.episodes,
        match study.start {
            Start::Seeded(seed) => format!("seeded perturbations, seed {seed}"),
            Start::Scenario => format!(
                "the scenario's perturbation, eps {}",
                study.perturbations[0].0
            ),
        },
        study.jitter.label(),
        study.loss,
        study
            .saturation
            .as_ref()
            .map_or("none".into(), |u| format!("{u:?}")),
        study.converged_below
    ));
    s.push_str("## Latency budget\n\nThe largest delay up to which every grid delay converges in at least 95 % of the episodes.\n\n");
    s.push_str("| rate [Hz] | controller | budget |\n|---:|---|---:|\n");
    for (rate, c, d) in budgets(study, &found.cells) {
        s.push_str(&format!(
            "| {rate} | {c} | {} |\n",
            d.map_or("none (fails at the smallest delay)".into(), duration)
        ));
    }
    s.push_str("\n## Cells\n\n");
    s.push_str(&markdown_table(&cell_rows(study, &found.cells)));
    s.push_str("\n![heatmaps](timing-heatmaps.png)\n\n![curves](timing-curves.png)\n");
    s.push_str(&format!("\nElapsed: {:.2} s.\n", found.elapsed_s));
    s
}

const CELL_HEADER: [&str; 10] = [
    "rate_hz",
    "delay",
    "controller",
    "success",
    "e_final_p50",
    "e_final_max",
    "peak_e_p50",
    "peak_u_p50",
    "min_force",
    "left",
];

fn cell_rows(study: &Plan, cells: &[CellMetrics]) -> Vec<Vec<String>> {
    study
        .cells
        .iter()
        .zip(cells)
        .map(|(c, m)| {
            vec![
                format!("{}", study.rates[c.rate]),
                duration(study.delays[c.delay]),
                c.controller.to_string(),
                format!("{:.2}", m.success_rate),
                g(m.e_final_p50),
                g(m.e_final_max),
                g(m.peak_e_p50),
                g(m.peak_u_p50),
                g(m.min_contact_force),
                m.left_domain.to_string(),
            ]
        })
        .collect()
}

fn markdown_table(rows: &[Vec<String>]) -> String {
    let mut s = format!("| {} |\n", CELL_HEADER.join(" | "));
    s.push_str(&format!("|{}\n", "---:|".repeat(CELL_HEADER.len())));
    for r in rows {
        s.push_str(&format!("| {} |\n", r.join(" | ")));
    }
    s
}

/// The terminal summary.
pub fn text(study: &Plan, found: &Findings, files: &Files) -> String {
    let mut s = table(&CELL_HEADER, &cell_rows(study, &found.cells));
    s.push_str("\nlatency budget (largest delay up to which every delay converges in >= 95 %):\n");
    for (rate, c, d) in budgets(study, &found.cells) {
        s.push_str(&format!(
            "  {rate:>8} Hz  {c:<8} {}\n",
            d.map_or("none".into(), duration)
        ));
    }
    s.push_str(&format!(
        "\n{} episodes in {:.2} s; wrote {}\n",
        found.cells.iter().map(|c| c.episodes).sum::<usize>(),
        found.elapsed_s,
        files
            .paths
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    ));
    s
}
