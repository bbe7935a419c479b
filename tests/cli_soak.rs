//! `refspread soak`: short soaks write soak.json / soak.md / soak.png with
//! every key, lose no tick, count episodes consistently across the plant, the
//! analyzer and the report, print the report's figures as one JSON object
//! with `--json`, keep a run directory whose files do not depend on the
//! number of episodes, and leave nothing behind (also with `--stress` and
//! after Ctrl-C).

use crate::pipeline_support::{Guard, Launched, assert_run_gone, plant_trace};
use crate::util::{refspread, scenario_file, tripod_file};
use serde_json::Value;
use std::path::Path;
use std::time::{Duration, Instant};

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("file")).expect("JSON")
}

/// The files of a soak's run directory, the Bundle's hash left out: the
/// same set whatever the number of episodes (docs/soak.md, "The run
/// directory").
const RUN_DIRECTORY: [&str; 12] = [
    "bundle-*.rkyv",
    "controller.json",
    "latency/",
    "latency.png",
    "plant-trace.csv",
    "plant.json",
    "soak.json",
    "soak.md",
    "soak.png",
    "summary.json",
    "timing.csv",
    "trace.csv",
];

fn run_directory(out: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(out)
        .expect("run directory")
        .map(|e| {
            let e = e.unwrap();
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with("bundle-") && name.ends_with(".rkyv") {
                "bundle-*.rkyv".to_owned()
            } else if e.file_type().unwrap().is_dir() {
                format!("{name}/")
            } else {
                name
            }
        })
        .collect();
    names.sort();
    names
}

/// (episode, tick) of every row of the analyzer's `trace.csv`.
fn analyzer_trace_keys(out: &Path) -> Vec<(u32, u64)> {
    let text = std::fs::read_to_string(out.join("trace.csv")).expect("trace.csv");
    let mut lines = text.lines();
    let header = lines.next().expect("a header");
    assert!(header.starts_with("episode,tick,"), "{header}");
    let width = header.split(',').count();
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), width, "{l}");
            (f[0].parse().expect("episode"), f[1].parse().expect("tick"))
        })
        .collect()
}

/// The report's keys and the counts that must agree whatever the timing.
fn assert_consistent_report(out: &Path, episodes: u64) -> Value {
    // However many episodes ran: the same files, and one analyzer trace
    // holding the rows of every episode, each tick the plant published once.
    let mut want: Vec<String> = RUN_DIRECTORY.iter().map(|s| (*s).to_owned()).collect();
    want.sort();
    assert_eq!(run_directory(out), want);
    let plant_keys: Vec<(u32, u64)> = plant_trace(out)
        .iter()
        .map(|r| (r.episode, r.tick))
        .collect();
    assert_eq!(analyzer_trace_keys(out), plant_keys);

    let j = read_json(&out.join("soak.json"));
    for k in [
        "run_id",
        "pacing",
        "rate_hz",
        "seed",
        "stress",
        "duration_s",
        "wall_s",
        "episodes",
        "ticks",
        "baseline",
        "round_trip_us",
        "bucket_s",
        "buckets",
        "rss",
        "rss_samples",
        "checks",
    ] {
        assert!(j.get(k).is_some(), "soak.json lacks {k}: {j}");
    }
    let ep = &j["episodes"];
    assert_eq!(ep["planned"], episodes, "{ep}");
    assert_eq!(ep["run"], episodes, "{ep}");
    assert_eq!(ep["completed"], episodes, "{ep}");
    assert_eq!(ep["plant_completed"], episodes, "{ep}");
    assert_eq!(ep["analyzed"], episodes, "{ep}");
    let list = ep["list"].as_array().expect("episode list");
    assert_eq!(list.len() as u64, episodes);
    let converged = list.iter().filter(|e| e["converged"] == true).count() as u64;
    let not_tracking = list.iter().filter(|e| e["tracked"] == false).count() as u64;
    assert_eq!(ep["converged"], converged);
    assert_eq!(ep["not_tracking"], not_tracking);
    for e in list {
        let eps = e["eps"].as_f64().unwrap();
        assert!((0.05..=1.0).contains(&eps), "{e}");
    }

    let tk = &j["ticks"];
    let expected = episodes * 3001;
    assert_eq!(tk["recorded"], expected, "{tk}");
    assert_eq!(tk["expected_in_completed_episodes"], expected, "{tk}");
    assert_eq!(tk["plant_samples"], expected, "{tk}");
    assert_eq!(tk["lost"], 0, "{tk}");
    assert_eq!(j["checks"]["zero_lost"], true, "{}", j["checks"]);
    // The memory verdict follows from the measured growth.
    for p in ["plant", "controller", "analyzer"] {
        let growth = j["rss"][p]["growth_kib"].as_i64();
        assert_eq!(
            j["checks"]["rss_growth_under_1_mib"][p],
            serde_json::json!(growth.map(|g| g < 1024)),
            "{p}: {}",
            j["rss"]
        );
    }
    assert_eq!(tk["duplicates"], 0, "{tk}");
    assert_eq!(tk["malformed"], 0, "{tk}");
    // The plant's own counters agree with the trace's flags.
    let plant = read_json(&out.join("plant.json"));
    assert_eq!(tk["late"], plant["late"], "{tk} vs plant.json");
    assert_eq!(tk["missed"], plant["missed"], "{tk} vs plant.json");
    assert_eq!(
        plant["perturbations"].as_array().map(Vec::len),
        Some(episodes as usize)
    );
    // Every recorded tick lands in one bucket.
    let in_buckets: u64 = j["buckets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["ticks"].as_u64().unwrap())
        .sum();
    assert_eq!(in_buckets, expected);
    // One round trip per tick but the last of each episode, plus the ticks a
    // stalled round trip hid (coordinated-omission correction), minus missed.
    let rt = j["round_trip_us"]["count"].as_u64().unwrap();
    let missed = tk["missed"].as_u64().unwrap();
    assert!(rt + missed >= episodes * 3000, "{}", j["round_trip_us"]);
    for p in ["plant", "controller", "analyzer", "launcher"] {
        let r = &j["rss"][p];
        assert!(r["max_kib"].as_u64().unwrap() > 1000, "{p}: {r}");
        assert!(r["growth_kib"].is_i64(), "{p}: {r}");
    }
    assert!(!j["rss_samples"].as_array().unwrap().is_empty());

    let md = std::fs::read_to_string(out.join("soak.md")).expect("soak.md");
    for needle in [
        "# refspread soak",
        "| pipeline |",
        "| timer-only baseline |",
        "Checks: zero lost ticks: yes",
        "## Round trip per",
        "## RSS [KiB]",
        "| analyzer |",
        "soak.png",
    ] {
        assert!(md.contains(needle), "soak.md lacks {needle:?}:\n{md}");
    }
    let png = std::fs::read(out.join("soak.png")).expect("soak.png");
    assert!(png.starts_with(b"\x89PNG"));
    j
}

#[test]
fn a_short_soak_reports_every_tick_once_with_the_timer_baseline_next_to_it() {
    let mut g = Guard::new("soak");
    // 5 s: two episodes of 3.001 s, after a 5 s timer-only baseline.
    let Launched { id, out, index } = g.start_launcher(
        "soak",
        "soak",
        &[
            "--duration",
            "5s",
            "--rate",
            "1000",
            "--seed",
            "7",
            "--json",
        ],
    );
    let r = g.wait(index, Duration::from_secs(120)).ok();
    assert!(
        r.stderr.contains("soak: timer-only baseline"),
        "{}",
        r.stderr
    );
    let j = assert_consistent_report(&out, 2);
    // --json: one object on stdout with the report's figures.
    let s = r.json();
    assert_eq!(s["ticks"], 2 * 3001, "{s}");
    for (key, report) in [
        ("ticks", &j["ticks"]["recorded"]),
        ("lost", &j["ticks"]["lost"]),
        ("late", &j["ticks"]["late"]),
        ("missed", &j["ticks"]["missed"]),
        ("interrupted", &j["interrupted"]),
        ("baseline", &j["baseline"]),
        (
            "episodes",
            &serde_json::json!({
                "planned": 2,
                "completed": 2,
                "converged": j["episodes"]["converged"],
                "not_tracking": j["episodes"]["not_tracking"],
            }),
        ),
    ] {
        assert_eq!(&s[key], report, "--json {key} vs soak.json");
    }
    assert_eq!(s["interrupted"], false);
    assert_eq!(s["baseline"]["ticks"], 5000, "{s}");
    for q in ["p50", "p99", "max"] {
        assert_eq!(s["round_trip_us"][q], j["round_trip_us"][q], "{q}");
    }
    let rt = |q: &str| s["round_trip_us"][q].as_f64().unwrap();
    assert!(
        0.0 < rt("p50") && rt("p50") <= rt("p99") && rt("p99") <= rt("max"),
        "{s}"
    );
    for p in ["plant", "controller", "analyzer", "launcher"] {
        assert_eq!(s["rss_growth_kib"][p], j["rss"][p]["growth_kib"], "{p}");
    }
    assert_eq!(
        s["report"].as_str().map(std::path::PathBuf::from),
        Some(out.join("soak.json"))
    );
    let j = assert_consistent_report(&out, 2);
    assert_eq!(j["seed"], 7);
    assert_eq!(j["stress"], false);
    assert_eq!(j["pacing"], "realtime");
    let b = &j["baseline"];
    assert_eq!(b["ticks"], 5000, "{b}");
    for k in ["late", "missed", "late_fraction", "missed_fraction"] {
        assert!(b[k].is_number(), "{k}: {b}");
    }
    // The verdicts against the baseline follow from the two fractions.
    for (k, frac) in [
        ("late_not_worse_than_baseline", "late_fraction"),
        ("missed_not_worse_than_baseline", "missed_fraction"),
    ] {
        let pipeline = j["ticks"][frac].as_f64().unwrap();
        let baseline = b[frac].as_f64().unwrap();
        assert_eq!(
            j["checks"][k],
            serde_json::json!(pipeline <= baseline),
            "{k}: {}",
            j["checks"]
        );
    }
    // The two episodes started from different perturbations.
    let list = j["episodes"]["list"].as_array().unwrap();
    assert_ne!(list[0]["eps"], list[1]["eps"]);
    // The trace the report streamed has every tick once.
    let ticks: Vec<(u32, u64)> = plant_trace(&out)
        .iter()
        .map(|r| (r.episode, r.tick))
        .collect();
    let want: Vec<(u32, u64)> = (1..=2)
        .flat_map(|e| (0..=3000).map(move |t| (e, t)))
        .collect();
    assert_eq!(ticks, want);
    assert_run_gone(&id);
}

#[test]
fn a_lockstep_soak_computes_what_the_in_process_run_of_each_episode_computes() {
    let mut g = Guard::new("soak-lockstep");
    let Launched { id, out, index } = g.start_launcher(
        "soak",
        "soak-lockstep",
        &["--pacing", "lockstep", "--duration", "5s", "--seed", "11"],
    );
    g.wait(index, Duration::from_secs(120)).ok();
    let j = assert_consistent_report(&out, 2);
    assert_eq!(j["pacing"], "lockstep");
    // Each episode's perturbation, as the plant drew it, becomes a scenario
    // file; `simulate --control sampled --loop closed` runs it in process.
    let plant = read_json(&out.join("plant.json"));
    let perturbations = plant["perturbations"].as_array().expect("perturbations");
    let list = j["episodes"]["list"].as_array().unwrap();
    assert_eq!(perturbations.len(), list.len());
    for (i, (p, e)) in perturbations.iter().zip(list).enumerate() {
        assert_eq!(p["eps"], e["eps"], "episode {}", i + 1);
        let direction = format!("direction = {}", p["direction"]);
        let eps = format!("eps = {}", p["eps"]);
        let file = scenario_file(
            &g.dir,
            &format!("episode-{}", i + 1),
            &[("direction =", &direction), ("eps =", &eps)],
        );
        let in_process = sampled_closed_loop_e_r_at_3s(&file);
        let soaked = e["e_R_final"].as_f64().unwrap();
        assert!(
            (soaked - in_process).abs() <= 1e-12 * in_process,
            "episode {}: |e_R|(tf) soak {soaked}, in process {in_process}",
            i + 1
        );
    }
    assert_run_gone(&id);
}

#[test]
fn a_lockstep_tripod_soak_draws_the_tripods_perturbations_and_computes_its_in_process_run() {
    let mut g = Guard::new("soak-tripod");
    // 3 s: one tripod episode of 3.001 s.
    let Launched { id, out, index } = g.start_launcher(
        "soak",
        "soak-tripod",
        &[
            "--scenario",
            "tripod",
            "--case",
            "tcase2",
            "--pacing",
            "lockstep",
            "--duration",
            "3s",
            "--seed",
            "5",
            "--json",
        ],
    );
    let s = g.wait(index, Duration::from_secs(120)).ok().json();
    assert_eq!(s["system"], "tripod", "{s}");
    assert_eq!(s["scenario"], "tripod", "{s}");
    let j = assert_consistent_report(&out, 1);
    assert_eq!(j["system"], "tripod");
    // The plant drew a blend a d_1 + (1 - a) d_2 of the tripod's seeded
    // directions, tcase1 and tcase3 of TRIPOD.md (14 states).
    let plant = read_json(&out.join("plant.json"));
    let p = &plant["perturbations"][0];
    let a = p["a"].as_f64().expect("a");
    let tcase1 = [0., 0., 0., 0., 0., 0.2, 0., 0., 0., 0., 0., 0., 0., 0.];
    let tcase3 = [
        0.1, 0.05, 0.2, 0.1, 0.15, -0.1, 0., 0.05, 0.02, 0.1, 0.1, 0.1, 0.05, 0.,
    ];
    let d: Vec<f64> = p["direction"]
        .as_array()
        .expect("direction")
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(d.len(), 14, "{p}");
    for (i, di) in d.iter().enumerate() {
        let want = a * tcase1[i] + (1.0 - a) * tcase3[i];
        assert!((di - want).abs() < 1e-15, "direction[{i}] {di} vs {want}");
    }
    // That episode, as a scenario file run in process with sampled closed-loop
    // control, ends with the |e_R| the soak's analyzer reported.
    let file = tripod_file(
        &g.dir,
        "episode-1",
        &[
            ("direction =", &format!("direction = {}", p["direction"])),
            ("eps =", &format!("eps = {}", p["eps"])),
        ],
    );
    let in_process = sampled_closed_loop_e_r_at_3s(&file);
    let e = &j["episodes"]["list"][0];
    let soaked = e["e_R_final"].as_f64().unwrap();
    assert!(
        (soaked - in_process).abs() <= 1e-12 * in_process,
        "|e_R|(tf) soak {soaked}, in process {in_process}"
    );
    assert!(soaked < e["e_R_initial"].as_f64().unwrap(), "{e}");
    assert_run_gone(&id);
}

#[test]
fn a_soak_under_stress_still_reports_and_stops_its_cpu_hog() {
    let mut g = Guard::new("soak-stress");
    let Launched { id, out, index: i } =
        g.start_launcher("soak", "soak-stress", &["--duration", "3s", "--stress"]);
    let pid = g.pid(i);
    let r = g.wait(i, Duration::from_secs(120)).ok();
    assert!(
        r.stdout.contains("1 episode(s) completed of 1 planned"),
        "{}",
        r.stdout
    );
    assert!(r.stdout.contains("timer-only baseline: "), "{}", r.stdout);
    let j = assert_consistent_report(&out, 1);
    assert_eq!(j["stress"], true);
    assert_eq!(
        j["stress_cpu"], j["plant_cpu"],
        "the hog shares the plant's CPU"
    );
    assert!(
        std::fs::read_to_string(out.join("soak.md"))
            .unwrap()
            .contains("CPU hog")
    );
    // The launcher (and with it the hog thread) is gone.
    assert!(
        !Path::new(&format!("/proc/{pid}")).exists() || {
            let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
            s.contains(") Z")
        }
    );
    assert_run_gone(&id);
}

#[test]
fn ctrl_c_stops_a_soak_cleanly_and_still_writes_the_report() {
    let mut g = Guard::new("soak-int");
    let Launched { id, out, index: i } = g.start_launcher(
        "soak",
        "soak-int",
        &["--duration", "1h", "--no-timer-baseline", "--json"],
    );
    // Wait for the first episode's rows (written at its end, ~4 s in).
    let deadline = Instant::now() + Duration::from_secs(60);
    while std::fs::metadata(out.join("plant-trace.csv")).map_or(0, |m| m.len()) < 100_000 {
        assert!(Instant::now() < deadline, "no trace after 60 s");
        std::thread::sleep(Duration::from_millis(100));
    }
    // SAFETY: kill has no memory effects; the pid is our child.
    unsafe { libc::kill(g.pid(i), libc::SIGINT) };
    let r = g.wait(i, Duration::from_secs(30));
    assert_eq!(r.code, 130, "stdout:\n{}\nstderr:\n{}", r.stdout, r.stderr);
    assert!(r.stderr.contains("interrupted"), "{}", r.stderr);
    let j = read_json(&out.join("soak.json"));
    assert_eq!(j["interrupted"], true);
    // --json still prints its one object, saying so.
    let s = r.json();
    assert_eq!(s["interrupted"], true, "{s}");
    assert_eq!(s["ticks"], j["ticks"]["recorded"], "{s}");
    assert_eq!(j["episodes"]["planned"], 1200);
    let done = j["episodes"]["completed"].as_u64().unwrap();
    assert!(done >= 1, "{}", j["episodes"]);
    assert_eq!(j["ticks"]["lost"], 0, "{}", j["ticks"]);
    assert!(out.join("soak.md").exists() && out.join("soak.png").exists());
    assert_run_gone(&id);
}

#[test]
fn a_bad_duration_is_refused_in_one_line() {
    let mut g = Guard::new("soak-bad");
    let r = g.run(
        "soak",
        &["soak", "--duration", "10 parsecs"],
        Duration::from_secs(30),
    );
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert_eq!(r.stderr.trim().lines().count(), 1, "{}", r.stderr);
    assert!(r.stderr.contains("--duration"), "{}", r.stderr);
}

/// `|e_R|(3 s)` of `simulate --scenario FILE --control sampled --loop closed`:
/// what a soak episode of that scenario file must end with.
fn sampled_closed_loop_e_r_at_3s(file: &str) -> f64 {
    let sim = refspread(&[
        "simulate",
        "--scenario",
        file,
        "--control",
        "sampled",
        "--loop",
        "closed",
        "--times",
        "3.0",
        "--json",
    ])
    .ok()
    .json();
    sim["samples"][0]["e_R_norm"].as_f64().unwrap()
}
