//! A realtime run keeps every tick and measures every hop.

use crate::pipeline_support::{Guard, assert_latency_complete, assert_run_gone, plant_trace};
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
    // The processes open the Bundle before the handshake; the episode lasts 3 s.
    std::thread::sleep(Duration::from_millis(1500));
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
    match done.code {
        0 => {
            let j = done.json();
            assert_eq!(j["ticks"], 3001, "{j}");
            assert_eq!(j["analyzer_samples"], 3001, "{j}");
        }
        2 => assert_eq!(
            done.stderr.trim().lines().count(),
            1,
            "one line: {}",
            done.stderr
        ),
        code => panic!("exit code {code}:\n{}", done.stderr),
    }
    assert_run_gone(&run.id);
}
