//! Moreau-Jean time-stepping (F.2): `simulate --engine timestep` and
//! `compare-timestep` (the convergence study of (F.5)).

use crate::util::{nums, refspread};
use serde_json::Value;

#[test]
fn timestep_engine_sees_the_same_impact_order_as_the_event_based_one() {
    let ts = refspread(&[
        "simulate", "--case", "case1", "--eps", "0.01", "--engine", "timestep", "--dt", "1e-4",
        "--json",
    ])
    .ok()
    .json();
    let ev = refspread(&["simulate", "--case", "case1", "--eps", "0.01", "--json"])
        .ok()
        .json();
    assert_eq!(ts["engine"].as_str(), Some("timestep"));
    let a = ts["events"].as_array().unwrap();
    let b = ev["events"].as_array().unwrap();
    assert_eq!(a.len(), 2);
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x["guard"], y["guard"]);
        assert_eq!(x["mode"], y["mode"]);
        // The impacts are 0.4 ms apart: a step of 1e-4 s resolves them.
        assert!((x["t"].as_f64().unwrap() - y["t"].as_f64().unwrap()).abs() < 2e-4);
    }
    // Before the impacts both integrate the same free flight.
    let (xa, xb) = (nums(&ts["samples"][0]["x"]), nums(&ev["samples"][0]["x"]));
    assert!((xa[1] - xb[1]).abs() < 1e-3, "{xa:?} vs {xb:?}");
    assert_eq!(ts["final"]["mode"].as_str(), Some("11"));
}

#[test]
fn timestep_engine_is_open_loop_only() {
    refspread(&["simulate", "--engine", "timestep", "--loop", "closed"])
        .refused(&["open loop only"]);
    refspread(&["simulate", "--engine", "timestep", "--dt", "0"]).refused(&["--dt"]);
}

/// Least-squares slope of log(y) over log(x).
fn loglog_slope(x: &[f64], y: &[f64]) -> f64 {
    let (lx, ly): (Vec<f64>, Vec<f64>) = x.iter().zip(y).map(|(a, b)| (a.ln(), b.ln())).unzip();
    let n = lx.len() as f64;
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    lx.iter()
        .zip(&ly)
        .map(|(a, b)| (a - mx) * (b - my))
        .sum::<f64>()
        / lx.iter().map(|a| (a - mx).powi(2)).sum::<f64>()
}

#[test]
fn compare_timestep_converges_to_the_event_based_drop_at_first_order() {
    // The reference is the independent event-based solution of the same
    // drop (F.5) at tolerance 1e-12, with complementary contacts so that
    // both engines release C_L before C_R lands.
    let hs = [1e-3, 5e-4, 2.5e-4, 1.25e-4];
    let v = refspread(&[
        "compare-timestep",
        "--json",
        "--contacts",
        "complementary",
        "--dt",
        "1e-3,5e-4,2.5e-4,1.25e-4",
    ])
    .ok()
    .json();
    let errs: Vec<f64> = v["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["max_position_error"].as_f64().unwrap())
        .collect();
    let slope = loglog_slope(&hs, &errs);
    assert!(
        slope > 0.8,
        "first order: slope {slope:.2}, errors {errs:?}"
    );
    // The events of both engines: C_L lands, C_L releases, C_R lands, C_L
    // lands again; Moreau-Jean's within two steps of the event-based ones.
    let key = |e: &Value| {
        (
            e["guard"].as_u64().unwrap(),
            e["kind"].as_str().unwrap().to_owned(),
        )
    };
    let ev = v["event_based"]["events"].as_array().unwrap();
    let kinds: Vec<_> = ev.iter().map(key).collect();
    let want: Vec<(u64, String)> = [(1, "impact"), (1, "release"), (2, "impact"), (1, "impact")]
        .iter()
        .map(|&(g, k)| (g, k.to_owned()))
        .collect();
    assert_eq!(kinds, want);
    let mut end_errs = vec![];
    for (run, h) in v["moreau_jean"].as_array().unwrap().iter().zip(hs) {
        assert_eq!(run["h"].as_f64(), Some(h));
        let mj = run["events"].as_array().unwrap();
        // In order; at large h C_R and C_L's second landing share a step.
        let mut from = 0;
        for b in ev.iter().take(3) {
            let Some(j) = (from..mj.len()).find(|&j| key(&mj[j]) == key(b)) else {
                panic!("h = {h}: no {:?} in {mj:?}", key(b));
            };
            let dt = (mj[j]["t"].as_f64().unwrap() - b["t"].as_f64().unwrap()).abs();
            assert!(dt <= 2.0 * h, "h = {h}: {} vs {b}", mj[j]);
            from = j + 1;
        }
        assert_eq!(run["end"]["t"].as_f64(), Some(1.5));
        let (xa, xb) = (nums(&run["end"]["x"]), nums(&v["event_based"]["end"]["x"]));
        end_errs.push((0..4).map(|i| (xa[i] - xb[i]).abs()).fold(0.0, f64::max));
    }
    assert!(
        end_errs[3] < end_errs[0] / 3.0,
        "the end states converge: {end_errs:?}"
    );
    // (F.5) says the right corner hits first; with (5.7) and theta_l = 0.4 it is the left one.
    assert_eq!(v["events"][0]["guard"].as_u64(), Some(1));
    assert_eq!(v["events"][0]["mode"].as_str(), Some("01"));
}

#[test]
fn compare_timestep_refuses_the_tripod_naming_why_and_its_suggestion_runs_moreau_jean_for_it() {
    // (F.5) is a plank-block state: the comparison has no tripod analogue.
    refspread(&["compare-timestep", "--scenario", "tripod"]).refused(&[
        "key system:",
        "(F.5)",
        "plank-block state",
        "--engine timestep",
    ]);
    // The scheme is generic: for tcase2 at eps 0.1 Moreau-Jean sees the
    // event-based impact sequence, foot 3 then feet 1 and 2 (0.4 ms apart,
    // resolved by a 0.1 ms step). Open loop the body slides off the plank's
    // end at 2.35 s: the plank is treated as unbounded.
    let run = |engine: &[&str]| {
        let mut args = vec![
            "simulate",
            "--scenario",
            "tripod",
            "--case",
            "tcase2",
            "--eps",
            "0.1",
            "--ignore-domain",
            "--json",
        ];
        args.extend_from_slice(engine);
        refspread(&args).ok().json()
    };
    let (ts, ev) = (run(&["--engine", "timestep", "--dt", "1e-4"]), run(&[]));
    assert_eq!(ts["engine"].as_str(), Some("timestep"));
    let (a, b) = (
        ts["events"].as_array().unwrap(),
        ev["events"].as_array().unwrap(),
    );
    assert_eq!(a.len(), 3, "{a:?}");
    assert_eq!(b.len(), 3, "{b:?}");
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x["guard"], y["guard"], "{a:?} vs {b:?}");
        assert_eq!(x["mode"], y["mode"], "{a:?} vs {b:?}");
        assert!(
            (x["t"].as_f64().unwrap() - y["t"].as_f64().unwrap()).abs() < 2e-4,
            "{a:?} vs {b:?}"
        );
    }
}
