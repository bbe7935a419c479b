//! Sampled versus continuous control: case3, eps = 1, contact K = 40, the
//! pipeline's components at 250 Hz ... 16 kHz against the RS law in
//! continuous time.

use std::fmt::Write as _;

use rayon::prelude::*;
use refspread::control::RsLaw;
use refspread::plot::{Color, Figure, Scale, Series, Style, palette};
use refspread::scenario::Case;
use refspread::sim::EventSimulator;
use refspread::study::{Episode, run_episode};

use super::data::Config;
use super::plots::STATE_UNITS;
use super::{Ctx, KeyRow, Output, Section};
use crate::common::{SIMULTANEITY, sim_options};
use crate::error::CliError;
use crate::output::{f, g};
use crate::simulate::sampled;

/// The rates of the table [Hz].
pub const RATES: [f64; 4] = [250.0, 1000.0, 4000.0, 16000.0];

/// The comparison grid: every tick of the slowest rate [s].
const GRID: f64 = 1.0 / 250.0;

struct RateRow {
    rate: f64,
    run: sampled::SampledEpisode<8, 3>,
}

/// The sampled-vs-continuous table and figure.
pub fn sampled(ctx: &Ctx<'_>) -> Result<Output, CliError> {
    let cfg = Config::contact(Case::Case3, 40.0);
    let setup = cfg.setup(ctx.base)?;
    let r = &setup.reference;
    let x0 = setup.initial_state(1.0, &setup.scenario.perturbation.direction);
    let n = ((r.tf - r.t0) / GRID).round() as usize;
    let grid: Vec<f64> = (0..=n).map(|k| r.t0 + k as f64 * GRID).collect();
    let continuous: Episode<8, 3> = {
        let mut sim = EventSimulator::new(setup.model.clone(), sim_options(true, SIMULTANEITY));
        let mut law = RsLaw::new(r, &setup.gains, setup.scenario.control.unspecified);
        run_episode(&mut sim, r, &mut law, &x0, &grid)
    };
    let rows: Vec<RateRow> = RATES
        .par_iter()
        .map(|&rate| {
            let mut sc = cfg.scenario(ctx.base);
            sc.control.rate_hz = rate;
            let s = refspread::study::PlankBlockSetup::new(&sc)?;
            let bundle = sampled::bundle_of(&s)?;
            let run = sampled::run(&s, &bundle, sim_options(true, SIMULTANEITY), &x0);
            Ok(RateRow { rate, run })
        })
        .collect::<Result<_, CliError>>()?;

    let cont_at = |t: f64| {
        continuous
            .samples
            .iter()
            .find(|s| (s.t - t).abs() < 1e-9)
            .map(|s| s.e_r.norm())
    };
    // Per rate: the state difference to the continuous run on the 4 ms grid.
    let diffs: Vec<Vec<(f64, f64)>> = rows
        .iter()
        .map(|row| {
            continuous
                .samples
                .iter()
                .filter_map(|c| {
                    let k = row.run.nearest(c.t)?;
                    let s = &row.run.episode.samples[k];
                    ((s.t - c.t).abs() < 1e-9).then(|| (c.t, (s.x - c.x).norm()))
                })
                .collect()
        })
        .collect();

    let mut fig = Figure::new(
        "Sampled (zero-order-hold feedback) vs continuous RS control: case3, ε = 1, free gain 0, contact K_p = K_d = 40 (not a thesis figure)",
        1,
        2,
    )
    .size(1400, 620);
    {
        let p = fig.panel_mut(0, 0);
        p.title("(a) |x - ᾱ| (not defined in the unspecified mode 01)")
            .x_label("t [s]")
            .y_label(format!("|x - ᾱ| {STATE_UNITS}"));
        let gap = |s: &refspread::study::Sample<8, 3>| {
            (
                s.t,
                if s.unspecified {
                    f64::NAN
                } else {
                    s.e_r.norm()
                },
            )
        };
        p.add(Series::new(
            "continuous",
            continuous.samples.iter().map(gap),
            Style::solid(Color::BLACK).width(3),
        ));
        for (i, row) in rows.iter().enumerate() {
            p.add(Series::new(
                format!("{} Hz", row.rate),
                row.run.episode.samples.iter().map(gap).collect::<Vec<_>>(),
                Style::dashed(palette(i)).width(2),
            ));
        }
    }
    {
        let p = fig.panel_mut(0, 1);
        p.title("(b) |x_sampled - x_continuous| on a 4 ms grid")
            .x_label("t [s]")
            .y_label(format!("state difference {STATE_UNITS}"))
            .y_scale(Scale::Log10);
        let (lo, hi) = diffs
            .iter()
            .flatten()
            .map(|p| p.1)
            .filter(|y| y.is_finite() && *y > 0.0)
            .fold((f64::INFINITY, 0.0_f64), |(a, b), y| (a.min(y), b.max(y)));
        if hi > 0.0 {
            p.y_range(lo * 0.5, hi * 1e4);
        }
        for (i, (row, d)) in rows.iter().zip(&diffs).enumerate() {
            p.add(Series::new(
                format!("{} Hz", row.rate),
                d.clone(),
                Style::solid(palette(i)).width(2),
            ));
        }
    }
    let mut files = vec![ctx.png(&fig, "sampled-vs-continuous")?];
    let mut csv = Vec::new();
    for (row, d) in rows.iter().zip(&diffs) {
        for &(t, dx) in d {
            let k = row.run.nearest(t).unwrap_or(0);
            let s = &row.run.episode.samples[k];
            csv.push(vec![
                f(row.rate),
                f(t),
                f(s.e_r.norm()),
                f(cont_at(t).unwrap_or(f64::NAN)),
                f(dx),
            ]);
        }
    }
    files.push(ctx.csv(
        "sampled-vs-continuous",
        &[
            "rate_hz",
            "t",
            "abs_e_R_sampled",
            "abs_e_R_continuous",
            "abs_x_sampled_minus_continuous",
        ],
        csv,
    )?);

    let mut body = String::new();
    let _ = writeln!(
        body,
        "`refspread simulate --case case3 --eps 1 --loop closed --control sampled --rate R` for \
each rate, against `--control continuous` (the default). The controller's feedback is held over \
each tick; the plant's drive applies the extended feedforward continuously and switches it at \
the plant's own events (README, design). Regenerate with `refspread reproduce --out DIR --only \
sampled`.\n"
    );
    let _ = writeln!(
        body,
        "| control | \\|e_R\\| at 1.2 s | at 1.8 s | at 3 s | max \\|x - x_continuous\\| (4 ms grid) | \\|e_R - eps z\\| at 3 s (tick-by-tick local model) | impacts [s] |\n|---|---|---|---|---|---|---|"
    );
    let ev_text = |e: &[refspread::sim::Event<8>]| {
        e.iter()
            .map(|e| format!("{:.4}", e.t))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let c = |t| cont_at(t).map_or("-".into(), g);
    let traj = super::data::local(&setup, &setup.jump_gains, true)?;
    let pred_cont = continuous
        .samples
        .last()
        .filter(|s| (s.t - r.tf).abs() < 1e-9)
        .map_or("-".into(), |s| {
            g((s.e_r - crate::common::eps_z(&traj, s.key, s.t, 1.0)).norm())
        });
    let _ = writeln!(
        body,
        "| continuous | {} | {} | {} | 0 | {pred_cont} (continuous local model) | {} |",
        c(1.2),
        c(1.8),
        c(3.0),
        ev_text(&continuous.events)
    );
    for (row, d) in rows.iter().zip(&diffs) {
        let at = |t: f64| {
            row.run
                .nearest(t)
                .map_or("-".to_owned(), |k| g(row.run.episode.samples[k].e_r.norm()))
        };
        let pe = row
            .run
            .nearest(3.0)
            .and_then(|k| row.run.prediction_error.get(k))
            .map_or("-".into(), |&v| g(v));
        let max = d.iter().map(|p| p.1).fold(0.0, f64::max);
        let _ = writeln!(
            body,
            "| sampled {} Hz | {} | {} | {} | {} | {pe} | {} |",
            row.rate,
            at(1.2),
            at(1.8),
            at(3.0),
            g(max),
            ev_text(&row.run.episode.events)
        );
    }
    let completion = continuous.events.last().map_or(f64::NAN, |e| e.t);
    let delays: Vec<String> = rows
        .iter()
        .map(|row| {
            let h = 1.0 / row.rate;
            let next = ((completion - r.t0) / h).floor() * h + h + r.t0;
            format!("{} at {} Hz", fmt_time(next - completion), row.rate)
        })
        .collect();
    let at3: Vec<String> = diffs
        .iter()
        .map(|d| d.last().map_or("-".into(), |p| g(p.1)))
        .collect();
    let _ = writeln!(
        body,
        "\nThe sampled result converges to the continuous one as the rate grows (largest state \
difference and |e_R| in the table). The impacts are the same to the microsecond because the \
free-motion gain is zero: before the completing impact only the feedforward acts, and the \
plant's drive evaluates it continuously. The difference is born at the completing impact, \
where the contact feedback starts at the next tick (a delay between 0 and one period that \
depends on where the impact falls in the tick: {}), and grows in the zero-order hold of the \
stiff contact-phase feedback. Both effects are first order in the period, but the first is not \
monotonic in the rate, so the difference at a given time shrinks on average, not at every \
step (at 3 s: {} for {} Hz).",
        delays.join(", "),
        at3.join(", "),
        RATES.map(|r| r.to_string()).join(", ")
    );
    let k1 = rows.iter().find(|r| r.rate == 1000.0);
    let e1 = k1
        .and_then(|r| {
            r.run
                .nearest(3.0)
                .map(|k| r.run.episode.samples[k].e_r.norm())
        })
        .unwrap_or(f64::NAN);
    let ec = cont_at(3.0).unwrap_or(f64::NAN);
    Ok(Output {
        sections: vec![Section {
            id: "sampled",
            heading: "the pipeline's sampled control against the thesis's continuous control"
                .into(),
            files,
            body,
        }],
        keys: vec![KeyRow::new(
            "sampled",
            0,
            "case3 eps = 1, K = 40: |e_R(3)| sampled at 1 kHz vs continuous",
            format!("{} vs {} ({:+.1} %)", g(e1), g(ec), 100.0 * (e1 - ec) / ec),
            "continuous control only",
        )],
    })
}

/// A short duration in ms or us.
fn fmt_time(dt: f64) -> String {
    if dt >= 1e-4 {
        format!("{:.2} ms", dt * 1e3)
    } else {
        format!("{:.1} us", dt * 1e6)
    }
}
