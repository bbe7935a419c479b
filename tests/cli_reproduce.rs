//! `refspread reproduce` on two figures, and `simulate --control sampled`
//! against continuous control.

use serde_json::Value;

use crate::util::{refspread, scratch};

#[test]
fn reproduce_only_two_figures_writes_png_csv_and_a_report_with_their_sections() {
    let dir = scratch("reproduce");
    let d = dir.to_str().unwrap();
    let r = refspread(&["reproduce", "--only", "5.10,5.26", "--out", d]).ok();
    assert!(r.stdout.contains("wall time"), "{}", r.stdout);
    for f in ["fig-5.10", "fig-5.26"] {
        let png = std::fs::read(dir.join(format!("{f}.png"))).unwrap();
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "{f}.png");
        let csv = std::fs::read_to_string(dir.join(format!("{f}.csv"))).unwrap();
        assert!(csv.lines().count() > 1000, "{f}.csv has the 1 ms series");
    }
    let csv = std::fs::read_to_string(dir.join("fig-5.10.csv")).unwrap();
    assert!(csv.starts_with("t,post_jump,abs_z_correct,abs_z_incorrect,"));
    let csv = std::fs::read_to_string(dir.join("fig-5.26.csv")).unwrap();
    assert!(csv.starts_with("panel,t,post_event,mode,unspecified,abs_x,abs_alpha_plus_eps_z,"));
    // Nothing else was drawn.
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(
        files,
        [
            "fig-5.10.csv",
            "fig-5.10.png",
            "fig-5.26.csv",
            "fig-5.26.png",
            "report.md"
        ]
    );
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for needle in [
        "# Chapter 5 reproduced",
        "wall time on 2 threads",
        "Breakdown criterion.",
        "## Key numbers",
        "| figure | quantity | refspread | thesis |",
        "## Figure 5.10: ",
        "![Figure 5.10](fig-5.10.png)",
        "## Figure 5.26: ",
        "11<-01<-00",
        "(-0.1276, -0.1383, -0.0065)",
        "## Why results differ from the thesis",
        "ode45",
        "(F.22)",
        "slides off",
    ] {
        assert!(report.contains(needle), "report.md lacks `{needle}`");
    }
    assert!(
        !report.contains("## Figure 5.17"),
        "only the selected figures"
    );
    // The frozen feedback of (3.19) next to the thesis's: the same magnitudes.
    let line = report
        .lines()
        .find(|l| l.contains("frozen feedback (3.19)"))
        .expect("key row of Figure 5.26");
    assert!(line.contains("(0.1276, 0.1383, "), "{line}");
}

#[test]
fn reproduce_refuses_an_unknown_figure() {
    let dir = scratch("reproduce-bad");
    refspread(&[
        "reproduce",
        "--only",
        "5.99",
        "--out",
        dir.to_str().unwrap(),
    ])
    .refused(&["--only", "5.99", "5.10", "F.10"]);
}

#[test]
fn reproduce_help_names_the_figures_and_shows_an_example() {
    let r = refspread(&["reproduce", "--help"]).ok();
    for n in [
        "5.10",
        "5.26",
        "F.10",
        "--only",
        "--out",
        "report.md",
        "Examples:",
    ] {
        assert!(r.stdout.contains(n), "reproduce --help lacks {n}");
    }
    let top = refspread(&["--help"]).ok();
    assert!(top.stdout.contains("reproduce"));
}

fn e_r_at(v: &Value, t: f64) -> f64 {
    v["samples"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| (s["t"].as_f64().unwrap() - t).abs() < 1e-9)
        .unwrap_or_else(|| panic!("no sample at {t}: {v}"))["e_R_norm"]
        .as_f64()
        .unwrap()
}

#[test]
fn sampled_control_reports_the_continuous_keys_and_stays_near_it_at_1_khz() {
    let args = [
        "simulate", "--loop", "closed", "--case", "case3", "--eps", "1", "--json",
    ];
    let cont = refspread(&args).ok().json();
    let mut sampled_args = args.to_vec();
    sampled_args.extend(["--control", "sampled"]);
    let samp = refspread(&sampled_args).ok().json();
    assert_eq!(samp["control"], "sampled");
    assert_eq!(cont["control"], "continuous");
    assert_eq!(
        samp["rate_hz"].as_f64(),
        Some(1000.0),
        "the scenario's rate"
    );
    let keys = |v: &Value| -> Vec<String> {
        let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        k.retain(|k| k != "rate_hz");
        k.sort();
        k
    };
    assert_eq!(keys(&samp), keys(&cont));
    let sample_keys = |v: &Value| -> Vec<String> {
        let mut k: Vec<String> = v["samples"][0]
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        k.sort();
        k
    };
    assert_eq!(sample_keys(&samp), sample_keys(&cont));
    let times: Vec<f64> = samp["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["t"].as_f64().unwrap())
        .collect();
    assert_eq!(
        times,
        [0.8, 1.2, 1.8, 3.0],
        "ticks nearest the sample times"
    );
    // The same impacts (the free-motion gain is zero: only the feedforward acts before them).
    let ev = |v: &Value| -> Vec<f64> {
        v["events"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["t"].as_f64().unwrap())
            .collect()
    };
    for (a, b) in ev(&samp).iter().zip(ev(&cont)) {
        assert!((a - b).abs() < 1e-6, "{a} vs {b}");
    }
    let (s3, c3) = (e_r_at(&samp, 3.0), e_r_at(&cont, 3.0));
    assert!(
        (s3 - c3).abs() < 0.03 * c3,
        "|e_R(3)|: sampled {s3} vs continuous {c3}"
    );
    assert!(c3 < 0.2, "case3 with K = 40 tracks: {c3}");
    assert!(samp["final"]["x"].is_array());
    assert!(samp["samples"][3]["u"].as_array().unwrap().len() == 3);
    assert!(
        samp["min_contact_force"]["01"].as_f64().unwrap() < 0.0,
        "the held corner pulls"
    );
}

/// The state at tf of `simulate --loop closed --case case3 --eps 1`, with `extra`.
fn final_state(extra: &[&str]) -> Vec<f64> {
    let mut args = vec![
        "simulate", "--loop", "closed", "--case", "case3", "--eps", "1", "--json",
    ];
    args.extend_from_slice(extra);
    crate::util::nums(&refspread(&args).ok().json()["final"]["x"])
}

#[test]
fn sampled_control_converges_to_continuous_control_at_first_order_in_the_period() {
    // The zero-order hold of the feedback errs by O(h) per tick; the impact
    // falls at a different phase of the tick at every rate, so the constant
    // varies from rate to rate, but the error must shrink with h over a
    // factor of 64 and stay within twice what first order predicts from the
    // coarsest rate.
    let continuous = final_state(&[]);
    let rates = [250u32, 500, 1000, 2000, 4000, 8000, 16000];
    let errors: Vec<f64> = rates
        .iter()
        .map(|r| {
            let r = r.to_string();
            let x = final_state(&["--control", "sampled", "--rate", &r]);
            x.iter()
                .zip(&continuous)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .collect();
    let h: Vec<f64> = rates.iter().map(|r| 1.0 / f64::from(*r)).collect();
    let c = errors[0] / h[0];
    for (e, h) in errors.iter().zip(&h) {
        assert!(
            *e <= 2.0 * c * h,
            "|x_s - x_c|(tf) = {e} at h = {h}: above 2 C h, C = {c}"
        );
    }
    assert!(
        errors[rates.len() - 1] < errors[0] / 20.0,
        "from 250 Hz to 16 kHz the error fell only from {} to {}",
        errors[0],
        errors[rates.len() - 1]
    );
    // The least-squares order of log |x_s - x_c| against log h.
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
        "order {order}, errors {errors:?}"
    );
}

#[test]
fn rate_needs_sampled_control_and_a_whole_number_of_ticks() {
    refspread(&["simulate", "--rate", "2000"]).refused(&["--rate", "--control sampled"]);
    refspread(&["simulate", "--control", "sampled", "--rate", "0"]).refused(&["--rate"]);
    refspread(&["simulate", "--control", "sampled", "--rate", "333.3"])
        .refused(&["--rate 333.3", "whole number"]);
    refspread(&["simulate", "--control", "sampled", "--engine", "timestep"])
        .refused(&["--engine timestep"]);
}
