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
