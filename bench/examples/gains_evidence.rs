//! The evidence table and figure of docs/gains.md: |e_R|(1.8 s), |e_R|(3 s)
//! and the peak |u| of the thesis's K = 40, K = 400 and the designed LQR
//! gains, at eps = 1 for case1-3, with continuous control and sampled at
//! 1 kHz (the pipeline's components in process).
//!
//! `cargo run --release -p refspread-bench --example gains_evidence -- docs/figures`
//! prints the markdown table of docs/gains.md and writes
//! `docs/figures/gains-evidence.png` (solid: continuous, dashed: sampled).
//!
//! The hand gains are K_p = K_d = 40 in free motion (the setting of Figure
//! 5.26) and K in contact; the design starts from K = 40 (whose nonzero
//! rows choose the inputs each mode's feedback uses). The designed gains are
//! designed for the control they run at: the continuous design (Riccati
//! differential equation) for continuous control, the 1 kHz design
//! (discrete Riccati recursion on the zero-order hold) sampled at 1 kHz; the
//! continuous design sampled at 1 kHz is shown too (it leaves the plank).

use nalgebra::SVector;
use refspread::design::{Weights, design_table};
use refspread::plot::{Figure, Scale, Series, Style, palette};
use refspread::scenario::{Case, Scenario};
use refspread::sim::EventSimulator;
use refspread::study::{Episode, PlankBlockSetup, run_episode};
use refspread_bench::common::{SIMULTANEITY, sim_options};
use refspread_bench::simulate::sampled;

fn setup(k: f64) -> PlankBlockSetup {
    let mut sc = Scenario::builtin("thesis").unwrap();
    sc.control.free.kp = 40.0;
    sc.control.free.kd = 40.0;
    sc.control.contact.kp = k;
    sc.control.contact.kd = k;
    PlankBlockSetup::new(&sc).unwrap()
}

fn continuous(s: &PlankBlockSetup, case: Case, times: &[f64]) -> Episode<8, 3> {
    let mut sim = EventSimulator::new(s.model.clone(), sim_options(true, SIMULTANEITY));
    let mut law = s.law(true);
    run_episode(
        &mut sim,
        &s.reference,
        &mut law,
        &s.initial_state(1.0, &case.direction()),
        times,
    )
}

fn sampled_1khz(s: &PlankBlockSetup, case: Case) -> Episode<8, 3> {
    let bundle = sampled::bundle_of(s).unwrap();
    let x0: SVector<f64, 8> = s.initial_state(1.0, &case.direction());
    sampled::run_with(
        s,
        &bundle,
        sim_options(true, SIMULTANEITY),
        &x0,
        Default::default(),
    )
    .episode
}

fn at(ep: &Episode<8, 3>, t: f64) -> String {
    ep.samples
        .iter()
        .find(|x| (x.t - t).abs() < 5e-4)
        .map_or_else(
            || {
                let end = ep.samples.last().map_or(f64::NAN, |x| x.t);
                format!("left the plank (last sample {end:.3} s)")
            },
            |x| format!("{:.2e}", x.e_r.norm()),
        )
}

fn main() {
    let out = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or("out/gains".into()));
    std::fs::create_dir_all(&out).unwrap();
    let times: Vec<f64> = (1..=3000).map(|k| k as f64 * 1e-3).collect();
    let designed = |rate: Option<f64>| {
        let mut s = setup(40.0);
        let w = Weights::defaults(&s.reference);
        s.designed = Some(design_table(&s, "thesis", &w, rate).unwrap());
        s
    };
    // (name, setup of the continuous rows, setup of the sampled rows)
    let runs = [
        ("K = 40 (thesis)", setup(40.0), setup(40.0)),
        ("K = 400", setup(400.0), setup(400.0)),
        ("designed LQR", designed(None), designed(Some(1000.0))),
    ];
    let stiff = designed(None);
    println!("| case | gains | control | \\|e_R\\|(1.8 s) | \\|e_R\\|(3 s) | peak \\|u\\| [N] |");
    println!("|---|---|---|---:|---:|---:|");
    let mut fig = Figure::new(
        "|e_R|(t) at eps = 1: K = 40, K = 400, designed LQR (solid continuous, dashed sampled 1 kHz)",
        1,
        3,
    )
    .size(1500, 450);
    for (col, case) in [Case::Case1, Case::Case2, Case::Case3]
        .into_iter()
        .enumerate()
    {
        let panel = fig.panel_mut(0, col);
        panel
            .title(case.as_str())
            .x_label("t [s]")
            .y_label("|e_R|")
            .y_scale(Scale::Log10);
        for (i, (name, s, s_1khz)) in runs.iter().enumerate() {
            let c = continuous(s, case, &times);
            let d = sampled_1khz(s_1khz, case);
            let mut rows = vec![(*name, "continuous", &c), (*name, "sampled 1 kHz", &d)];
            let misused;
            if s.designed.is_some() {
                misused = sampled_1khz(&stiff, case);
                rows.push(("continuous design", "sampled 1 kHz", &misused));
            }
            for (name, label, ep) in rows {
                let peak = ep.samples.iter().map(|x| x.u.norm()).fold(0.0, f64::max);
                println!(
                    "| {} | {name} | {label} | {} | {} | {peak:.1} |",
                    case.as_str(),
                    at(ep, 1.8),
                    at(ep, 3.0)
                );
            }
            panel.add(Series::new(
                *name,
                c.samples.iter().map(|x| (x.t, x.e_r.norm())),
                Style::solid(palette(i)),
            ));
            panel.add(Series::new(
                format!("{name}, sampled"),
                d.samples.iter().map(|x| (x.t, x.e_r.norm())),
                Style::dashed(palette(i)),
            ));
        }
    }
    let png = out.join("gains-evidence.png");
    fig.save_png(&png).unwrap();
    println!("\nwrote {}", png.display());
}
