//! Lockstep three-process runs reproduce the in-process runner bit for bit.

use crate::pipeline_support::{
    Guard, assert_bit_identical, assert_latency_complete, assert_run_gone,
    scenario_with_contact_gains,
};
use std::path::PathBuf;
use std::time::Duration;

/// `refspread run --json` with `extra` under a guard: the run id, the output
/// directory and the JSON.
fn run_json(g: &mut Guard, tag: &str, extra: &[&str]) -> (String, PathBuf, serde_json::Value) {
    let id = g.run_id(tag);
    let out = g.dir.join("out");
    let out_s = out.to_string_lossy().into_owned();
    let mut args = vec!["run", "--run-id", &id, "--out", &out_s, "--json"];
    args.extend_from_slice(extra);
    let j = g
        .run("launcher", &args, Duration::from_secs(120))
        .ok()
        .json();
    (id, out, j)
}

fn lockstep_run(tag: &str, extra: &[&str]) {
    let mut g = Guard::new(tag);
    let (id, out, j) = run_json(&mut g, tag, extra);
    assert_eq!(j["pacing"], "lockstep");
    assert_eq!(j["bit_identical_to_in_process"], true, "{j}");
    assert_eq!(j["ticks"], 3001, "{j}");
    assert_eq!(j["late"], 0);
    assert_eq!(j["missed"], 0);
    assert_eq!(j["sample_gaps"], 0);
    assert_eq!(j["command_gaps"], 0);
    assert_latency_complete(&j);
    for key in [
        "e_R_final",
        "pred_err_max_after_impact",
        "peak_ratio_euclid_over_rs",
    ] {
        assert!(j[key].as_f64().is_some_and(f64::is_finite), "{key}: {j}");
    }
    // Checked here too, independently of the launcher's own comparison.
    assert_bit_identical(&out, 1);
    assert_run_gone(&id);
}

#[test]
fn lockstep_case3_with_default_gains_is_bit_identical_to_the_in_process_runner() {
    lockstep_run("ls3", &["--case", "case3", "--eps", "1"]);
}

#[test]
fn lockstep_case2_with_contact_gains_400_from_a_scenario_file_is_bit_identical() {
    let g = Guard::new("ls2-file");
    let file = scenario_with_contact_gains(&g.dir, 400.0);
    let file = file.to_string_lossy().into_owned();
    lockstep_run(
        "ls2",
        &["--scenario", &file, "--case", "case2", "--eps", "1"],
    );
}

#[test]
fn the_tick_loops_of_all_three_processes_allocate_nothing() {
    // Counted by the binaries' counting allocator from episode 2 on (episode 1
    // grows the buffers), iceoryx2's loans and sends included: a single
    // allocation in 6000 ticks fails here.
    let mut g = Guard::new("allocs");
    let (id, _, j) = run_json(&mut g, "allocs", &["--episodes", "3"]);
    for role in ["plant", "controller", "analyzer"] {
        let per_tick = j["allocations_per_tick"][role].as_f64();
        assert_eq!(per_tick, Some(0.0), "{role}: allocations per tick ({j})");
    }
    assert_run_gone(&id);
}
