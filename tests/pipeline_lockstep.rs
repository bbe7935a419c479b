//! Lockstep three-process runs reproduce the in-process runner bit for bit.

use crate::pipeline_support::{
    Guard, assert_bit_identical, assert_latency_complete, assert_no_tick_allocations,
    assert_run_gone, plant_trace, scenario_with_contact_gains,
};
use crate::util::{nums, refspread};
use serde_json::Value;
use std::path::{Path, PathBuf};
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
    // Checked here too, independently of the launcher's own comparison.
    assert_bit_identical(&out, 1);
    assert_science_is_the_in_process_one(&j, extra, &g.dir);
    assert_run_gone(&id);
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * b.abs().max(1e-300)
}

/// The run's science keys equal what `refspread simulate --control sampled
/// --loop closed` computes in process for the same scenario and case: `e_R`
/// and `|e_R - eps z|` at 1.2, 1.8, 3.0 s and at the last tick, the largest
/// `|e_R - eps z|` over every tick after the last nominal event completed,
/// the final impact's time, and `max |e_C| / max |e_R|` recomputed from the
/// in-process 1 ms trace (the ticks at 1 kHz).
fn assert_science_is_the_in_process_one(j: &Value, extra: &[&str], dir: &Path) {
    let done = nums(&j["final_impact_times"])
        .into_iter()
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(done.is_finite(), "the nominal event completed: {j}");
    let first_tick = (done * 1e3).floor() as u32 + 1;
    let mut times = vec!["1.2".to_owned(), "1.8".to_owned()];
    times.extend((first_tick..=3000).map(|k| format!("{:.3}", f64::from(k) * 1e-3)));
    let times = times.join(",");
    let trace = dir.join("in-process");
    let trace_s = trace.to_string_lossy().into_owned();
    let mut args = vec![
        "simulate",
        "--control",
        "sampled",
        "--loop",
        "closed",
        "--times",
        &times,
        "--out",
        &trace_s,
        "--json",
    ];
    args.extend_from_slice(extra);
    let sim = refspread(&args).ok().json();
    let samples = sim["samples"].as_array().expect("samples");
    let at = |t: f64, key: &str| -> f64 {
        let s = samples
            .iter()
            .find(|s| (s["t"].as_f64().unwrap() - t).abs() < 1e-9)
            .unwrap_or_else(|| panic!("no in-process sample at {t}"));
        s[key].as_f64().unwrap()
    };
    for t in ["1.2", "1.8", "3.0"] {
        let tt: f64 = t.parse().unwrap();
        let (run_e, sim_e) = (j["e_R_at"][t].as_f64().unwrap(), at(tt, "e_R_norm"));
        assert!(
            close(run_e, sim_e),
            "|e_R|({t}): run {run_e}, in process {sim_e}"
        );
        let (run_p, sim_p) = (j["pred_err_at"][t].as_f64().unwrap(), at(tt, "pred_err"));
        assert!(
            close(run_p, sim_p),
            "|e_R - eps z|({t}): run {run_p}, in process {sim_p}"
        );
    }
    let e_final = j["e_R_final"].as_f64().unwrap();
    assert!(close(e_final, at(3.0, "e_R_norm")), "e_R_final {e_final}");
    let after: Vec<f64> = samples
        .iter()
        .filter(|s| s["t"].as_f64().unwrap() > done)
        .map(|s| s["pred_err"].as_f64().unwrap())
        .collect();
    assert_eq!(
        after.len(),
        (3001 - first_tick) as usize,
        "every tick after {done}"
    );
    let max_after = after.into_iter().fold(f64::NAN, f64::max);
    let run_max = j["pred_err_max_after_impact"].as_f64().unwrap();
    assert!(
        close(run_max, max_after),
        "max after impact: run {run_max}, in process {max_after}"
    );
    let last_impact = sim["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["t"].as_f64().unwrap())
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        (last_impact - done).abs() < 1e-9,
        "final impact {done} vs {last_impact}"
    );
    let ratio = peak_ratio_from_trace(&trace.join("trace.csv"));
    let run_ratio = j["peak_ratio_euclid_over_rs"].as_f64().unwrap();
    assert!(
        close(run_ratio, ratio),
        "peak ratio: run {run_ratio}, in process {ratio}"
    );
}

/// `max |e_C| / max |e_R|` over a `simulate --out` trace, `e_R` over the
/// rows in a specified mode only (the analyzer's definition, (3.2), (3.16)).
fn peak_ratio_from_trace(path: &Path) -> f64 {
    let text = std::fs::read_to_string(path).expect("trace.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (er, ec, un) = (col("abs_e_R"), col("abs_e_C"), col("unspecified"));
    let (mut max_rs, mut max_c) = (0.0f64, 0.0f64);
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        max_c = max_c.max(f[ec].parse().unwrap());
        if f[un] == "0" {
            max_rs = max_rs.max(f[er].parse().unwrap());
        }
    }
    max_c / max_rs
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
    let (id, out, j) = run_json(&mut g, "allocs", &["--episodes", "3"]);
    assert_no_tick_allocations(&j);
    assert_run_digest_folds_every_traced_sample(&out);
    assert_run_gone(&id);
}

/// `plant.json`'s `digest` is FNV-1a over the science digest of every sample
/// of every episode, in order: recomputed here from `plant-trace.csv` (the
/// plant folds it when it writes each episode's rows, not in its tick loop).
fn assert_run_digest_folds_every_traced_sample(out: &Path) {
    let rows = plant_trace(out);
    assert_eq!(
        rows.len(),
        3 * 3001,
        "every sample of the 3 episodes is traced"
    );
    let fold = rows.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, r| {
        r.digest.to_le_bytes().iter().fold(h, |h, &b| {
            (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
        })
    });
    let plant: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plant.json")).expect("plant.json"))
            .expect("plant.json is JSON");
    assert_eq!(plant["digest"], format!("{fold:016x}"), "{}", out.display());
}
