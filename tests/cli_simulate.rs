//! `refspread simulate`: impact order and times, sample keys, domain
//! violations reported with the data computed so far, CSV traces.

use serde_json::Value;

use crate::util::{events, nums, refspread, scratch};

#[test]
fn case3_at_eps_1_hits_the_left_corner_first_then_both_near_the_thesis_times() {
    // Open loop the block slides off the plank after both impacts: exit 2,
    // but the JSON still carries the events and an `error` key.
    let r = refspread(&["simulate", "--case", "case3", "--eps", "1", "--json"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert_eq!(r.stderr.lines().count(), 1, "{}", r.stderr);
    assert!(r.stderr.contains("not on the plank"), "{}", r.stderr);
    let v = r.json();
    assert!(v["error"].as_str().unwrap().contains("not on the plank"));
    let ev = events(&v);
    assert_eq!(ev.len(), 2, "{ev:?}");
    assert_eq!(
        (ev[0].0, ev[0].1.as_str()),
        (1, "01"),
        "left corner C_L first"
    );
    assert_eq!((ev[1].0, ev[1].1.as_str()), (2, "11"));
    // Thesis (ode45 at 1e-3): 1.0515 s and 1.1253 s.
    assert!((ev[0].2 - 1.0515).abs() < 0.01, "{}", ev[0].2);
    assert!((ev[1].2 - 1.1253).abs() < 0.01, "{}", ev[1].2);
    assert!(
        v["pulled"].as_bool().unwrap(),
        "the held left corner pulls (ERRATA)"
    );
    assert!(v["min_contact_force"]["01"].as_f64().unwrap() < 0.0);
}

#[test]
fn case2_at_eps_1_hits_the_right_corner_first_near_the_thesis_times() {
    let v = refspread(&[
        "simulate",
        "--case",
        "case2",
        "--eps",
        "1",
        "--ignore-domain",
        "--json",
    ])
    .ok()
    .json();
    let ev = events(&v);
    assert_eq!(ev.len(), 2, "{ev:?}");
    assert_eq!(
        (ev[0].0, ev[0].1.as_str()),
        (2, "10"),
        "right corner C_R first"
    );
    assert_eq!((ev[1].0, ev[1].1.as_str()), (1, "11"));
    assert!((ev[0].2 - 0.8439).abs() < 0.01, "{}", ev[0].2);
    assert!((ev[1].2 - 0.8981).abs() < 0.01, "{}", ev[1].2);
    assert!(v.get("error").is_none());
    assert_eq!(v["final"]["t"].as_f64(), Some(3.0));
}

#[test]
fn closed_loop_case3_tracks_and_samples_carry_every_key() {
    let v = refspread(&[
        "simulate", "--case", "case3", "--eps", "1", "--loop", "closed", "--json",
    ])
    .ok()
    .json();
    let samples = v["samples"].as_array().unwrap();
    let times: Vec<f64> = samples.iter().map(|s| s["t"].as_f64().unwrap()).collect();
    assert_eq!(times, vec![0.8, 1.2, 1.8, 3.0]);
    for s in samples {
        assert_eq!(nums(&s["x"]).len(), 8);
        assert_eq!(nums(&s["e_R"]).len(), 8);
        assert_eq!(nums(&s["eps_z"]).len(), 8);
        assert_eq!(nums(&s["u"]).len(), 3);
    }
    // The local model is the first-order term of the perturbed motion
    // (Section 4.2): halving eps halves e_R before the impacts and quarters
    // the prediction error |e_R - eps z| after them. Independent of how the
    // JSON derives pred_err from e_R and eps_z.
    let half = refspread(&[
        "simulate", "--case", "case3", "--eps", "0.5", "--loop", "closed", "--json",
    ])
    .ok()
    .json();
    let norm = |s: &Value| nums(&s["e_R"]).iter().map(|x| x * x).sum::<f64>().sqrt();
    let ratio = norm(&samples[0]) / norm(&half["samples"][0]);
    assert!((ratio - 2.0).abs() < 0.02, "e_R at 0.8 s: ratio {ratio}");
    for k in 1..4 {
        let pe = |v: &Value| v["pred_err"].as_f64().unwrap();
        let ratio = pe(&samples[k]) / pe(&half["samples"][k]);
        assert!(
            (3.0..6.0).contains(&ratio),
            "prediction error at {} s must be O(eps^2): ratio {ratio}",
            times[k]
        );
    }
    // |x - alpha| (3.2) from the nominal reference equals |e_R| where the
    // plant is in the nominal mode (0.8 s: before the impacts).
    let e_euclid = samples[0]["e_euclid"].as_f64().unwrap();
    assert!((e_euclid - norm(&samples[0])).abs() < 1e-12, "{e_euclid}");
    // Before any impact the local model is exact to integration accuracy.
    assert!(samples[0]["pred_err"].as_f64().unwrap() < 1e-6);
    // Closed loop the error at tf is smaller than just after the impacts.
    assert!(norm(&samples[3]) < norm(&samples[1]));
    assert_eq!(nums(&v["final"]["x"]).len(), 8);
    assert_eq!(v["final"]["mode"].as_str(), Some("11"));
}

#[test]
fn the_nominal_run_closes_both_corners_in_one_simultaneous_jump() {
    let v = refspread(&["simulate", "--eps", "0", "--json"]).ok().json();
    let ev = events(&v);
    assert_eq!(ev.len(), 2, "{ev:?}");
    assert_eq!(ev[0].2, ev[1].2, "one entry per guard, same t");
    assert_eq!((ev[0].1.as_str(), ev[1].1.as_str()), ("11", "11"));
    assert!((ev[0].2 - 1.0).abs() < 1e-9);
}

#[test]
fn out_writes_a_1ms_trace_and_the_events() {
    let dir = scratch("simulate-out");
    let d = dir.to_str().unwrap();
    let r = refspread(&["simulate", "--case", "case1", "--eps", "0.01", "--out", d]).ok();
    assert!(r.stdout.contains("trace.csv"));
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let mut lines = trace.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..3], &["t", "mode", "x_l"]);
    for col in ["e_R_x_l", "abs_e_R", "abs_e_C", "F_1", "F_2", "tau_rot"] {
        assert!(header.contains(&col), "{col} missing");
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 3001, "0 to 3 s every 1 ms");
    assert!(rows.iter().all(|r| r.len() == header.len()));
    assert_eq!(rows[1000][0], "1");
    assert_eq!(rows.last().unwrap()[1], "11");
    let events = std::fs::read_to_string(dir.join("events.csv")).unwrap();
    let ev: Vec<&str> = events.lines().collect();
    assert_eq!(ev[0], "t,guard,contact,mode");
    assert_eq!(ev.len(), 3);
    assert!(ev[1].contains(",1,left corner C_L,01"), "{}", ev[1]);
}

#[test]
fn human_output_names_the_corners_and_the_thesis_times() {
    let r = refspread(&[
        "simulate", "--case", "case3", "--eps", "1", "--loop", "closed",
    ])
    .ok();
    assert!(r.stdout.contains("left corner C_L"));
    assert!(r.stdout.contains("1.0515"), "{}", r.stdout);
    assert!(r.stdout.contains("pulled"));
}

#[test]
fn the_local_models_cone_predicts_the_impact_sequence_and_times_to_first_order() {
    // (4.36)-(4.41): for small eps the impacts happen at tau + eps Delta of the selected cone.
    for (case, sequence) in [("case2", "11<-10<-00"), ("case3", "11<-01<-00")] {
        let r = refspread(&[
            "simulate", "--case", case, "--eps", "1e-4", "--tol", "1e-12", "--json",
        ]);
        let v = r.json();
        assert_eq!(v["cone"]["sequence"], sequence, "{case}");
        assert_eq!(v["cone"]["tie"], false);
        let ev = events(&v);
        let first = v["cone"]["predicted_first_impact"].as_f64().unwrap();
        let last = v["cone"]["predicted_final_impact"].as_f64().unwrap();
        // O(eps^2) = 1e-8 s agreement.
        assert!((ev[0].2 - first).abs() < 1e-7, "{case}: {ev:?} vs {first}");
        assert!((ev[1].2 - last).abs() < 1e-7, "{case}: {ev:?} vs {last}");
    }
}
