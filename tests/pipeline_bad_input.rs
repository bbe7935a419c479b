//! Bad input on the wire and on disk (issue 7, part 2): malformed, duplicate
//! and out-of-order messages are refused and counted and never reach the
//! actuator command u; a binary of another version is refused naming both
//! versions; a truncated, corrupted or foreign Bundle, and a perturbation
//! outside the validity domain, give one line and exit code 2.
//!
//! The wire faults are injected by the test-only hooks
//! `REFSPREAD_TEST_INJECT_SAMPLES` / `REFSPREAD_TEST_INJECT_COMMANDS`
//! (`refspread::wire::inject`) and `REFSPREAD_TEST_VERSION`
//! (`refspread::wire::Hello::version_field`).

use crate::pipeline_support::{Guard, assert_bit_identical, assert_run_gone, bundle_in};
use crate::util::refspread;
use std::time::Duration;

const PLAN: &str = "nan@100,dup@200,ooo@300,schema@400";

#[test]
fn injected_non_finite_duplicate_out_of_order_and_foreign_schema_messages_are_refused_counted_and_never_reach_u()
 {
    let mut g = Guard::new("bad-wire");
    let id = g.run_id("badwire");
    let out = g.dir.join("out");
    let out_s = out.to_string_lossy().into_owned();
    let i = g.start_env(
        "launcher",
        &["run", "--run-id", &id, "--out", &out_s, "--json"],
        &[
            ("REFSPREAD_TEST_INJECT_SAMPLES", PLAN),
            ("REFSPREAD_TEST_INJECT_COMMANDS", PLAN),
        ],
    );
    let j = g.wait(i, Duration::from_secs(120)).ok().json();
    // Nothing of the bad messages reached the plant's state: the trace is the
    // in-process run's, bit for bit.
    assert_eq!(j["bit_identical_to_in_process"], true, "{j}");
    assert_bit_identical(&out, 1);
    assert_eq!(j["lost"], 0);
    assert_eq!(j["fallback"], 0, "{j}");
    // Each receiver refused and counted each bad message, by reason.
    assert_eq!(j["rejected"]["plant"], 4, "{j}");
    assert_eq!(j["rejected"]["controller"], 4, "{j}");
    assert_eq!(j["rejected"]["analyzer"], 8, "{j}");
    let plant: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plant.json")).unwrap()).unwrap();
    let ctl: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("controller.json")).unwrap())
            .unwrap();
    for v in [&plant, &ctl] {
        let r = &v["rejected_by_reason"];
        for reason in ["schema", "non_finite", "duplicate", "out_of_order"] {
            assert_eq!(r[reason], 1, "{reason}: {r}");
        }
    }
    // Every applied input is finite.
    let trace = std::fs::read_to_string(out.join("plant-trace.csv")).unwrap();
    for line in trace.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        for u in &f[f.len() - 3..] {
            assert!(u.parse::<f64>().unwrap().is_finite(), "{line}");
        }
    }
    assert_run_gone(&id);
}

#[test]
fn a_binary_of_another_version_is_refused_naming_both_versions() {
    let mut g = Guard::new("bad-version");
    let run = g.prepare("badver", &[]);
    let common = ["--out", run.out_s.as_str(), "--connect-timeout", "20"];
    g.start("plant", &run.args("plant", &common));
    let i = g.start_env(
        "controller",
        &run.args("controller", &common),
        &[("REFSPREAD_TEST_VERSION", "9.9.9")],
    );
    let f = g.wait(i, Duration::from_secs(30));
    assert_eq!(f.code, 2, "{}", f.stderr);
    let own = env!("CARGO_PKG_VERSION");
    let line = f
        .stderr
        .lines()
        .find(|l| l.contains("refuses"))
        .unwrap_or("");
    assert!(
        line.contains(&format!(
            "refspread version differs: plant {own}, controller 9.9.9"
        )),
        "{}",
        f.stderr
    );
}

#[test]
fn truncated_corrupted_and_foreign_bundles_are_refused_in_one_line() {
    let g = Guard::new("bad-bundle");
    let out = g.dir.join("out");
    let out_s = out.to_string_lossy().into_owned();
    refspread(&["prepare", "--out", &out_s]).ok();
    let good = bundle_in(&out);
    let bytes = std::fs::read(&good).unwrap();
    let truncated = g.dir.join("truncated.rkyv");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let flipped = g.dir.join("flipped.rkyv");
    let mut one = bytes.clone();
    let n = one.len();
    one[n / 3] ^= 0x04;
    std::fs::write(&flipped, &one).unwrap();
    let run_out = g.dir.join("run").to_string_lossy().into_owned();
    for (file, why) in [(&truncated, "truncated"), (&flipped, "checksum mismatch")] {
        let f = file.to_string_lossy().into_owned();
        refspread(&["run", "--bundle", &f, "--out", &run_out]).refused(&[
            &f,
            why,
            "refspread prepare",
        ]);
        refspread(&["plant", "--run-id", "badb", "--bundle", &f]).refused(&[why]);
    }
    // A directory where the Bundle file should be.
    refspread(&["analyzer", "--run-id", "badb", "--bundle", &out_s])
        .refused(&["not a regular file", "refspread prepare"]);
    // A Bundle of another scenario than the options ask for.
    let g_s = good.to_string_lossy().into_owned();
    refspread(&[
        "run", "--bundle", &g_s, "--case", "case2", "--out", &run_out,
    ])
    .refused(&["scenario hash", "refspread prepare"]);
}

#[test]
fn a_bad_scenario_or_a_perturbation_outside_the_validity_domain_is_refused_before_any_process_starts()
 {
    let dir = crate::util::scratch("bad-run-scenario");
    let typo = crate::util::scenario_file(&dir, "typo", &[("mass = 2.0", "mas = 2.0")]);
    let out = dir.join("out").to_string_lossy().into_owned();
    refspread(&["run", "--scenario", &typo, "--out", &out]).refused(&["block.mas", "unknown key"]);
    refspread(&["run", "--case", "case1", "--eps", "10", "--out", &out]).refused(&[
        "initial state",
        "validity domain",
        "turned over",
    ]);
}
