//! `design-gains`, `certify` and `--gains FILE`: the design writes a table
//! that `certify` certifies and `simulate` uses; bad input is refused in one
//! line with exit 2.

use crate::util::{refspread, scenario_file, scratch};

/// `|e_R|` at 1.8 s and 3 s of `simulate --case CASE --eps 1 --loop closed`
/// with `extra` flags, `None` when it leaves the plank (refused, exit 2).
fn e_r(case: &str, extra: &[&str]) -> Option<[f64; 2]> {
    let mut args = vec![
        "simulate", "--case", case, "--eps", "1", "--loop", "closed", "--times", "1.8,3.0",
    ];
    args.extend_from_slice(extra);
    args.push("--json");
    let out = refspread(&args);
    if out.code == 2 {
        out.refused(&["not on the plank"]);
        return None;
    }
    let j = out.ok().json();
    assert!(j.get("error").is_none(), "{j}");
    let s = j["samples"].as_array().unwrap();
    assert_eq!(s.len(), 2, "{j}");
    Some([0, 1].map(|i| s[i]["e_R_norm"].as_f64().unwrap()))
}

/// `simulate --loop closed` with `extra` flags.
fn closed_loop(extra: &[&str]) -> crate::util::Run {
    let mut args = vec!["simulate", "--loop", "closed"];
    args.extend_from_slice(extra);
    refspread(&args)
}

#[test]
fn designed_gains_at_1khz_track_case2_and_case3_sampled_better_than_k40() {
    let dir = scratch("gains-flow");
    let file = dir.join("gains.toml");
    let f = file.to_string_lossy().into_owned();
    // The default design is for the scenario's control rate (1 kHz).
    let d = refspread(&["design-gains", "--out", &f, "--json"])
        .ok()
        .json();
    assert_eq!(d["out"].as_str(), Some(f.as_str()));
    assert_eq!(d["rate_hz"].as_f64(), Some(1000.0), "{d}");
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
    assert_eq!(c["rate_hz"].as_f64(), Some(1000.0), "{c}");
    assert_eq!(c["flow"].as_array().unwrap().len(), 2);
    assert_eq!(c["jump"].as_array().unwrap().len(), 2);
    for j in c["jump"].as_array().unwrap() {
        assert!(j["margin"].as_f64().unwrap() <= 1e-9, "{j}");
    }
    let sampled = ["--control", "sampled", "--gains", &f];
    // case2 at eps = 1, sampled at 1 kHz: K = 40 slides off the plank; the
    // designed gains track to the end.
    assert_eq!(e_r("case2", &["--control", "sampled"]), None);
    let case2 = e_r("case2", &sampled).expect("the designed gains stay on the plank");
    assert!(case2[1] < case2[0], "{case2:?}");
    // case3: closer than K = 40 at 3 s.
    let hand = e_r("case3", &["--control", "sampled"]).unwrap();
    let designed = e_r("case3", &sampled).unwrap();
    assert!(
        designed[1] < hand[1],
        "designed {designed:?}, K = 40 {hand:?}"
    );
    // A table is used at the rate it was designed for only.
    refspread(&[
        "simulate", "--case", "case2", "--loop", "closed", "--gains", &f,
    ])
    .refused(&[
        "--gains",
        "designed for sampled 1000 Hz control",
        "--continuous",
    ]);
    closed_loop(&["--control", "sampled", "--rate", "250", "--gains", &f]).refused(&[
        "--gains",
        "used with sampled 250 Hz",
        "--rate 250",
    ]);
}

#[test]
fn a_continuous_design_runs_continuous_control_by_flag_and_by_scenario_key() {
    let dir = scratch("gains-continuous");
    let file = dir.join("gains.toml");
    let f = file.to_string_lossy().into_owned();
    let d = refspread(&["design-gains", "--continuous", "--out", &f, "--json"])
        .ok()
        .json();
    assert!(d["rate_hz"].is_null(), "{d}");
    assert_eq!(d["certified"].as_bool(), Some(true), "{d}");
    // case2 at eps = 1: K = 40 slides off the plank (exit 2); the designed gains track.
    assert_eq!(e_r("case2", &[]), None);
    let s = e_r("case2", &["--gains", &f]).expect("the designed gains stay on the plank");
    // The scenario key does the same as the flag (relative to the scenario's directory).
    let sc = scenario_file(
        &dir,
        "keyed",
        &[("[control]", "[control]\ngains = \"gains.toml\"")],
    );
    assert_eq!(e_r("case2", &["--scenario", &sc]), Some(s));
    // Continuous gains are too stiff for a 1 kHz hold: refused there.
    closed_loop(&["--control", "sampled", "--gains", &f]).refused(&[
        "--gains",
        "designed for continuous control",
        "--rate 1000",
    ]);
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
    refspread(&["design-gains", "--rate", "0.5", "--out", &out]).refused(&["--rate", "[1,"]);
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

#[test]
fn the_tripod_designed_at_1khz_tracks_tcase1_to_3_sampled() {
    let dir = scratch("gains-tripod");
    let f = dir.join("tripod.toml").to_string_lossy().into_owned();
    let d = refspread(&[
        "design-gains",
        "--scenario",
        "tripod",
        "--out",
        &f,
        "--json",
    ])
    .ok()
    .json();
    assert_eq!(d["certified"].as_bool(), Some(true), "{d}");
    let e_r = |case: &str, gains: &[&str]| {
        let mut args = vec![
            "simulate",
            "--scenario",
            "tripod",
            "--case",
            case,
            "--loop",
            "closed",
            "--control",
            "sampled",
            "--times",
            "0.1,3.0",
            "--json",
        ];
        args.extend_from_slice(gains);
        let j = refspread(&args).ok().json();
        let s = j["samples"].as_array().unwrap();
        assert_eq!(s.len(), 2, "{case}: {j}");
        [0, 1].map(|i| s[i]["e_R_norm"].as_f64().unwrap())
    };
    // The hand gains once (tcase2): each tripod run costs seconds.
    let hand = e_r("tcase2", &[]);
    for case in ["tcase1", "tcase2", "tcase3"] {
        let designed = e_r(case, &["--gains", &f]);
        assert!(
            designed[1] < 0.1 * designed[0] && designed[1] < hand[1],
            "{case}: |e_R|(0.1 s, 3 s) designed {designed:?}, hand gains (tcase2) {hand:?}"
        );
    }
}
