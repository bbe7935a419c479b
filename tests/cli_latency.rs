//! `refspread latency`: one invocation measures the raw iceoryx2 ring, its
//! peers (Unix and UDP sockets, zenoh with and without shared memory), the
//! timer-only loop, the in-process and the three-process pipeline of
//! `--scenario`; its JSON has every key with ordered percentiles and sane
//! counts, the payload sizes of the scenario's system (and the peers moved
//! exactly those bytes), the pipeline's ratios to every peer, and nothing of
//! any run is left behind. Sizes are small: these check the machinery, the
//! numbers are BENCHMARKS.md's business.

use crate::pipeline_support::{Guard, assert_run_gone};
use refspread::transport::remove_run_files;
use refspread::wire::{Command, StateSample};
use serde_json::Value;
use std::time::Duration;

const SYSTEMS: [&str; 4] = ["raw_ring", "timer_only", "in_process", "pipeline"];
/// The rings: the raw iceoryx2 ring and its peers.
const RINGS: [&str; 5] = ["raw_ring", "uds", "udp", "zenoh", "zenoh_shm"];
/// The run id suffixes of the rings and of the pipeline.
const RUN_SUFFIXES: [&str; 6] = ["ring", "uds", "udp", "zen", "zsh", "pipe"];

/// Removes every run's files (iceoryx2's, the peers' sockets) even if the test fails.
struct RunFiles(String);

impl Drop for RunFiles {
    fn drop(&mut self) {
        for s in RUN_SUFFIXES {
            remove_run_files(&format!("{}-{s}", self.0));
        }
    }
}

/// Every ring ran `ticks` ticks (lockstep: every one but the last answered;
/// realtime: the round trips counted per tick with the coordinated-omission
/// correction, so at least one per answered tick), moved the
/// scenario's payload bytes, reports its CPU per round trip for every
/// process, and the pipeline's ratios to it are the quotients they name.
/// Every row's CPU per round trip is its processes' tick-loop CPU
/// (`loop_cpu_s`) over its round trips, the same window for the rings and the
/// pipeline; that window lies inside the whole process (`cpu_s`: start-up,
/// the Bundle and the files too).
fn assert_cpu_window(j: &Value, sys: &str) {
    let r = &j[sys];
    let count = r["count"].as_f64().unwrap();
    for p in ["plant", "controller", "analyzer"] {
        let per = r["cpu_us_per_round_trip"][p].as_f64().unwrap();
        let window = r["loop_cpu_s"][p]
            .as_f64()
            .unwrap_or_else(|| panic!("{sys}.loop_cpu_s.{p}: {r}"));
        let whole = r["cpu_s"][p].as_f64().unwrap();
        assert!(
            (per * count - window * 1e6).abs() <= 1e-9 * window * 1e6,
            "{sys}.{p}: {per} us x {count} round trips is not the loop's {window} s"
        );
        assert!(
            window > 0.0 && window < whole,
            "{sys}.{p}: loop {window} s, whole process {whole} s"
        );
    }
}

fn assert_rings(j: &Value, ticks: u64) {
    let (sample, command) = (
        j["payload"]["sample_bytes"].as_f64().unwrap(),
        j["payload"]["command_bytes"].as_f64().unwrap(),
    );
    assert_cpu_window(j, "pipeline");
    for ring in RINGS {
        assert_system(j, ring);
        assert_cpu_window(j, ring);
        let r = &j[ring];
        assert_eq!(r["ticks"], ticks, "{ring}: {r}");
        let count = r["count"].as_u64().unwrap();
        match r["missed"].as_u64() {
            None => assert_eq!(count, ticks - 1, "{ring}: {r}"),
            Some(missed) => assert!(count + missed >= ticks - 1, "{ring}: {r}"),
        }
        assert_eq!(r["bytes_per_message"]["sample"], sample, "{ring}: {r}");
        assert_eq!(r["bytes_per_message"]["command"], command, "{ring}: {r}");
        let cpu = &r["cpu_us_per_round_trip"];
        let parts: Vec<f64> = ["plant", "controller", "analyzer"]
            .iter()
            .map(|p| cpu[p].as_f64().unwrap_or_else(|| panic!("{ring}.{p}: {r}")))
            .collect();
        assert!(parts.iter().all(|c| *c >= 0.0), "{ring}: {cpu}");
        let total = cpu["total"].as_f64().unwrap();
        assert!(
            (total - parts.iter().sum::<f64>()).abs() < 1e-9,
            "{ring}: {cpu}"
        );
        assert!(r["busy_polling"].is_boolean(), "{ring}: {r}");
        if ring != "raw_ring" {
            for q in ["p50", "p99"] {
                let ratio = j[format!("ratio_{q}_pipeline_over_{ring}")]
                    .as_f64()
                    .unwrap();
                let want = j["pipeline"][format!("{q}_us")].as_f64().unwrap()
                    / r[format!("{q}_us")].as_f64().unwrap();
                assert!(
                    (ratio - want).abs() <= 1e-12 * want,
                    "{ring} {q}: {ratio} vs {want}"
                );
            }
        }
    }
    assert!(
        j["pipeline"]["cpu_us_per_round_trip"]["total"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    assert!(j["targets"]["p50_and_p99_at_most_uds"].is_boolean(), "{j}");
    assert!(
        j["targets"]["cpu_per_round_trip_at_most_uds"].is_boolean(),
        "{j}"
    );
}

fn assert_runs_gone(base: &str) {
    for s in RUN_SUFFIXES {
        assert_run_gone(&format!("{base}-{s}"));
    }
}

fn percentiles(v: &Value, what: &str) -> Vec<f64> {
    ["p50_us", "p90_us", "p99_us", "p999_us", "max_us"]
        .iter()
        .map(|k| {
            v[k].as_f64()
                .unwrap_or_else(|| panic!("{what}.{k} missing or not a number: {v}"))
        })
        .collect()
}

fn assert_system(j: &Value, sys: &str) {
    let v = &j[sys];
    let p = percentiles(v, sys);
    assert!(p.iter().all(|x| x.is_finite() && *x >= 0.0), "{sys}: {p:?}");
    assert!(
        p.windows(2).all(|w| w[0] <= w[1]),
        "{sys} not ordered: {p:?}"
    );
    let late = v["late_fraction"]
        .as_f64()
        .unwrap_or_else(|| panic!("{sys}.late_fraction: {v}"));
    assert!((0.0..=1.0).contains(&late), "{sys}.late_fraction {late}");
    let hops = v["hops"].as_object().expect("hops");
    assert!(!hops.is_empty(), "{sys}: no hops");
    for (name, h) in hops {
        let p = percentiles(h, &format!("{sys}.hops.{name}"));
        assert!(p.windows(2).all(|w| w[0] <= w[1]), "{sys}.{name}: {p:?}");
    }
}

/// The plank-block's payloads (state (5.19) and input (5.6)), which every
/// scenario here has.
fn assert_plank_block_payload(j: &Value) {
    assert_eq!(
        j["payload"],
        serde_json::json!({
            "state_len": 8,
            "input_len": 3,
            "sample_bytes": std::mem::size_of::<StateSample<8, 3>>(),
            "command_bytes": std::mem::size_of::<Command<8, 3>>(),
        }),
        "{j}"
    );
}

fn run_latency(g: &mut Guard, tag: &str, extra: &[&str]) -> (Value, String) {
    let base = format!("t{}-{tag}", std::process::id());
    let out = g.dir.join("out");
    let out_s = out.to_string_lossy().into_owned();
    let mut args = vec!["latency", "--run-id", &base, "--out", &out_s, "--json"];
    args.extend_from_slice(extra);
    let f = g.run("latency", &args, Duration::from_secs(180)).ok();
    assert!(f.stderr.contains("(a) raw iceoryx2 ring"), "{}", f.stderr);
    assert!(f.stderr.contains("peer zenoh_shm"), "{}", f.stderr);
    assert!(
        f.stderr.contains("(d) three-process pipeline"),
        "{}",
        f.stderr
    );
    (f.json(), base)
}

#[test]
fn lockstep_reports_every_system_with_ordered_percentiles_and_leaves_nothing_behind() {
    let mut g = Guard::new("latency-lockstep");
    let _files = RunFiles(format!("t{}-lls", std::process::id()));
    let (j, base) = run_latency(
        &mut g,
        "lls",
        &["--scenario", "thesis", "--max", "--samples", "500"],
    );
    for sys in SYSTEMS {
        assert_system(&j, sys);
    }
    assert_eq!(j["pacing"], "lockstep");
    // Lockstep's default spin budget (plant and controller).
    assert_eq!(j["wait_spin_us"], 20.0, "{j}");
    assert_eq!(j["scenario"], "thesis");
    assert_plank_block_payload(&j);
    // The ring runs exactly the ticks asked for; in-process and pipeline whole 3 s episodes.
    assert_eq!(j["raw_ring"]["ticks"], 500, "{j}");
    assert_eq!(j["raw_ring"]["count"], 499, "{j}");
    assert_eq!(j["timer_only"]["ticks"], 500, "{j}");
    assert_eq!(j["in_process"]["ticks"], 3001, "{j}");
    assert_eq!(j["pipeline"]["ticks"], 3001, "{j}");
    assert_eq!(j["pipeline"]["count"], 3000, "{j}");
    let ratio = j["ratio_p50_pipeline_over_raw"].as_f64().expect("ratio");
    assert!(ratio.is_finite() && ratio > 0.0, "{ratio}");
    let tps = j["ticks_per_s_lockstep"].as_f64().expect("ticks/s");
    assert!(tps > 100.0, "{tps}");
    assert!(
        j["ticks_per_s_raw_ring_lockstep"]
            .as_f64()
            .expect("ring ticks/s")
            > 100.0
    );
    for role in ["plant", "controller", "analyzer"] {
        let rss = j["pipeline"]["max_rss_kib"][role].as_u64().expect("rss");
        assert!(rss > 0, "{role} rss");
    }
    assert!(j["targets"]["p50_ratio_at_most_1_3"].is_boolean(), "{j}");
    assert_rings(&j, 500);
    assert_runs_gone(&base);
}

#[test]
fn realtime_counts_late_and_missed_ticks_against_the_timer_floor_of_a_scenario_file() {
    let mut g = Guard::new("latency-realtime");
    let _files = RunFiles(format!("t{}-lrt", std::process::id()));
    // A 2 s horizon at 500 Hz: the pipeline rows must run this scenario's
    // Bundle (1001 samples per episode), not the built-in thesis's (3001 at 1 kHz).
    let scenario = crate::util::scenario_file(
        &g.dir,
        "short",
        &[
            ("name =", "name = \"short\""),
            ("tf =", "tf = 2.0"),
            ("rate_hz =", "rate_hz = 500.0"),
        ],
    );
    let (j, base) = run_latency(
        &mut g,
        "lrt",
        &[
            "--scenario",
            &scenario,
            "--pacing",
            "realtime",
            "--samples",
            "300",
        ],
    );
    for sys in SYSTEMS {
        assert_system(&j, sys);
    }
    assert_eq!(j["pacing"], "realtime");
    // Realtime blocks at once by default.
    assert_eq!(j["wait_spin_us"], 0.0, "{j}");
    assert_eq!(j["scenario"], "short");
    assert_eq!(j["rate_hz"], 500.0, "the scenario's rate: {j}");
    assert_plank_block_payload(&j);
    assert_eq!(j["in_process"]["ticks"], 1001, "{j}");
    assert_eq!(j["pipeline"]["ticks"], 1001, "{j}");
    assert_eq!(j["raw_ring"]["ticks"], 300, "{j}");
    assert_eq!(j["timer_only"]["ticks"], 300, "{j}");
    for sys in ["raw_ring", "timer_only", "pipeline"] {
        assert!(j[sys]["missed"].as_u64().is_some(), "{sys}.missed: {j}");
    }
    let excess = j["late_fraction_pipeline_minus_timer"]
        .as_f64()
        .expect("excess");
    // The excess is the difference of the two late fractions it names, and
    // the target verdict follows from it.
    let late = |sys: &str| j[sys]["late_fraction"].as_f64().unwrap();
    assert!(
        (excess - (late("pipeline") - late("timer_only"))).abs() < 1e-12,
        "{excess}: {j}"
    );
    assert_eq!(
        j["targets"]["late_excess_at_most_1_pp"],
        serde_json::json!(excess <= 0.01),
        "{j}"
    );
    assert!(j["targets"]["zero_missed"].is_boolean(), "{j}");
    assert!(
        j["pipeline"]["hops"]["plant_wake_lateness"].is_object(),
        "{j}"
    );
    for ring in RINGS {
        assert!(j[ring]["missed"].as_u64().is_some(), "{ring}.missed: {j}");
    }
    assert_rings(&j, 300);
    assert_runs_gone(&base);
}

#[test]
fn refused_options_are_one_line_with_exit_code_2() {
    let r = crate::util::refspread(&["latency", "--max", "--pacing", "realtime"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert_eq!(r.stderr.lines().count(), 1, "{}", r.stderr);
    crate::util::refspread(&["latency", "--rate", "0"]).refused(&["--rate"]);
    crate::util::refspread(&["latency", "--scenario", "nope"]).refused(&["scenario nope"]);
    crate::util::refspread(&["latency", "--pin", "1,2"]).refused(&["--pin"]);
    crate::util::refspread(&["latency", "--peers", "uds,pigeon"]).refused(&["--peers pigeon"]);
    crate::util::refspread(&["latency", "--pin", "5000,0,0"]).refused(&["--pin", "CPU 5000"]);
    crate::util::refspread(&["run", "--pin", "0,0,4096"]).refused(&["--pin", "CPU 4096"]);
    // SCHED_FIFO without CAP_SYS_NICE (dropped from the bounding set) and RLIMIT_RTPRIO 0.
    if std::path::Path::new("/usr/bin/setpriv").exists() {
        let out = std::process::Command::new("/usr/bin/setpriv")
            .args([
                "--bounding-set",
                "-sys_nice",
                "--",
                env!("CARGO_BIN_EXE_refspread"),
            ])
            .args(["latency", "--rt-priority", "50", "--samples", "10", "--out"])
            .arg(crate::util::scratch("latency-rt-refused"))
            .output()
            .expect("setpriv");
        let stderr = String::from_utf8_lossy(&out.stderr);
        // Only meaningful where the limit does not permit it anyway.
        if out.status.code() == Some(2) {
            assert_eq!(stderr.lines().count(), 1, "{stderr}");
            assert!(stderr.contains("--rt-priority 50"), "{stderr}");
            assert!(stderr.contains("SCHED_FIFO"), "{stderr}");
        }
    }
}

/// The column `name` of the first row of the plant's trace in `out`.
fn first_trace_value(out: &std::path::Path, name: &str) -> f64 {
    let text = std::fs::read_to_string(out.join("plant-trace.csv")).expect("plant-trace.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = header.iter().position(|c| *c == name).expect(name);
    lines
        .next()
        .expect("a row")
        .split(',')
        .nth(col)
        .expect(name)
        .parse()
        .expect(name)
}

#[test]
fn the_tripod_is_measured_with_its_own_payload_and_its_case() {
    let mut g = Guard::new("latency-tripod");
    let base = format!("t{}-ltr", std::process::id());
    let _files = RunFiles(base.clone());
    let out = g.dir.join("out");
    let out_s = out.to_string_lossy().into_owned();
    let args = [
        "latency",
        "--scenario",
        "tripod",
        "--case",
        "tcase2",
        "--max",
        "--samples",
        "300",
        "--peers",
        "none",
        "--run-id",
        &base,
        "--out",
        &out_s,
        "--json",
    ];
    let j = g
        .run("latency", &args, Duration::from_secs(180))
        .ok()
        .json();
    assert_eq!(j["system"], "tripod", "{j}");
    assert_eq!(j["scenario"], "tripod", "{j}");
    // The ring carries the tripod's StateSample<14, 6> / Command<14, 6>.
    assert_eq!(
        j["payload"],
        serde_json::json!({
            "state_len": 14,
            "input_len": 6,
            "sample_bytes": std::mem::size_of::<StateSample<14, 6>>(),
            "command_bytes": std::mem::size_of::<Command<14, 6>>(),
        }),
        "{j}"
    );
    for sys in SYSTEMS {
        assert_system(&j, sys);
    }
    assert_eq!(j["raw_ring"]["ticks"], 300, "{j}");
    assert_eq!(j["raw_ring"]["count"], 299, "{j}");
    let bytes = &j["raw_ring"]["bytes_per_message"];
    assert_eq!(
        bytes["sample"].as_f64(),
        j["payload"]["sample_bytes"].as_f64(),
        "{j}"
    );
    assert_eq!(
        bytes["command"].as_f64(),
        j["payload"]["command_bytes"].as_f64(),
        "{j}"
    );
    // In process and through the processes: one whole tripod episode, the
    // pipeline's bit-identical to the in-process run.
    assert_eq!(j["in_process"]["ticks"], 3001, "{j}");
    assert_eq!(j["pipeline"]["ticks"], 3001, "{j}");
    assert_eq!(j["pipeline"]["count"], 3000, "{j}");
    let note = j["pipeline"]["note"].as_str().expect("note");
    assert!(note.contains("bit-identical true"), "{note}");
    // --case reached the run: x(t0) = alpha(t0) + eps d with tcase2's
    // d = beta 0.2 (TRIPOD.md), from the start pose beta 0.3, gamma -0.2 at
    // the scenario's eps 0.01; tcase1 (the scenario's own) would move gamma.
    let beta0 = first_trace_value(&out, "beta");
    let gamma0 = first_trace_value(&out, "gamma");
    assert!(
        (beta0 - (0.3 + 0.01 * 0.2)).abs() < 1e-12,
        "beta(t0) {beta0}"
    );
    assert!((gamma0 + 0.2).abs() < 1e-12, "gamma(t0) {gamma0}");
    assert_runs_gone(&base);
}
