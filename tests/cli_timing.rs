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
    let sampled = final_e_r(&s, 8).unwrap_or_else(|| panic!("no final e_R in {s}"));
    assert!((study - sampled).abs() <= 1e-12, "{study} vs {sampled}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `|e_R|` of the sample at tf (`nx` states).
fn final_e_r(s: &Value, nx: usize) -> Option<f64> {
    let last = s["samples"].as_array()?.last()?;
    assert_eq!(last["t"], s["final"]["t"], "the last sample is at tf: {s}");
    let e: Vec<f64> = last["e_R"]
        .as_array()?
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    (e.len() == nx).then(|| e.iter().map(|v| v * v).sum::<f64>().sqrt())
}

/// `simulate --control sampled --loop closed --json` with `args`.
fn sampled(args: &[&str]) -> Value {
    let mut a = vec![
        "simulate",
        "--loop",
        "closed",
        "--control",
        "sampled",
        "--json",
    ];
    a.extend_from_slice(args);
    refspread(&a).ok().json()
}

/// `timing --json` with `args` into a scratch directory named `tag`.
fn study(tag: &str, args: &[&str]) -> Value {
    let dir = crate::util::scratch(tag);
    let out = dir.join("out");
    let mut a = vec!["timing", "--out", out.to_str().unwrap(), "--json"];
    a.extend_from_slice(args);
    let j = refspread(&a).ok().json();
    let _ = std::fs::remove_dir_all(&dir);
    j
}

/// The grid cell of (delay, controller).
fn cell<'a>(j: &'a Value, delay_us: f64, controller: &str) -> &'a Value {
    j["grid"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["delay_us"].as_f64() == Some(delay_us) && c["controller"] == controller)
        .unwrap_or_else(|| panic!("no cell {delay_us} us {controller}: {j}"))
}

/// The tripod's study: its zero-delay cells are the tripod's sampled runs
/// (RS and classic, `simulate --scenario tripod --control sampled`, which
/// computes `e_R` from the plant samples and the Bundle itself), and a
/// 500 us delay moves them (RS by about 1e-6, classic by about 1e-8).
#[test]
fn the_tripods_zero_delay_cells_are_its_sampled_runs_and_a_delay_moves_them() {
    let common = ["--scenario", "tripod", "--case", "tcase1", "--eps", "0.1"];
    let j = study(
        "timing-tripod",
        &[
            &common[..],
            &["--rates", "1000", "--delays", "0,500us", "--episodes", "2"],
        ]
        .concat(),
    );
    assert_eq!(j["system"], "tripod", "{j}");
    assert_eq!(j["grid"].as_array().unwrap().len(), 4, "{j}");
    for controller in ["rs", "classic"] {
        let s = sampled(&[&common[..], &["--rate", "1000", "--controller", controller]].concat());
        let want = final_e_r(&s, 14).unwrap_or_else(|| panic!("no final e_R in {s}"));
        let zero = cell(&j, 0.0, controller);
        assert_eq!(zero["success_rate"], 1.0, "{zero}");
        let got = zero["e_final_p50"].as_f64().unwrap();
        assert!((got - want).abs() <= 1e-12, "{controller}: {got} vs {want}");
        let late = cell(&j, 500.0, controller)["e_final_p50"].as_f64().unwrap();
        assert!(
            (late - want).abs() > 1e-9,
            "{controller}: 500 us moves |e_R|(tf): {late}"
        );
    }
    // The tripod's six limits, checked against its own feedforward.
    for (limits, says) in [
        (
            "inf,inf,1,inf,inf,inf",
            &[
                "--saturation: U3 = 1",
                "the reference itself is not feasible",
            ][..],
        ),
        ("inf,inf,inf", &["--saturation", "expected 6 limits"][..]),
    ] {
        refspread(&[
            "timing",
            "--scenario",
            "tripod",
            "--rates",
            "1000",
            "--saturation",
            limits,
        ])
        .refused(says);
    }
}

/// `--gains FILE`: every cell runs the designed table, as `simulate --gains`
/// does (at 2 kHz; sampled at 1 kHz the designed gains turn the block over
/// at t = 0.037 s in both), not the hand gains; a table of another scenario
/// is refused as there.
#[test]
fn a_study_with_a_gains_file_runs_the_designed_gains() {
    let dir = crate::util::scratch("timing-gains");
    let gains = dir.join("gains.toml").to_string_lossy().into_owned();
    refspread(&["design-gains", "--out", &gains]).ok();
    let common = ["--case", "case3", "--eps", "1"];
    let grid = ["--delays", "0", "--controllers", "rs"];
    // design-gains designs for the scenario's control rate (1 kHz); the study runs
    // the table at that rate and refuses it at any other, as simulate does.
    let with = study(
        "timing-gains-with",
        &[&common[..], &grid, &["--rates", "1000", "--gains", &gains]].concat(),
    );
    let without = study(
        "timing-gains-without",
        &[&common[..], &grid, &["--rates", "1000"]].concat(),
    );
    let s = sampled(&[&common[..], &["--rate", "1000", "--gains", &gains]].concat());
    let want = final_e_r(&s, 8).unwrap_or_else(|| panic!("no final e_R in {s}"));
    let got = with["grid"][0]["e_final_p50"].as_f64().unwrap();
    assert_eq!(with["grid"][0]["rate_hz"], 1000.0);
    assert!((got - want).abs() <= 1e-12, "{got} vs {want}");
    assert_eq!(with["grid"][0]["left_domain"], 0, "{with}");
    let hand = without["grid"][0]["e_final_p50"].as_f64().unwrap();
    assert!((hand - got).abs() > 1e-6, "designed {got}, hand {hand}");
    refspread(
        &[
            &["timing", "--gains", &gains, "--rates", "1000,2000"][..],
            &common,
        ]
        .concat(),
    )
    .refused(&[
        "--gains",
        "designed for sampled 1000 Hz control, used with sampled 2000 Hz",
    ]);
    let stiff = crate::util::scenario_file(&dir, "stiff", &[("stiffness", "stiffness = 600.0")]);
    refspread(&[
        "timing",
        "--scenario",
        &stiff,
        "--gains",
        &gains,
        "--rates",
        "1000",
    ])
    .refused(&["--gains", "designed for scenario `thesis`"]);
    let _ = std::fs::remove_dir_all(&dir);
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
