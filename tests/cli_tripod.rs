//! The tripod (TRIPOD.md) through the generic in-process commands:
//! `simulate` (continuous and sampled control), `sweep`, and what the
//! remaining plank-block-only commands say.

use serde_json::Value;

use crate::util::{events, nums, refspread, scratch};

#[test]
fn tcase2_lands_foot_3_first_then_feet_1_and_2_at_the_times_the_cone_predicts() {
    let v = refspread(&[
        "simulate",
        "--scenario",
        "tripod",
        "--case",
        "tcase2",
        "--eps",
        "1e-3",
        "--json",
    ])
    .ok()
    .json();
    assert_eq!(v["system"], "tripod");
    let ev = events(&v);
    let order: Vec<(u64, &str)> = ev.iter().map(|e| (e.0, e.1.as_str())).collect();
    assert_eq!(order, [(3, "100"), (1, "101"), (2, "111")], "{ev:?}");
    // The homogenization's cone (computed from the jump gains, not by the
    // simulator) predicts the order and tau + eps Delta to O(eps^2).
    assert_eq!(v["cone"]["sequence"], "111<-101<-100<-000");
    let tau = 1.0;
    let first = v["cone"]["predicted_first_impact"].as_f64().unwrap();
    let last = v["cone"]["predicted_final_impact"].as_f64().unwrap();
    assert!(
        (ev[0].2 - first).abs() < 0.05 * (first - tau).abs(),
        "{ev:?} vs {first}"
    );
    assert!(
        (ev[2].2 - last).abs() < 0.05 * (last - tau).abs(),
        "{ev:?} vs {last}"
    );
    // Feet 1 and 2 close microseconds apart (the near tie of TRIPOD.md).
    assert!(ev[2].2 - ev[1].2 < 1e-5, "{ev:?}");
    // Samples: 14 states, 6 inputs, and e_R = eps z to first order.
    let samples = v["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 4);
    for s in samples {
        assert_eq!(nums(&s["x"]).len(), 14);
        assert_eq!(nums(&s["u"]).len(), 6);
        let (pred, ez) = (
            s["pred_err"].as_f64().unwrap(),
            s["eps_z_norm"].as_f64().unwrap(),
        );
        assert!(pred < 0.01 * ez, "t = {}: {pred} vs |eps z| {ez}", s["t"]);
    }
    assert_eq!(v["final"]["mode"], "111");
    assert_eq!(nums(&v["final"]["x"]).len(), 14);
    assert!(v["min_contact_force"]["111"].as_f64().unwrap() > 0.0);
}

#[test]
fn closed_loop_rs_control_reduces_the_contact_error_of_tcase1() {
    // Open loop the body drifts off the plank's left end (x = -0.007 m
    // at 2.31 s): the plank is treated as unbounded to see the drift.
    let run = |l: &str| {
        let extra: &[&str] = if l == "open" {
            &["--ignore-domain"]
        } else {
            &[]
        };
        simulate_tcase1(l, "1.2,3", extra)
    };
    let e_r = |v: &Value, i: usize| v["samples"][i]["e_R_norm"].as_f64().unwrap();
    let eps_z = |v: &Value, i: usize| {
        nums(&v["samples"][i]["eps_z"])
            .iter()
            .map(|z| z * z)
            .sum::<f64>()
            .sqrt()
    };
    let (open, closed) = (run("open"), run("closed"));
    // Closed loop the error decays after the impacts at the rate of the
    // closed-loop linearization along the reference in mode 111, which the
    // local model propagates (eps z, with the same contact gains): from 1.2 s
    // to 3 s |eps z| falls by 0.463 and the plant's |e_R| by 0.460 at eps = 0.1
    // (0.4627 at eps = 0.01: the gap is O(eps)). Not by exp(-1.8) = 0.165,
    // the decoupled PD picture (slow roots beyond -kp/kd = -1/s): the body's
    // x_l is coupled to the plank's phi (gravity along the tilted plank, the
    // body's weight about the hinge), and x_l's error grows from 7.4e-4 to
    // 1.8e-3 m while alpha's falls six-fold (docs/tripod.md).
    let (measured, predicted) = (
        e_r(&closed, 1) / e_r(&closed, 0),
        eps_z(&closed, 1) / eps_z(&closed, 0),
    );
    assert!(
        (measured - predicted).abs() <= 0.02 * predicted,
        "|e_R| fell by {measured}, the closed-loop local model predicts {predicted}"
    );
    assert!(
        e_r(&closed, 1) < e_r(&closed, 0),
        "closed: {} -> {}",
        e_r(&closed, 0),
        e_r(&closed, 1)
    );
    assert!(
        e_r(&closed, 1) < e_r(&open, 1),
        "closed {} vs open {} at 3 s",
        e_r(&closed, 1),
        e_r(&open, 1)
    );
    assert!(e_r(&open, 1) > e_r(&open, 0), "open loop drifts");
}

#[test]
fn a_plank_block_case_is_refused_for_the_tripod_and_a_tripod_case_for_the_plank_block() {
    refspread(&["simulate", "--scenario", "tripod", "--case", "case1"])
        .refused(&["--case case1", "tcase1"]);
    refspread(&["simulate", "--case", "tcase1"]).refused(&["--case tcase1", "case1"]);
}

#[test]
fn sweep_of_the_tripod_is_first_order_accurate_at_small_eps() {
    let dir = scratch("tripod-sweep");
    let d = dir.to_str().unwrap();
    let v = refspread(&[
        "sweep",
        "--scenario",
        "tripod",
        "--case",
        "tcase3",
        "--eps-range",
        "1e-4:1e-3:2",
        "--times",
        "1.2,1.8",
        "--json",
        "--out",
        d,
    ])
    .ok()
    .json();
    assert_eq!(v["system"], "tripod");
    assert_eq!(v["invalid_points"].as_u64(), Some(0));
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 4, "2 eps x 2 times");
    for r in &rows {
        assert_eq!(r[7], "111", "all three feet down after the impacts: {r:?}");
        let rel: f64 = r[6].parse().unwrap();
        let eps: f64 = r[0].parse().unwrap();
        // |e_R - eps z| = O(eps^2): the relative error is O(eps).
        assert!(rel < 20.0 * eps, "{r:?}");
    }
}

#[test]
fn reproduce_of_the_tripod_draws_the_impact_timeline_the_cone_predicts() {
    let dir = scratch("tripod-reproduce");
    let d = dir.to_str().unwrap();
    let v = refspread(&[
        "reproduce",
        "--scenario",
        "tripod",
        "--out",
        d,
        "--only",
        "tripod-timeline,tripod-z",
        "--json",
    ])
    .ok()
    .json();
    assert_eq!(v["system"], "tripod");
    for f in ["fig-tripod-timeline.png", "fig-tripod-z.png"] {
        let png = std::fs::read(dir.join(f)).unwrap();
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "{f}");
    }
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("## tripod-timeline") && report.contains("## tripod-z"));
    assert!(!report.contains("## tripod-gains"), "only what --only asks");
    // Per case: the first and last simulated impacts at eps = 0.01 agree
    // with the cone's tau + eps Delta to O(eps^2) (1e-6 s, against impact
    // shifts of 1e-4 s and more).
    let csv = std::fs::read_to_string(dir.join("fig-tripod-timeline.csv")).unwrap();
    for case in ["tcase1", "tcase2", "tcase3"] {
        let rows: Vec<Vec<&str>> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').collect())
            .filter(|r: &Vec<&str>| r[0] == case)
            .collect();
        let t = |kind: &str| -> Vec<f64> {
            rows.iter()
                .filter(|r| r[3] == kind)
                .map(|r| r[2].parse().unwrap())
                .collect()
        };
        let sim = t("simulated");
        assert_eq!(sim.len(), 3, "{case}: three feet, {rows:?}");
        let (first, last) = (t("predicted first")[0], t("predicted last")[0]);
        assert!((sim[0] - first).abs() < 1e-6, "{case}: {sim:?} vs {first}");
        assert!((sim[2] - last).abs() < 1e-6, "{case}: {sim:?} vs {last}");
    }
    // The wrong cone's z is the selected one's until tau and differs after.
    let z = std::fs::read_to_string(dir.join("fig-tripod-z.csv")).unwrap();
    for r in z
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<&str>>())
    {
        let (t, right, wrong): (f64, f64, f64) = (
            r[1].parse().unwrap(),
            r[2].parse().unwrap(),
            r[3].parse().unwrap(),
        );
        if t < 0.99 {
            assert_eq!(right, wrong, "{r:?}");
        } else if t > 1.01 {
            assert!((right - wrong).abs() > 1e-3 * right, "{r:?}");
        }
    }
}

/// `simulate --scenario tripod --case tcase1 --eps 0.1 --loop <l> --times
/// <times> --json`, with `extra`.
fn simulate_tcase1(l: &str, times: &str, extra: &[&str]) -> Value {
    let mut args = vec![
        "simulate",
        "--scenario",
        "tripod",
        "--case",
        "tcase1",
        "--eps",
        "0.1",
        "--loop",
        l,
        "--times",
        times,
        "--json",
    ];
    args.extend_from_slice(extra);
    refspread(&args).ok().json()
}

/// The closed-loop states of [`simulate_tcase1`] at `times`.
fn closed_loop_states(times: &str, extra: &[&str]) -> Vec<Vec<f64>> {
    simulate_tcase1("closed", times, extra)["samples"]
        .as_array()
        .expect("samples")
        .iter()
        .map(|s| nums(&s["x"]))
        .collect()
}

#[test]
fn sampled_rs_control_of_the_tripod_converges_to_continuous_control_at_first_order_in_the_period() {
    // The zero-order hold of the contact feedback errs by O(h) per tick (the
    // free-flight gains are zero, so before the impacts only the
    // feedforward acts and the sampled run differs by far less). The error
    // is the RMS over time of |x_s - x_c| on [1, 3] s, after the impacts,
    // where it is largest; the impacts fall at a different phase of the tick
    // at every rate, so one instant alone is noisy. The ladder starts at
    // 1 kHz: at 250 Hz the held contact feedback makes a closed foot pull
    // (the domain stop at t = 1.042 s), and the error is not small.
    let times: Vec<String> = (0..=40)
        .map(|k| format!("{:.2}", 1.0 + 0.05 * f64::from(k)))
        .collect();
    let times = times.join(",");
    let continuous = closed_loop_states(&times, &[]);
    let rates = [1000u32, 2000, 4000];
    let errors: Vec<f64> = rates
        .iter()
        .map(|r| {
            let r = r.to_string();
            let sampled = closed_loop_states(&times, &["--control", "sampled", "--rate", &r]);
            assert_eq!(sampled.len(), continuous.len());
            let sq: f64 = sampled
                .iter()
                .zip(&continuous)
                .map(|(s, c)| s.iter().zip(c).map(|(a, b)| (a - b).powi(2)).sum::<f64>())
                .sum();
            (sq / continuous.len() as f64).sqrt()
        })
        .collect();
    // Measured: 1.06e-5, 4.13e-6, 2.60e-6 (and 1.08e-6 at 8 kHz).
    assert!(
        errors.windows(2).all(|w| w[1] < w[0]),
        "the error must fall with h: {errors:?} at {rates:?} Hz"
    );
    let h: Vec<f64> = rates.iter().map(|r| 1.0 / f64::from(*r)).collect();
    let (lx, ly): (Vec<f64>, Vec<f64>) =
        h.iter().zip(&errors).map(|(h, e)| (h.ln(), e.ln())).unzip();
    let n = lx.len() as f64;
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    let order = lx
        .iter()
        .zip(&ly)
        .map(|(x, y)| (x - mx) * (y - my))
        .sum::<f64>()
        / lx.iter().map(|x| (x - mx).powi(2)).sum::<f64>();
    assert!(
        (0.8..=1.3).contains(&order),
        "order {order}, errors {errors:?} at {rates:?} Hz"
    );
}
