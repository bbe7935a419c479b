//! Moreau-Jean time-stepping (F.2): `simulate --engine timestep` and
//! `compare-timestep` (the convergence study of (F.5)).

use crate::util::{nums, refspread};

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

#[test]
fn compare_timestep_reproduces_the_f5_convergence_numbers() {
    let v = refspread(&["compare-timestep", "--json"]).ok().json();
    let errs: Vec<f64> = v["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["max_position_error"].as_f64().unwrap())
        .collect();
    // shared/src/sim/tests.rs: 0.0994, 0.00908, 0.00564, 0.000609.
    for (got, want) in errs.iter().zip([0.0994, 0.00908, 0.00564, 0.000609]) {
        assert!((got - want).abs() < 0.02 * want, "{got} vs {want}");
    }
    // (F.5) says the right corner hits first; with (5.7) and theta_l = 0.4 it is the left one.
    assert_eq!(v["events"][0]["guard"].as_u64(), Some(1));
    assert_eq!(v["events"][0]["mode"].as_str(), Some("01"));
}
