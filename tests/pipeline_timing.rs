//! The latency-faithful realtime plant and the replay of its runs: a short
//! realtime run applies every command at its measured arrival, records the
//! schedule in timing.csv, and `refspread replay` reproduces its trace bit
//! for bit (and names the first difference when the trace was altered).

use crate::pipeline_support::{EXE, Guard, bundle_in, in_process_digests, plant_trace};
use crate::util::scenario_file;
use std::time::Duration;

/// `refspread run --json` of the thesis scenario cut to tf = 1.5 s, with
/// `extra`, under `g`: its output directory and its JSON.
fn short_run(g: &mut Guard, tag: &str, extra: &[&str]) -> (std::path::PathBuf, serde_json::Value) {
    let id = g.run_id(tag);
    let out = g.dir.join("out");
    let out_s = out.to_string_lossy().into_owned();
    let sc = scenario_file(&g.dir, "short", &[("tf = ", "tf = 1.5")]);
    let mut args = vec!["run", "--run-id", &id, "--out", &out_s, "--scenario", &sc];
    args.extend_from_slice(extra);
    let j = g
        .run("launcher", &args, Duration::from_secs(120))
        .ok()
        .json();
    (out, j)
}

/// A realtime run of 1.5 s (the impacts at 1.05 / 1.12 s are inside), replayed.
#[test]
fn a_realtime_run_feels_its_measured_latency_and_replays_bit_for_bit() {
    let mut g = Guard::new("tm-rt");
    let (out, j) = short_run(
        &mut g,
        "tmrt",
        &["--pacing", "realtime", "--inject", "200us", "--json"],
    );
    let out_s = out.to_string_lossy().into_owned();
    assert_eq!(j["apply_at"], "arrival", "{j}");
    assert_eq!(j["inject"], "200us");
    // Every command acted at its measured arrival plus the injected 200 us.
    let timing = std::fs::read_to_string(out.join("timing.csv")).expect("timing.csv");
    let delays: Vec<i64> = timing
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(2).and_then(|d| d.parse().ok()))
        .collect();
    assert_eq!(timing.lines().count(), 1 + 1500, "one row per tick");
    assert!(delays.len() > 1400, "{} commands arrived", delays.len());
    assert!(
        delays.iter().all(|&d| d > 200_000),
        "measured arrival + 200 us"
    );
    // ... so the trajectory is not the undelayed one.
    let undelayed = in_process_digests(&bundle_in(&out));
    let got: Vec<u64> = plant_trace(&out).iter().map(|r| r.digest).collect();
    assert_eq!(got.len(), undelayed.len());
    assert_ne!(
        got.last(),
        undelayed.last(),
        "the latency changed the trajectory"
    );

    let r = g
        .run(
            "replay",
            &["replay", "--from", &out_s, "--json"],
            Duration::from_secs(60),
        )
        .ok()
        .json();
    assert_eq!(r["bit_identical"], true, "{r}");
    assert_eq!(r["ticks"], 1501);

    // One bit of one state in the recording: named by tick and field, exit code 1.
    let path = out.join("plant-trace.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let mut f: Vec<String> = lines[1201].split(',').map(str::to_owned).collect();
    let v: f64 = f[13].parse().unwrap();
    f[13] = format!("{:e}", f64::from_bits(v.to_bits() + 1));
    lines[1201] = f.join(",");
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    let bad = g.run(
        "replay-bad",
        &["replay", "--from", &out_s, "--json"],
        Duration::from_secs(60),
    );
    assert_eq!(bad.code, 1, "{}", bad.stderr);
    let r = bad.json();
    assert_eq!(r["bit_identical"], false);
    assert_eq!(r["first_difference"]["tick"], 1200, "{r}");
    assert_eq!(r["first_difference"]["field"], "y_l", "{r}");
}

/// The tripod's realtime run (`StateSample<14, 6>`) replays bit for bit
/// too, and a changed bit of one of its coordinates is named.
#[test]
fn a_realtime_tripod_run_replays_bit_for_bit() {
    let mut g = Guard::new("tm-rt-tripod");
    let id = g.run_id("tmrtt");
    let out = g.dir.join("out");
    let out_s = out.to_string_lossy().into_owned();
    let args = [
        "run",
        "--scenario",
        "tripod",
        "--case",
        "tcase1",
        "--pacing",
        "realtime",
        "--inject",
        "200us",
        // A spin too short to integrate in: the plant integrates at once.
        "--spin-us",
        "50",
        "--run-id",
        &id,
        "--out",
        &out_s,
        "--json",
    ];
    let j = g
        .run("launcher", &args, Duration::from_secs(120))
        .ok()
        .json();
    assert_eq!(j["system"], "tripod", "{j}");
    assert_eq!(j["apply_at"], "arrival", "{j}");
    assert_eq!(j["integrated_in_spin_window"], 0, "{j}");
    assert!(j["plant_integration_us"]["count"].as_u64() > Some(0), "{j}");
    let replay = |g: &mut Guard, tag: &str| {
        g.run(
            tag,
            &["replay", "--from", &out_s, "--json"],
            Duration::from_secs(60),
        )
    };
    let r = replay(&mut g, "replay").ok().json();
    assert_eq!(r["bit_identical"], true, "{r}");
    assert_eq!(r["ticks"], 3001, "{r}");

    let path = out.join("plant-trace.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let z = lines[0].split(',').position(|c| c == "z_l").expect("z_l");
    let mut f: Vec<String> = lines[1501].split(',').map(str::to_owned).collect();
    let v: f64 = f[z].parse().unwrap();
    f[z] = format!("{:e}", f64::from_bits(v.to_bits() + 1));
    lines[1501] = f.join(",");
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    let bad = replay(&mut g, "replay-bad");
    assert_eq!(bad.code, 1, "{}", bad.stderr);
    let r = bad.json();
    assert_eq!(r["first_difference"]["tick"], 1500, "{r}");
    assert_eq!(r["first_difference"]["field"], "z_l", "{r}");
}

/// Lockstep with an injected jittered delay, loss and the classic
/// controller: the three processes draw the schedule the in-process runner
/// draws, bit for bit. (eps = 0.1: from about 0.2 on the classic controller
/// drives the block off the plank in this scenario.)
#[test]
fn lockstep_with_injected_jitter_loss_and_the_classic_controller_matches_in_process() {
    let mut g = Guard::new("tm-ls");
    let (out, j) = short_run(
        &mut g,
        "tmls",
        &[
            "--eps",
            "0.1",
            "--controller",
            "classic",
            "--inject",
            "1ms+exp:500us",
            "--loss",
            "0.1",
            "--timing-seed",
            "7",
            "--episodes",
            "2",
            "--json",
        ],
    );
    let out_s = out.to_string_lossy().into_owned();
    assert_eq!(j["bit_identical_to_in_process"], true, "{j}");
    assert_eq!(j["controller"], "classic");
    let lost = j["lost_commands"].as_u64().unwrap();
    assert!(
        (200..400).contains(&lost),
        "10 % of 3000 commands lost: {lost}"
    );
    let r = g
        .run(
            "replay",
            &["replay", "--from", &out_s, "--json"],
            Duration::from_secs(60),
        )
        .ok()
        .json();
    assert_eq!(r["bit_identical"], true, "{r}");
    assert_eq!(r["episodes"], 2);
}

#[test]
fn bad_timing_options_are_refused_in_one_line_naming_the_flag() {
    for (args, says) in [
        (
            &["--inject", "-2ms"][..],
            "--inject: \"-2ms\" is a negative delay",
        ),
        (
            &["--inject", "uniform:2ms"],
            "--inject: \"uniform:2ms\": expected uniform:LO..HI",
        ),
        (
            &["--inject", "hgrm:/nonexistent.hgrm"],
            "--inject: cannot read the .hgrm file /nonexistent.hgrm",
        ),
        (
            &["--inject", "trace:/nonexistent-run"],
            "--inject: cannot read /nonexistent-run",
        ),
        (
            &["--inject", "1ms+trace:Cargo.toml"],
            "--inject: Cargo.toml: line 1: expected the header",
        ),
        (
            &["--loss", "1.5"],
            "--loss 1.5: must be a probability in [0, 1]",
        ),
        (
            &["--saturation", "1,1,1"],
            "the reference itself is not feasible",
        ),
        (
            &["--apply-at", "arrival"],
            "--apply-at arrival: lockstep has no measured arrival",
        ),
        (&["--controller", "pid"], "--controller"),
    ] {
        let dir = crate::util::scratch("tm-bad");
        let out = dir.join("out");
        let mut a = vec!["run", "--out", out.to_str().unwrap()];
        a.extend_from_slice(args);
        let r = std::process::Command::new(EXE).args(&a).output().unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
