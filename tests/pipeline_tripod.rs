//! The tripod (TRIPOD.md) through the three processes: the shells choose the
//! system from the Bundle's header and exchange `StateSample<14, 6>` /
//! `Command<14, 6>` payloads; a lockstep run reproduces the in-process run
//! bit for bit, through the three-foot impact, and the tick loops of all
//! three processes allocate nothing.

use crate::pipeline_support::{
    Guard, assert_bit_identical, assert_latency_complete, assert_no_tick_allocations,
    assert_run_gone, plant_trace,
};
use crate::util::refspread;
use std::time::Duration;

/// The mode column (bitmask of closed feet) of every row of `plant-trace.csv`.
fn modes(out: &std::path::Path) -> Vec<u32> {
    let text = std::fs::read_to_string(out.join("plant-trace.csv")).expect("plant-trace.csv");
    text.lines()
        .skip(1)
        .map(|l| l.split(',').nth(4).expect("mode").parse().expect("mode"))
        .collect()
}

#[test]
fn a_lockstep_tripod_run_through_its_three_feet_is_bit_identical_to_the_in_process_run() {
    let mut g = Guard::new("tripod-ls");
    let id = g.run_id("tripod-ls");
    let out = g.dir.join("out");
    let out_s = out.to_string_lossy().into_owned();
    // tcase2: foot 3 first, feet 1 and 2 microseconds apart behind it.
    let args = [
        "run",
        "--scenario",
        "tripod",
        "--case",
        "tcase2",
        "--episodes",
        "2",
        "--run-id",
        &id,
        "--out",
        &out_s,
        "--json",
    ];
    let j = g
        .run("launcher", &args, Duration::from_secs(180))
        .ok()
        .json();
    assert_eq!(j["system"], "tripod", "{j}");
    assert_eq!(j["pacing"], "lockstep");
    assert_eq!(j["bit_identical_to_in_process"], true, "{j}");
    assert_eq!(j["ticks"], 2 * 3001, "{j}");
    assert_eq!(j["analyzer_samples"], 2 * 3001, "{j}");
    assert_eq!(j["late"], 0);
    assert_eq!(j["missed"], 0);
    assert_eq!(j["fallback"], 0);
    assert_eq!(j["lost"], 0);
    assert_eq!(j["sample_gaps"], 0);
    assert_eq!(j["command_gaps"], 0);
    assert_eq!(
        j["perturbation"]["direction"].as_array().map(Vec::len),
        Some(14)
    );
    assert_latency_complete(&j);
    assert_no_tick_allocations(&j);
    // Recomputed here, independently of the launcher's own comparison.
    assert_bit_identical(&out, 2);

    // The payload is the tripod's: 14 states and 6 inputs, named by its coordinates.
    let text = std::fs::read_to_string(out.join("plant-trace.csv")).expect("trace");
    let header: Vec<&str> = text.lines().next().expect("header").split(',').collect();
    let x = header.iter().position(|c| *c == "x_l").expect("x_l column");
    assert_eq!(
        &header[x..],
        [
            "x_l", "y_l", "z_l", "alpha", "beta", "gamma", "phi", "xdot_l", "ydot_l", "zdot_l",
            "alphadot", "betadot", "gammadot", "phidot", "u1", "u2", "u3", "u4", "u5", "u6"
        ]
    );
    let rows = plant_trace(&out);
    assert_eq!(rows.len(), 2 * 3001);
    // Every foot closed (mode 111), foot 3 (mode 100) before the others.
    let m = &modes(&out)[..3001];
    assert_eq!(m.first(), Some(&0));
    assert_eq!(m.last(), Some(&0b111), "all three feet closed at the end");
    let first_contact = m.iter().find(|&&m| m != 0).copied();
    assert_eq!(first_contact, Some(0b100), "foot 3 first under tcase2");
    assert_run_gone(&id);
}

#[test]
fn a_tripod_run_refuses_a_plank_block_case_in_one_line() {
    refspread(&["run", "--scenario", "tripod", "--case", "case1", "--json"])
        .refused(&["--case", "case1", "tcase1"]);
}
