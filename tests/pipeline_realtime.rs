//! A realtime run keeps every tick and measures every hop.

use crate::pipeline_support::{
    Guard, assert_latency_complete, assert_run_gone, plant_trace, processes_of_run,
};
use std::time::Duration;

#[test]
fn realtime_1khz_for_3_s_has_every_tick_once_and_percentiles_for_every_hop() {
    let mut g = Guard::new("rt");
    let id = g.run_id("rt");
    let out = g.dir.join("out");
    let out_s = out.to_string_lossy().into_owned();
    let j = g
        .run(
            "launcher",
            &[
                "run", "--run-id", &id, "--out", &out_s, "--pacing", "realtime", "--rate", "1000",
                "--json",
            ],
            Duration::from_secs(120),
        )
        .ok()
        .json();
    assert_eq!(j["pacing"], "realtime");
    assert_eq!(j["rate_hz"], 1000.0);
    assert_eq!(j["bit_identical_to_in_process"], serde_json::Value::Null);
    assert!(j["wall_s"].as_f64().unwrap() >= 2.9, "paced: {j}");

    // Every tick of the episode exactly once, in order.
    let ticks: Vec<u64> = plant_trace(&out).iter().map(|r| r.tick).collect();
    assert_eq!(ticks, (0..=3000).collect::<Vec<u64>>());
    assert_eq!(j["ticks"], 3001);
    assert_eq!(j["analyzer_samples"], 3001, "{j}");
    assert_eq!(j["sample_gaps"], 0, "{j}");
    assert!(j["late"].as_u64().is_some() && j["missed"].as_u64().is_some());
    assert_latency_complete(&j);
    // With the default 100 us clock spin each tick's integration runs in
    // the next deadline's spin window (a sleep that wakes later than the
    // window, under load, integrates after it opened but past the deadline).
    assert_eq!(j["plant_integration_us"]["count"], 3000, "{j}");
    let in_window = j["integrated_in_spin_window"].as_u64().expect("count");
    assert!(
        in_window >= 1500,
        "{in_window} of 3000 in the spin window: {j}"
    );

    // The HdrHistogram files and the plot.
    for hop in crate::pipeline_support::HOPS {
        let text = std::fs::read_to_string(out.join("latency").join(format!("{hop}.hgrm")))
            .expect("hgrm file");
        assert!(text.starts_with("       Value     Percentile TotalCount 1/(1-Percentile)"));
        assert!(text.contains("#[Max     ="), "{hop}");
    }
    let png = std::fs::read(out.join("latency.png")).expect("latency.png");
    assert!(png.starts_with(b"\x89PNG"));
    assert_run_gone(&id);
}

#[test]
fn overwriting_and_truncating_the_bundle_of_a_running_realtime_run_never_kills_a_process() {
    // `cp` over a Bundle in use writes in place (O_TRUNC, then new bytes);
    // `truncate -s 0` shrinks it. Each process maps its own sealed copy, so
    // the run goes on; were the file itself mapped, the next read of a
    // released page past the new end would be SIGBUS.
    use std::io::Write;
    let mut g = Guard::new("rt-cp");
    let p = g.prepare("rt-cp", &[]);
    let len = std::fs::metadata(&p.bundle).unwrap().len() as usize;
    let run = g.start_run(
        "rt-cp",
        &["--bundle", &p.bundle, "--pacing", "realtime", "--json"],
    );
    // Overwrite only once the plant, the controller and the analyzer each
    // map the Bundle (their sealed copy, `/memfd:bundle:<path>`, or the file
    // itself, as the old open did): before that a process would read the
    // overwritten file and refuse it, which tests the Bundle check, not a
    // Bundle that changes under its readers.
    wait_until_every_role_maps(&run.id, &p.bundle);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .truncate(true)
        .open(&p.bundle)
        .unwrap();
    f.write_all(&vec![0x5A; len / 2]).unwrap();
    f.sync_all().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    f.set_len(0).unwrap();
    let done = g.wait(run.index, Duration::from_secs(120));
    for needle in ["signal", "died", "panicked"] {
        assert!(
            !done.stderr.contains(needle),
            "a process {needle}:\n{}",
            done.stderr
        );
    }
    // Every reader holds its own immutable copy: the run carries on unaffected.
    assert_eq!(done.code, 0, "exit code {}:\n{}", done.code, done.stderr);
    let j = done.json();
    assert_eq!(j["ticks"], 3001, "{j}");
    assert_eq!(j["analyzer_samples"], 3001, "{j}");
    assert_run_gone(&run.id);
}

/// Wait (at most 60 s) until the plant, controller and analyzer of run `id`
/// each have a mapping whose name holds `bundle`.
fn wait_until_every_role_maps(id: &str, bundle: &str) {
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    let mapped = || -> Vec<String> {
        let mut roles: Vec<String> = processes_of_run(id)
            .into_iter()
            .filter_map(|pid| {
                // `refspread <role> --run-id ...`; the launcher is `refspread run`.
                let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
                let role = String::from_utf8_lossy(cmdline.split(|b| *b == 0).nth(1)?).into_owned();
                let maps = std::fs::read_to_string(format!("/proc/{pid}/maps")).ok()?;
                maps.contains(bundle).then_some(role)
            })
            .filter(|role| role != "run")
            .collect();
        roles.sort();
        roles
    };
    let want = ["analyzer", "controller", "plant"];
    while mapped() != want {
        assert!(
            std::time::Instant::now() < deadline,
            "after 60 s only {:?} map the Bundle",
            mapped()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}
