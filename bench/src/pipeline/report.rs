//! What `refspread run` reports: the plant's and the analyzer's files read
//! back, the lockstep comparison with the in-process runner, the latency
//! table and the science summary (text or one JSON object).

use crate::error::CliError;
use crate::inprocess::{Conditions, InProcess};
use refspread::bundle::LoadedBundle;
use refspread::sim::SimOptions;
use refspread::system::{Setup, System};
use refspread_plant::shell::Timing;
use serde_json::{Value, json};
use std::path::Path;

fn read_json(path: &Path) -> Result<Value, CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::internal(format!("cannot read {}: {e}", path.display())))?;
    serde_json::from_str(&text)
        .map_err(|e| CliError::internal(format!("{} is not JSON: {e}", path.display())))
}

/// The science digests of the plant's trace, per episode, and how often
/// each (episode, tick) occurs.
pub struct PlantTrace {
    /// Digests per episode, in file order.
    pub digests: Vec<Vec<u64>>,
    /// Ticks per episode, in file order.
    pub ticks: Vec<Vec<u64>>,
}

/// Read `plant-trace.csv`.
pub fn read_plant_trace(path: &Path) -> Result<PlantTrace, CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::internal(format!("cannot read {}: {e}", path.display())))?;
    let bad =
        |line: usize| CliError::internal(format!("{}: line {line} is malformed", path.display()));
    let mut t = PlantTrace {
        digests: vec![],
        ticks: vec![],
    };
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() < 10 {
            return Err(bad(i + 1));
        }
        let ep: usize = f[0].parse().map_err(|_| bad(i + 1))?;
        let tick: u64 = f[1].parse().map_err(|_| bad(i + 1))?;
        let digest = u64::from_str_radix(f[9], 16).map_err(|_| bad(i + 1))?;
        if ep == 0 {
            return Err(bad(i + 1));
        }
        while t.digests.len() < ep {
            t.digests.push(vec![]);
            t.ticks.push(vec![]);
        }
        t.digests[ep - 1].push(digest);
        t.ticks[ep - 1].push(tick);
    }
    Ok(t)
}

/// Ticks missing from the plant's trace, and ticks that occur more than
/// once: every episode in the trace (and every episode the plant completed)
/// must hold ticks `0..=ticks_per_episode` exactly once (a partial last
/// episode: `0..=` its last tick).
pub fn lost_ticks(trace: &PlantTrace, ticks_per_episode: u64, completed: usize) -> (u64, u64) {
    let (mut lost, mut dup) = (0, 0);
    let episodes = trace.ticks.len().max(completed);
    for ep in 0..episodes {
        let ticks = trace.ticks.get(ep).map(Vec::as_slice).unwrap_or(&[]);
        let complete = ep < completed;
        let top = if complete {
            ticks_per_episode
        } else {
            ticks.iter().copied().max().unwrap_or(0)
        };
        let mut seen = vec![0u32; top as usize + 1];
        for &t in ticks {
            match seen.get_mut(t as usize) {
                Some(n) => *n += 1,
                None => dup += 1,
            }
        }
        lost += seen.iter().filter(|&&n| n == 0).count() as u64;
        dup += seen
            .iter()
            .map(|&n| n.saturating_sub(1) as u64)
            .sum::<u64>();
    }
    (lost, dup)
}

/// Add the reliability keys to the `run --json` object: `lost` and
/// `duplicate_ticks` (from the plant's trace: must be 0), `rejected`
/// (malformed, duplicate or out-of-order messages refused, per receiver),
/// `faults` (the plant's) and `restarts` (the launcher's).
pub fn add_reliability(
    j: &mut Value,
    files: &RunFiles,
    trace: &PlantTrace,
    restarts: &[super::spawn::Restarted],
) {
    let p = &files.plant;
    let (lost, dup) = lost_ticks(
        trace,
        p["ticks_per_episode"].as_u64().unwrap_or(0),
        p["episodes_completed"].as_u64().unwrap_or(0) as usize,
    );
    let count =
        |role: refspread::transport::Role| restarts.iter().filter(|r| r.role == role).count();
    let o = j.as_object_mut().expect("run_json is an object");
    o.insert("lost".into(), json!(lost));
    o.insert("duplicate_ticks".into(), json!(dup));
    o.insert(
        "rejected".into(),
        json!({
            "plant": p["rejected"],
            "controller": files.controller["rejected"],
            "analyzer": files.analyzer["counters"]["rejected"],
        }),
    );
    o.insert(
        "controller_sample_gaps".into(),
        files.controller["sample_gaps"].clone(),
    );
    o.insert("faults".into(), p["faults"].clone());
    o.insert(
        "restarts".into(),
        json!({
            "controller": count(refspread::transport::Role::Controller),
            "analyzer": count(refspread::transport::Role::Analyzer),
        }),
    );
}

/// Compare every episode of the plant's trace with an in-process direct run
/// under the same timing (episode e draws the schedule of episode e).
pub fn compare_with_in_process<
    Y,
    const NQ: usize,
    const NX: usize,
    const NC: usize,
    const NU: usize,
>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
    bundle: &LoadedBundle<NX, NU>,
    trace: &PlantTrace,
    timing: &Timing<NU>,
) -> Result<bool, CliError>
where
    Y: System<NQ, NX, NC, NU>,
{
    let runner = InProcess {
        setup,
        bundle,
        sim: SimOptions::default(),
        strategy: setup.control().unspecified,
    };
    let (direction, eps) = setup.perturbation();
    let x0 = setup.initial_state(eps, &direction);
    let conditions = Conditions {
        actuation: timing.actuation,
        schedule: timing.schedule.clone(),
    };
    // Without random draws every episode is the same run: compute it once.
    let once = conditions
        .schedule
        .is_zero()
        .then(|| runner.run_direct_under(x0, &conditions, 1).digests());
    Ok(!trace.digests.is_empty()
        && trace.digests.iter().enumerate().all(|(e, d)| match &once {
            Some(reference) => d == reference,
            None => {
                *d == runner
                    .run_direct_under(x0, &conditions, e as u32 + 1)
                    .digests()
            }
        }))
}

/// Everything one run produced.
pub struct RunFiles {
    /// `plant.json`.
    pub plant: Value,
    /// `summary.json`.
    pub analyzer: Value,
    /// `controller.json`.
    pub controller: Value,
}

/// Read the plant's and the analyzer's reports.
pub fn read_run_files(out: &Path) -> Result<RunFiles, CliError> {
    Ok(RunFiles {
        plant: read_json(&out.join("plant.json"))?,
        analyzer: read_json(&out.join("summary.json"))?,
        // A controller killed and not restarted wrote none.
        controller: read_json(&out.join("controller.json")).unwrap_or(Value::Null),
    })
}

fn pick(v: &Value, keys: &[&str]) -> Value {
    let mut o = serde_json::Map::new();
    for k in keys {
        o.insert((*k).to_owned(), v.get(*k).cloned().unwrap_or(Value::Null));
    }
    Value::Object(o)
}

/// What the reports say about the scenario of a run.
pub struct ScenarioSummary {
    /// Its name.
    pub name: String,
    /// The registered system it is a scenario of.
    pub system: &'static str,
    /// Its hash.
    pub hash: u64,
    /// The perturbation direction (the system's state order).
    pub direction: Vec<f64>,
    /// The perturbation size.
    pub eps: f64,
}

impl ScenarioSummary {
    /// The summary of the scenario of system `Y` that the Bundle was built from.
    pub fn of<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        s: &Y::Scenario,
        bundle: &LoadedBundle<NX, NU>,
    ) -> Self
    where
        Y: System<NQ, NX, NC, NU>,
    {
        let (direction, eps) = Y::perturbation(s);
        let json: Value = serde_json::from_str(bundle.scenario_json()).unwrap_or(Value::Null);
        ScenarioSummary {
            name: json["name"].as_str().unwrap_or("?").to_owned(),
            system: Y::ID.name(),
            hash: Y::hash64(s),
            direction: direction.to_vec(),
            eps,
        }
    }
}

/// The `run --json` object.
pub fn run_json(
    files: &RunFiles,
    out: &Path,
    bit_identical: Option<bool>,
    scenario: &ScenarioSummary,
    run_id: &str,
) -> Value {
    let p = &files.plant;
    let a = &files.analyzer;
    let last = a
        .get("episodes")
        .and_then(|e| e.as_array())
        .and_then(|e| e.last())
        .cloned()
        .unwrap_or(Value::Null);
    let latency: serde_json::Map<String, Value> = a
        .get("latency_us")
        .and_then(|l| l.as_object())
        .map(|l| {
            l.iter()
                .map(|(k, v)| {
                    (
                        k.clone(),
                        pick(v, &["p50", "p90", "p99", "p999", "max", "count"]),
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    let counters = a.get("counters").cloned().unwrap_or(Value::Null);
    // The tick loops' CPU (`LoopCpu`), the window `refspread latency` divides
    // by; set after the `json!` below, which is at serde_json's recursion limit.
    let loop_cpu_s = json!({
        "plant": p["loop_cpu_s"],
        "controller": files.controller["loop_cpu_s"],
        "analyzer": a["loop_cpu_s"],
    });
    let mut j = json!({
        "run_id": run_id,
        "scenario": scenario.name,
        "system": scenario.system,
        "scenario_hash": format!("{:016x}", scenario.hash),
        "perturbation": { "direction": scenario.direction, "eps": scenario.eps },
        "pacing": p["pacing"],
        "rate_hz": p["rate_hz"],
        "episodes": p["episodes_completed"],
        "ticks": p["samples"],
        "late": p["late"],
        "missed": p["missed"],
        "held": p["held"],
        "fallback": p["fallback"],
        "controller": p["controller"],
        "apply_at": p["apply_at"],
        "inject": p["inject"],
        "lost_commands": p["lost_commands"],
        "saturated": p["saturated"],
        "stale_commands": p["stale_commands"],
        "overruns": p["overruns"],
        "flow_waits": p["flow_waits"],
        "wall_s": p["wall_s"],
        "sample_gaps": counters["sample_gaps"],
        "command_gaps": counters["command_gaps"],
        "analyzer_samples": a["samples"],
        "latency_us": latency,
        "plant_round_trip_us": pick(&p["round_trip_us"], &["p50", "p90", "p99", "p999", "max", "count"]),
        "plant_wake_lateness_us": pick(&p["wake_lateness_us"], &["p50", "p90", "p99", "p999", "max", "count"]),
        "e_R_final": last["e_r_final"],
        "e_R_at": last["e_r_at"],
        "pred_err_at": last["prediction_error_at"],
        "pred_err_max_after_impact": last["prediction_error_max_after_impact"],
        "peak_ratio_euclid_over_rs": last["peak_ratio_euclid_over_rs"],
        "final_impact_times": last["final_impact_times"],
        "bit_identical_to_in_process": bit_identical,
        "cpu_s": {
            "plant": p["cpu_s"],
            "controller": files.controller["cpu_s"],
            "analyzer": a["cpu_s"],
        },
        "max_rss_kib": {
            "plant": p["max_rss_kib"],
            "controller": files.controller["max_rss_kib"],
            "analyzer": a["max_rss_kib"],
        },
        "allocations_per_tick": {
            "plant": p["allocations_per_tick"],
            "controller": files.controller["allocations_per_tick"],
            "analyzer": a["allocations_per_tick"],
        },
        "out": out.display().to_string(),
    });
    j["loop_cpu_s"] = loop_cpu_s;
    // The plant's integrations (realtime: inside the spin window?), also past that limit.
    j["plant_integration_us"] = pick(
        &p["integration_us"],
        &["p50", "p90", "p99", "p999", "max", "count"],
    );
    j["integrated_in_spin_window"] = p["integrated_in_spin_window"].clone();
    j
}

fn num(v: &Value) -> String {
    match v.as_f64() {
        Some(x) if x != 0.0 && (x.abs() < 1e-3 || x.abs() >= 1e5) => format!("{x:.4e}"),
        Some(x) => format!("{x:.4}"),
        None => "n/a".into(),
    }
}

/// The human-readable report.
pub fn run_text(j: &Value) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "refspread run {}: scenario {} (eps {}), {} at {} Hz, {} episode(s), {} samples in {} s\n",
        j["run_id"].as_str().unwrap_or("?"),
        j["scenario"].as_str().unwrap_or("?"),
        j["perturbation"]["eps"],
        j["pacing"].as_str().unwrap_or("?"),
        j["rate_hz"],
        j["episodes"],
        j["ticks"],
        num(&j["wall_s"]),
    ));
    s.push_str(&format!(
        "ticks: lost {}, late {} (> 0.2 period), missed {} (> 1 period, last command held), fallback {} (feedforward only), overruns {}, analyzer gaps {}/{} (samples/commands)\n",
        j["lost"], j["late"], j["missed"], j["fallback"], j["overruns"], j["sample_gaps"], j["command_gaps"]
    ));
    s.push_str(&format!(
        "timing: controller {}, commands act at {}{}; commands lost (--loss) {}, stale {}, saturated ticks {}\n",
        j["controller"].as_str().unwrap_or("?"),
        j["apply_at"].as_str().unwrap_or("?"),
        j["inject"].as_str().map_or(String::new(), |d| format!(" + injected {d}")),
        j["lost_commands"],
        j["stale_commands"],
        j["saturated"]
    ));
    let restarts = |r: &str| j["restarts"][r].as_u64().unwrap_or(0);
    if restarts("controller") + restarts("analyzer") > 0
        || j["faults"].as_array().is_some_and(|f| !f.is_empty())
    {
        s.push_str(&format!(
            "faults: {} (restarts: controller {}, analyzer {})\n",
            j["faults"]
                .as_array()
                .map(|f| f
                    .iter()
                    .map(|x| format!(
                        "{} at episode {} tick {}",
                        x["event"].as_str().unwrap_or("?"),
                        x["episode"],
                        x["tick"]
                    ))
                    .collect::<Vec<_>>()
                    .join("; "))
                .unwrap_or_default(),
            restarts("controller"),
            restarts("analyzer")
        ));
    }
    s.push('\n');
    s.push_str(&format!(
        "{:<22} {:>8} {:>10} {:>10} {:>10} {:>10} {:>10}\n",
        "latency [us]", "count", "p50", "p90", "p99", "p99.9", "max"
    ));
    let row = |name: &str, v: &Value| {
        format!(
            "{name:<22} {:>8} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>10.1}\n",
            v["count"].as_u64().unwrap_or(0),
            v["p50"].as_f64().unwrap_or(f64::NAN),
            v["p90"].as_f64().unwrap_or(f64::NAN),
            v["p99"].as_f64().unwrap_or(f64::NAN),
            v["p999"].as_f64().unwrap_or(f64::NAN),
            v["max"].as_f64().unwrap_or(f64::NAN),
        )
    };
    for hop in [
        "plant_to_controller",
        "controller_compute",
        "controller_to_plant",
        "round_trip",
        "analyzer_lag",
    ] {
        s.push_str(&row(hop, &j["latency_us"][hop]));
    }
    if j["pacing"] == "realtime" {
        s.push_str(&row("plant_wake_lateness", &j["plant_wake_lateness_us"]));
        s.push_str(&row("plant_integration", &j["plant_integration_us"]));
    }
    let at = |v: &Value| {
        v.as_object()
            .map(|m| {
                m.iter()
                    .map(|(t, x)| format!("{t} s: {}", num(x)))
                    .collect::<Vec<_>>()
                    .join(", ")
            })
            .unwrap_or_else(|| "n/a".into())
    };
    s.push_str("\nscience (last episode):\n");
    s.push_str(&format!(
        "  |e_R| (mode-matched tracking error): final {}; {}\n",
        num(&j["e_R_final"]),
        at(&j["e_R_at"])
    ));
    s.push_str(&format!(
        "  |e_R - eps z| (prediction error of the local model): {}; max after the impact {}\n",
        at(&j["pred_err_at"]),
        num(&j["pred_err_max_after_impact"])
    ));
    s.push_str(&format!(
        "  peak ratio max|e_C| / max|e_R| (Euclidean over RS error): {}\n",
        num(&j["peak_ratio_euclid_over_rs"])
    ));
    s.push_str(&format!(
        "  final impact of each nominal event at t = {} s\n",
        j["final_impact_times"]
    ));
    s.push_str(&format!(
        "  bit-identical to the in-process run: {}\n",
        match j["bit_identical_to_in_process"].as_bool() {
            Some(true) => "yes",
            Some(false) => "NO",
            None => "not checked (realtime)",
        }
    ));
    s.push_str(&format!(
        "CPU [s]: plant {}, controller {}, analyzer {}\n",
        num(&j["cpu_s"]["plant"]),
        num(&j["cpu_s"]["controller"]),
        num(&j["cpu_s"]["analyzer"])
    ));
    s.push_str(&format!("files: {}\n", j["out"].as_str().unwrap_or("?")));
    s
}
