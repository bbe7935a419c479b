//! `design-gains`, `certify` and `--gains FILE`: the design writes a table
//! that `certify` certifies and `simulate` uses; bad input is refused in one
//! line with exit 2.

use crate::util::{refspread, scenario_file, scratch};

#[test]
fn design_certify_and_simulate_with_the_designed_gains() {
    let dir = scratch("gains-flow");
    let file = dir.join("gains.toml");
    let f = file.to_string_lossy().into_owned();
    let d = refspread(&["design-gains", "--out", &f, "--json"])
        .ok()
        .json();
    assert_eq!(d["out"].as_str(), Some(f.as_str()));
    assert_eq!(d["certified"].as_bool(), Some(true), "{d}");
    assert!(
        d["jump_bound"]
            .as_str()
            .unwrap()
            .starts_with("sum over sequences")
    );
    assert_eq!(d["q"].as_array().unwrap().len(), 8);
    assert_eq!(d["r"].as_array().unwrap().len(), 3);
    let c = refspread(&["certify", "--gains", &f, "--json"]).ok().json();
    assert_eq!(c["certified"].as_bool(), Some(true), "{c}");
    assert_eq!(c["flow"].as_array().unwrap().len(), 2);
    assert_eq!(c["jump"].as_array().unwrap().len(), 2);
    for j in c["jump"].as_array().unwrap() {
        assert!(j["margin"].as_f64().unwrap() <= 1e-9, "{j}");
    }
    // case2 at eps = 1: K = 40 slides off the plank (exit 2); the designed gains track.
    refspread(&[
        "simulate", "--case", "case2", "--eps", "1", "--loop", "closed",
    ])
    .refused(&["not on the plank"]);
    let s = refspread(&[
        "simulate", "--case", "case2", "--eps", "1", "--loop", "closed", "--gains", &f, "--json",
    ])
    .ok()
    .json();
    assert!(s.get("error").is_none(), "{s}");
    // The scenario key does the same as the flag (relative to the scenario's directory).
    let sc = scenario_file(
        &dir,
        "keyed",
        &[("[control]", "[control]\ngains = \"gains.toml\"")],
    );
    let k = refspread(&[
        "simulate",
        "--scenario",
        &sc,
        "--case",
        "case2",
        "--eps",
        "1",
        "--loop",
        "closed",
        "--json",
    ])
    .ok()
    .json();
    assert_eq!(k["samples"], s["samples"]);
}

#[test]
fn bad_weights_and_foreign_or_short_tables_are_refused_in_one_line() {
    let dir = scratch("gains-bad");
    let out = dir.join("g.toml").to_string_lossy().into_owned();
    refspread(&["design-gains", "--r", "1,0,1", "--out", &out])
        .refused(&["--r", "positive definite"]);
    refspread(&["design-gains", "--q", "1,1,-1,1,1,1,1,1", "--out", &out])
        .refused(&["--q", "entry 2"]);
    refspread(&["design-gains", "--q", "1,1", "--out", &out]).refused(&["--q", "8"]);
    refspread(&["design-gains", "--out", &out]).ok();
    let stiff = scenario_file(&dir, "stiff", &[("stiffness", "stiffness = 600.0")]);
    refspread(&["certify", "--scenario", &stiff, "--gains", &out])
        .refused(&["--gains", "designed for scenario `thesis`"]);
    // A table cut short of tf: drop the last knot of the contact segment.
    let text = std::fs::read_to_string(&out).unwrap();
    let mut t: toml::Table = text.parse().unwrap();
    let seg = t["segment"].as_array_mut().unwrap()[1]
        .as_table_mut()
        .unwrap();
    for key in ["t", "k", "p"] {
        seg[key].as_array_mut().unwrap().pop();
    }
    let short = dir.join("short.toml");
    std::fs::write(&short, toml::to_string(&t).unwrap()).unwrap();
    refspread(&[
        "simulate",
        "--loop",
        "closed",
        "--gains",
        short.to_str().unwrap(),
    ])
    .refused(&["--gains", "segment 11", "needs ["]);
    refspread(&["certify", "--gains", "no/such/gains.toml"]).refused(&["--gains", "cannot read"]);
    refspread(&["design-gains", "--scenario", "tripod", "--out", &out])
        .refused(&["--scenario tripod", "plank-block only"]);
    refspread(&["certify", "--scenario", "tripod"])
        .refused(&["--scenario tripod", "plank-block only"]);
}

#[test]
fn prepare_and_run_carry_the_designed_gains_in_the_bundle() {
    let dir = scratch("gains-bundle");
    let gains = dir.join("gains.toml").to_string_lossy().into_owned();
    refspread(&["design-gains", "--out", &gains]).ok();
    let out = |name: &str| dir.join(name).to_string_lossy().into_owned();
    let (hand_dir, designed_dir) = (out("hand"), out("designed"));
    let hand = refspread(&["prepare", "--out", &hand_dir, "--json"])
        .ok()
        .json();
    let designed = refspread(&[
        "prepare",
        "--gains",
        &gains,
        "--out",
        &designed_dir,
        "--json",
    ])
    .ok()
    .json();
    // The same scenario (hash), other per-tick gains (content).
    assert_eq!(hand["scenario_hash"], designed["scenario_hash"]);
    assert_ne!(hand["content_hash"], designed["content_hash"], "{designed}");
    // A given Bundle already carries its gains.
    refspread(&[
        "run",
        "--bundle",
        designed["path"].as_str().unwrap(),
        "--gains",
        &gains,
    ])
    .refused(&["--gains", "already carries its gains"]);
}
