//! Runs on one machine do not see each other, and a run never leaves
//! processes or shared memory behind, whatever happens.

use crate::pipeline_support::{
    Guard, Launched, assert_bit_identical, assert_run_gone, processes_of_run,
    scenario_with_contact_gains,
};
use std::time::{Duration, Instant};

#[test]
fn two_runs_at_the_same_time_with_different_run_ids_do_not_interfere() {
    let mut g = Guard::new("iso");
    let file = scenario_with_contact_gains(&g.dir, 400.0);
    let file = file.to_string_lossy().into_owned();
    let (a, b) = (g.run_id("isoA"), g.run_id("isoB"));
    let (oa, ob) = (g.dir.join("a"), g.dir.join("b"));
    let (oa_s, ob_s) = (
        oa.to_string_lossy().into_owned(),
        ob.to_string_lossy().into_owned(),
    );
    // Different scenarios: any crosstalk would break the bit-identity of both.
    let ia = g.start(
        "a",
        &[
            "run",
            "--run-id",
            &a,
            "--out",
            &oa_s,
            "--case",
            "case3",
            "--episodes",
            "12",
            "--json",
        ],
    );
    let ib = g.start(
        "b",
        &[
            "run",
            "--run-id",
            &b,
            "--out",
            &ob_s,
            "--scenario",
            &file,
            "--case",
            "case2",
            "--episodes",
            "12",
            "--json",
        ],
    );
    let ja = g.wait(ia, Duration::from_secs(180)).ok().json();
    let jb = g.wait(ib, Duration::from_secs(180)).ok().json();
    for (j, out, id) in [(&ja, &oa, &a), (&jb, &ob, &b)] {
        assert_eq!(j["run_id"], id.as_str());
        assert_eq!(j["bit_identical_to_in_process"], true, "{j}");
        assert_eq!(j["episodes"], 12);
        assert_eq!(j["ticks"], 12 * 3001);
        assert_eq!(j["sample_gaps"], 0);
        assert_eq!(j["command_gaps"], 0);
        assert_bit_identical(out, 12);
        assert_run_gone(id);
    }
    assert_ne!(ja["scenario_hash"], jb["scenario_hash"]);
}

#[test]
fn ctrl_c_stops_a_run_reaps_every_process_and_removes_its_files() {
    let mut g = Guard::new("sigint");
    let Launched { id, out, index: i } = g.start_run("sigint", &["--pacing", "realtime"]);
    // Wait until the plant has started ticking (its trace file exists).
    let deadline = Instant::now() + Duration::from_secs(60);
    while !(out.join("plant-trace.csv").exists() && processes_of_run(&id).len() == 4) {
        assert!(Instant::now() < deadline, "the run did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
    // SAFETY: kill has no memory effects.
    unsafe { libc::kill(g.pid(i), libc::SIGINT) };
    let f = g.wait(i, Duration::from_secs(30));
    assert_eq!(f.code, 130, "stderr:\n{}", f.stderr);
    assert!(f.stderr.contains("interrupted"), "{}", f.stderr);
    assert_run_gone(&id);
    // Every process flushed its report before exiting.
    let plant: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plant.json")).unwrap()).unwrap();
    assert!(plant["samples"].as_u64().unwrap() > 10, "{plant}");
    assert!(
        plant["error"].as_str().unwrap().contains("SIGINT/SIGTERM"),
        "{plant}"
    );
    assert!(out.join("summary.json").exists());
}

#[test]
fn a_controller_killed_mid_run_leaves_nothing_behind() {
    let mut g = Guard::new("kill");
    // Feedforward alone (open loop) from mid-run stays in the validity
    // domain only without a perturbation: --eps 0.
    let Launched { id, out, index: i } = g.start_run(
        "kill",
        &["--pacing", "realtime", "--no-restart", "--eps", "0"],
    );
    let deadline = Instant::now() + Duration::from_secs(60);
    let controller = loop {
        assert!(Instant::now() < deadline, "the run did not start");
        let pids = processes_of_run(&id);
        let c = pids.iter().copied().find(|p| {
            std::fs::read(format!("/proc/{p}/cmdline"))
                .map(|c| {
                    c.starts_with(crate::pipeline_support::EXE.as_bytes())
                        && String::from_utf8_lossy(&c).contains("\0controller\0")
                })
                .unwrap_or(false)
        });
        if let (Some(c), true) = (c, out.join("plant-trace.csv").exists()) {
            break c;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: kill has no memory effects.
    unsafe { libc::kill(controller, libc::SIGKILL) };
    // A dead controller is a fault the run survives (pipeline_faults.rs):
    // the plant finishes on feedforward.
    let f = g.wait(i, Duration::from_secs(30));
    assert_eq!(f.code, 0, "stderr:\n{}", f.stderr);
    assert!(f.stderr.contains("controller"), "{}", f.stderr);
    assert_run_gone(&id);
}
