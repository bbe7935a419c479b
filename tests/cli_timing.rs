//! `refspread timing`: a small study end to end (keys, one CSV row per
//! episode, figures) whose cells the three real processes reproduce bit for
//! bit (`--validate-pipeline`), its zero-delay cell equal to today's sampled
//! run, and bad input refused in one line naming the flag.

use crate::pipeline_support::Guard;
use crate::util::refspread;
use serde_json::Value;
use std::time::Duration;

/// 2 rates x 2 delays x 2 controllers x 2 episodes, jittered and lossy,
/// validated through the pipeline.
#[test]
fn a_small_study_writes_its_files_and_the_pipeline_reproduces_its_cells() {
    let mut g = Guard::new("timing");
    let id = g.run_id("tmv");
    let out = g.dir.join("out");
    let out_s = out.to_string_lossy().into_owned();
    let j = g
        .run(
            "timing",
            &[
                "timing",
                "--rates",
                "500,1000",
                "--delays",
                "0,1.5ms",
                "--jitter",
                "uniform:500us",
                "--loss",
                "0.05",
                "--episodes",
                "2",
                "--validate-pipeline",
                "--run-id",
                &id,
                "--out",
                &out_s,
                "--json",
            ],
            Duration::from_secs(300),
        )
        .ok()
        .json();
    let grid = j["grid"].as_array().expect("grid");
    assert_eq!(grid.len(), 8, "{j}");
    for key in [
        "rate_hz",
        "delay_us",
        "jitter",
        "loss",
        "controller",
        "episodes",
        "success_rate",
        "e_final_p50",
        "e_final_max",
        "peak_e_p50",
        "peak_u_p50",
        "min_contact_force",
        "left_domain",
    ] {
        assert!(grid.iter().all(|c| c.get(key).is_some()), "{key}: {j}");
    }
    assert_eq!(grid[0]["jitter"], "uniform:500us");
    assert_eq!(grid[3]["delay_us"], 1500.0);
    let budget = j["budget"].as_array().expect("budget");
    assert_eq!(budget.len(), 4);
    assert!(budget.iter().all(|b| b.get("max_delay_us").is_some()));
    assert!(j["elapsed_s"].as_f64().unwrap() > 0.0);

    // The pipeline's trajectories are the study's.
    let v = &j["validate_pipeline"];
    assert_eq!(v["bit_identical"], true, "{v}");
    assert!(v["cells"].as_array().unwrap().len() >= 2, "{v}");

    // One CSV row per episode, and the cells are their summaries.
    let csv = std::fs::read_to_string(out.join("timing.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 16);
    let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    for cell in grid {
        let mine: Vec<&Vec<&str>> = rows
            .iter()
            .filter(|r| {
                r[col("rate_hz")].parse::<f64>().unwrap() == cell["rate_hz"].as_f64().unwrap()
                    && r[col("delay_us")].parse::<f64>().unwrap()
                        == cell["delay_us"].as_f64().unwrap()
                    && r[col("controller")] == cell["controller"].as_str().unwrap()
            })
            .collect();
        assert_eq!(mine.len(), 2, "{cell}");
        let ok = mine.iter().filter(|r| r[col("converged")] == "1").count();
        assert_eq!(cell["success_rate"].as_f64().unwrap(), ok as f64 / 2.0);
        let left = mine.iter().filter(|r| r[col("left_domain")] == "1").count();
        assert_eq!(cell["left_domain"].as_u64().unwrap(), left as u64);
    }
    for png in ["timing-heatmaps.png", "timing-curves.png"] {
        let bytes = std::fs::read(out.join(png)).unwrap();
        assert!(
            bytes.starts_with(b"\x89PNG") && bytes.len() > 20_000,
            "{png}"
        );
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## Latency budget") && md.contains("timing-heatmaps.png"));
}

/// With no delay the study's RS episode is today's sampled run: its final
/// |e_R| is the one `simulate --control sampled` reports (computed there from
/// the reference itself, here from the Bundle's tick grid: equal to
/// rounding; a 250 us delay moves it by about 2e-4).
#[test]
fn the_zero_delay_cell_is_todays_sampled_run() {
    let dir = crate::util::scratch("timing-zero");
    let out = dir.join("out");
    let j = refspread(&[
        "timing",
        "--case",
        "case3",
        "--eps",
        "1",
        "--rates",
        "1000",
        "--delays",
        "0",
        "--controllers",
        "rs",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ])
    .ok()
    .json();
    let s = refspread(&[
        "simulate",
        "--case",
        "case3",
        "--eps",
        "1",
        "--loop",
        "closed",
        "--control",
        "sampled",
        "--rate",
        "1000",
        "--json",
    ])
    .ok()
    .json();
    let study = j["grid"][0]["e_final_p50"].as_f64().unwrap();
    let sampled = final_e_r(&s).unwrap_or_else(|| panic!("no final e_R in {s}"));
    assert!((study - sampled).abs() <= 1e-12, "{study} vs {sampled}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `|e_R|` of the sample at tf.
fn final_e_r(s: &Value) -> Option<f64> {
    let last = s["samples"].as_array()?.last()?;
    let e: Vec<f64> = last["e_R"]
        .as_array()?
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    (e.len() == 8).then(|| e.iter().map(|v| v * v).sum::<f64>().sqrt())
}

#[test]
fn bad_timing_study_input_is_refused_in_one_line_naming_the_flag() {
    for (args, says) in [
        (
            &["--delays", "-1ms"][..],
            "--delays: \"-1ms\" is a negative delay",
        ),
        (&["--delays", "0:2ms"], "--delays"),
        (&["--jitter", "gauss:1ms"], "--jitter"),
        (&["--jitter", "uniform:-1ms"], "--jitter"),
        (
            &["--jitter", "hgrm:/nonexistent.hgrm"],
            "--jitter: cannot read the .hgrm file",
        ),
        (
            &["--jitter", "trace:/nonexistent-run"],
            "--jitter: cannot read /nonexistent-run",
        ),
        (
            &["--jitter", "trace:Cargo.toml"],
            "--jitter: Cargo.toml: line 1: expected the header",
        ),
        (&["--rates", "0"], "--rates: 0 is not a control rate"),
        (
            &["--loss", "1.5"],
            "--loss 1.5: must be a probability in [0, 1]",
        ),
        (&["--loss", "-0.1"], "--loss"),
        (
            &["--saturation", "1,1,1"],
            "the reference itself is not feasible",
        ),
        (&["--controllers", "pid"], "--controllers"),
    ] {
        let dir = crate::util::scratch("timing-bad");
        let mut a = vec!["timing", "--out", dir.to_str().unwrap()];
        if args[0] != "--rates" {
            a.extend(["--rates", "1000"]);
        }
        a.extend_from_slice(args);
        refspread(&a).refused(&[says]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
