//! The three processes started by hand, HIL style, with a shared run id and
//! Bundle, in any order.

use crate::pipeline_support::{Guard, assert_bit_identical, assert_run_gone, bundle_in};
use std::time::Duration;

/// CPU time (utime + stime, in clock ticks) of process `pid`; None once it is gone.
fn cpu_ticks(pid: i32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    Some(fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?)
}

/// Return once `pid` used no CPU over 300 ms (it blocks), or it is gone, or after `cap`.
fn wait_until_blocked(pid: i32, cap: Duration) {
    let end = std::time::Instant::now() + cap;
    let mut last = cpu_ticks(pid);
    while std::time::Instant::now() < end {
        std::thread::sleep(Duration::from_millis(300));
        let now = cpu_ticks(pid);
        if now.is_none() || now == last {
            return;
        }
        last = now;
    }
}

#[test]
fn processes_started_by_hand_in_the_order_analyzer_plant_controller_run_the_episode() {
    let mut g = Guard::new("hand");
    let id = g.run_id("hand");
    let out = g.dir.join("out");
    let out_s = out.to_string_lossy().into_owned();
    let prepared = g
        .run(
            "prepare",
            &["prepare", "--case", "case3", "--out", &out_s, "--json"],
            Duration::from_secs(60),
        )
        .ok()
        .json();
    let bundle = prepared["path"].as_str().unwrap().to_owned();
    assert_eq!(bundle_in(&out).to_string_lossy(), bundle);
    let common = ["--run-id", id.as_str(), "--bundle", bundle.as_str()];
    let with = |role: &str, extra: &[&str]| -> Vec<String> {
        let mut v = vec![role.to_owned()];
        v.extend(common.iter().map(|s| s.to_string()));
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let analyzer = with("analyzer", &["--out", &out_s]);
    let plant = with("plant", &["--out", &out_s]);
    let controller = with("controller", &[]);
    let a = g.start("analyzer", &analyzer);
    std::thread::sleep(Duration::from_millis(400));
    let p = g.start("plant", &plant);
    std::thread::sleep(Duration::from_millis(400));
    let c = g.start("controller", &controller);
    let fc = g.wait(c, Duration::from_secs(60)).ok();
    let fp = g.wait(p, Duration::from_secs(60)).ok();
    let fa = g.wait(a, Duration::from_secs(60)).ok();
    assert!(fp.stdout.contains("3001 samples"), "{}", fp.stdout);
    assert!(fc.stdout.contains("3000 commands"), "{}", fc.stdout);
    assert!(fa.stdout.contains("round_trip"), "{}", fa.stdout);
    assert_bit_identical(&out, 1);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["samples"], 3001);
    assert_eq!(summary["counters"]["sample_gaps"], 0);
    assert_run_gone(&id);
}

#[test]
fn a_controller_with_another_bundle_is_refused_with_both_hashes_named() {
    let mut g = Guard::new("refuse");
    let id = g.run_id("refuse");
    let (oa, ob) = (g.dir.join("a"), g.dir.join("b"));
    let prep = |g: &mut Guard, case: &str, out: &std::path::Path| {
        let j = g
            .run(
                &format!("prepare-{case}"),
                &[
                    "prepare",
                    "--case",
                    case,
                    "--out",
                    &out.to_string_lossy(),
                    "--json",
                ],
                Duration::from_secs(60),
            )
            .ok()
            .json();
        (
            j["path"].as_str().unwrap().to_owned(),
            j["scenario_hash"].as_str().unwrap().to_owned(),
        )
    };
    let (ba, ha) = prep(&mut g, "case3", &oa);
    let (bb, hb) = prep(&mut g, "case2", &ob);
    let oa_s = oa.to_string_lossy().into_owned();
    let p = g.start(
        "plant",
        &[
            "plant",
            "--run-id",
            &id,
            "--bundle",
            &ba,
            "--out",
            &oa_s,
            "--connect-timeout",
            "3",
        ],
    );
    let fc = g.run(
        "controller",
        &["controller", "--run-id", &id, "--bundle", &bb],
        Duration::from_secs(30),
    );
    assert_eq!(fc.code, 2, "stderr:\n{}", fc.stderr);
    let line = fc.stderr.trim();
    assert_eq!(line.lines().count(), 1, "{line}");
    assert!(
        line.starts_with("error: controller refuses the plant"),
        "{line}"
    );
    assert!(line.contains(&ha) && line.contains(&hb), "{line}");
    let fp = g.wait(p, Duration::from_secs(30));
    assert_eq!(
        fp.code, 1,
        "the plant gives up after its connect timeout: {}",
        fp.stderr
    );
    assert!(fp.stderr.contains("gave up after 3 s"), "{}", fp.stderr);
    assert_run_gone(&id);
}

#[test]
fn a_stalled_analyzer_makes_a_long_lockstep_run_wait_instead_of_losing_samples() {
    let mut g = Guard::new("stall");
    let run = g.prepare("stall", &[]);
    let (id, out, out_s) = (run.id.as_str(), run.out.as_path(), run.out_s.as_str());
    // 20 episodes: 60020 samples, far more than the analyzer's lockstep buffer (8192).
    let a = g.start(
        "analyzer",
        &run.args("analyzer", &["--quiet", "--out", out_s]),
    );
    let c = g.start(
        "controller",
        &run.args("controller", &["--quiet", "--out", out_s]),
    );
    let p = g.start(
        "plant",
        &run.args("plant", &["--quiet", "--out", out_s, "--episodes", "20"]),
    );
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while !out.join("plant-trace.csv").exists() {
        assert!(
            std::time::Instant::now() < deadline,
            "the run did not start"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(50));
    // SAFETY: kill has no memory effects.
    unsafe { libc::kill(g.pid(a), libc::SIGSTOP) };
    // Keep the analyzer stopped until the plant blocks (its CPU time stops
    // growing): on a loaded machine a fixed stall may end before the plant
    // has filled the analyzer's buffer. A plant that never blocks finishes
    // the run and fails the flow_waits assertion below.
    wait_until_blocked(g.pid(p), Duration::from_secs(30));
    // SAFETY: as above.
    unsafe { libc::kill(g.pid(a), libc::SIGCONT) };
    g.wait(p, Duration::from_secs(120)).ok();
    g.wait(c, Duration::from_secs(60)).ok();
    g.wait(a, Duration::from_secs(60)).ok();
    let plant: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plant.json")).unwrap()).unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(plant["samples"], 20 * 3001);
    assert!(plant["flow_waits"].as_u64().unwrap() >= 1, "{plant}");
    // Lockstep has no deadline: every integration at once, none in a spin window.
    assert_eq!(plant["integration_us"]["count"], 20 * 3000, "{plant}");
    assert_eq!(plant["integrated_in_spin_window"], 0, "{plant}");
    // Started without --wait-spin-us: lockstep's budget, the controller's from the plant's Hello.
    let controller: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("controller.json")).unwrap())
            .unwrap();
    assert_eq!(plant["wait_spin_us"], 20.0, "{plant}");
    assert_eq!(controller["wait_spin_us"], 20.0, "{controller}");
    assert_eq!(summary["samples"], 20 * 3001, "{summary}");
    assert_eq!(summary["counters"]["sample_gaps"], 0, "{summary}");
    assert_eq!(summary["counters"]["command_gaps"], 0, "{summary}");
    assert_bit_identical(out, 20);
    assert_run_gone(id);
}

/// A stop of the whole run (the launcher's, on SIGINT/SIGTERM) marks the run
/// before it signals anyone. A controller or analyzer that finds the plant
/// gone before its own SIGTERM came reports the stop, not a dead plant.
/// Here no signal reaches them at all: only the mark and the plant's death,
/// the worst case of a launcher preempted between its signals.
#[test]
fn a_plant_gone_while_the_run_is_marked_stopping_is_the_stop_not_a_fault() {
    let mut g = Guard::new("stopmark");
    let run = g.prepare("stopmark", &[]);
    let (id, out, out_s) = (run.id.as_str(), run.out.as_path(), run.out_s.as_str());
    let a = g.start(
        "analyzer",
        &run.args("analyzer", &["--quiet", "--out", out_s]),
    );
    let c = g.start(
        "controller",
        &run.args("controller", &["--quiet", "--out", out_s]),
    );
    let p = g.start(
        "plant",
        &run.args(
            "plant",
            &["--quiet", "--out", out_s, "--pacing", "realtime"],
        ),
    );
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while !out.join("plant-trace.csv").exists() {
        assert!(
            std::time::Instant::now() < deadline,
            "the run did not start"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(200));
    refspread::transport::mark_stopping(id).unwrap();
    // SAFETY: kill has no memory effects.
    unsafe { libc::kill(g.pid(p), libc::SIGKILL) };
    let fc = g.wait(c, Duration::from_secs(60));
    let fa = g.wait(a, Duration::from_secs(60));
    assert_eq!(fc.code, 130, "{}", fc.stderr);
    assert_eq!(fa.code, 130, "{}", fa.stderr);
    for file in ["controller.json", "summary.json"] {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join(file)).unwrap()).unwrap();
        assert!(
            v["error"].as_str().unwrap_or("").contains("SIGINT/SIGTERM"),
            "{file}: {v}"
        );
    }
    let controller: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("controller.json")).unwrap())
            .unwrap();
    assert_eq!(
        controller["wait_spin_us"], 0.0,
        "a realtime plant's controller blocks at once: {controller}"
    );
    g.wait(p, Duration::from_secs(10));
    assert_run_gone(id);
}
