//! The soak's report: `soak.json`, `soak.md` and `soak.png` in `--out`,
//! from the streamed trace counters, the RSS samples, the timer-only
//! baseline, and the plant's (`plant.json`: perturbations, overruns) and the
//! analyzer's (`summary.json`: final |e_R| per episode) files.

use super::{Outcome, PROCS};
use crate::error::CliError;
use hdrhistogram::Histogram;
use refspread::plot::{Figure, Marker, Scale, Series, Style, palette};
use serde_json::{Value, json};
use std::fmt::Write;
use std::path::Path;

fn read_json(path: &std::path::Path) -> Value {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null)
}

fn percentiles_us(h: &Histogram<u64>) -> Value {
    let us = |q: f64| {
        if h.is_empty() {
            Value::Null
        } else {
            json!(h.value_at_quantile(q) as f64 / 1e3)
        }
    };
    json!({
        "count": h.len(),
        "p50": us(0.5),
        "p90": us(0.9),
        "p99": us(0.99),
        "p999": us(0.999),
        "max": if h.is_empty() { Value::Null } else { json!(h.max() as f64 / 1e3) },
    })
}

fn frac(n: u64, d: u64) -> f64 {
    if d == 0 { 0.0 } else { n as f64 / d as f64 }
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// Warm-up excluded from the RSS growth: 10 s, or a tenth of a shorter run.
fn warmup_s(wall: f64) -> f64 {
    10f64.min(wall / 10.0)
}

/// Build soak.json; returns it.
pub fn soak_json(o: &Outcome) -> Value {
    let t = &o.tail;
    let plant = read_json(&o.out.join("plant.json"));
    let analyzer = read_json(&o.out.join("summary.json"));
    let threshold = o.args.converged_below;

    // Episodes: the plant's perturbation and the analyzer's final |e_R|.
    let perts = plant["perturbations"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    let science = analyzer["episodes"].as_array().cloned().unwrap_or_default();
    let completed = t.episodes_complete as usize;
    let mut list = vec![];
    let (mut converged, mut not_tracking) = (0u32, 0u32);
    for (i, s) in science.iter().enumerate().take(completed) {
        let p = perts.get(i).cloned().unwrap_or(Value::Null);
        let eps = num(&p["eps"]);
        let dir_norm = p["direction"].as_array().map_or(f64::NAN, |d| {
            d.iter().map(|v| num(v).powi(2)).sum::<f64>().sqrt()
        });
        let e0 = eps * dir_norm;
        let ef = num(&s["e_r_final"]);
        let conv = ef.is_finite() && ef < threshold;
        // The gains did not track: the error ended above the threshold and no
        // smaller than it started (a small perturbation ending at the error
        // floor of ~0.03 is not counted).
        let tracked = ef.is_finite() && ef < e0.max(threshold);
        converged += u32::from(conv);
        not_tracking += u32::from(!tracked);
        list.push(json!({
            "episode": i + 1,
            "eps": eps,
            "a": p["a"],
            "e_R_initial": e0,
            "e_R_final": ef,
            "converged": conv,
            "tracked": tracked,
        }));
    }

    let expected = u64::from(t.episodes_complete) * (t.ticks_per_episode + 1);
    let buckets: Vec<Value> = t
        .buckets
        .iter()
        .enumerate()
        .map(|(i, b)| {
            json!({
                "t_start_s": i as f64 * o.args.bucket.as_secs_f64(),
                "ticks": b.ticks,
                "late": b.late,
                "missed": b.missed,
                "round_trip_us": percentiles_us(&b.round_trip),
            })
        })
        .collect();

    let warm = warmup_s(o.wall_s);
    let mut rss = serde_json::Map::new();
    for (k, name) in PROCS.iter().enumerate() {
        let alive: Vec<(f64, u64)> = o
            .rss
            .iter()
            .filter(|s| s.kib[k] > 0)
            .map(|s| (s.t, s.kib[k]))
            .collect();
        let first = alive.iter().find(|(t, _)| *t >= warm).or(alive.first());
        let last = alive.last();
        rss.insert(
            (*name).to_owned(),
            json!({
                "first_after_warmup_kib": first.map(|f| f.1),
                "last_kib": last.map(|l| l.1),
                "growth_kib": match (first, last) {
                    (Some(f), Some(l)) => json!(l.1 as i64 - f.1 as i64),
                    _ => Value::Null,
                },
                "max_kib": alive.iter().map(|s| s.1).max(),
            }),
        );
    }

    let baseline = o.baseline.as_ref().map(|(f, wall)| {
        json!({
            "ticks": f.ticks,
            "late": f.late,
            "missed": f.missed,
            "late_fraction": f.late_fraction(),
            "missed_fraction": f.missed_fraction(),
            "wake_lateness_us": percentiles_us(&f.lateness_ns),
            "wall_s": wall,
        })
    });

    // The acceptance criteria, evaluated on this run.
    let growth = |p: &str| rss[p]["growth_kib"].as_i64();
    let under_1_mib: serde_json::Map<String, Value> = ["plant", "controller", "analyzer"]
        .iter()
        .map(|p| ((*p).to_owned(), json!(growth(p).map(|g| g < 1024))))
        .collect();
    let not_worse = |n: u64, key: &str| baseline.as_ref().map(|b| frac(n, t.rows) <= num(&b[key]));
    let checks = json!({
        "zero_lost": t.lost == 0 && t.duplicates == 0 && t.rows > 0,
        "late_not_worse_than_baseline": not_worse(t.late, "late_fraction"),
        "missed_not_worse_than_baseline": not_worse(t.missed, "missed_fraction"),
        "rss_growth_under_1_mib": under_1_mib,
    });
    json!({
        "run_id": o.run_id,
        "scenario": o.scenario,
        "system": o.system,
        "pacing": o.args.pacing.as_str(),
        "rate_hz": o.rate_hz,
        "seed": o.args.seed,
        "stress": o.args.stress,
        "stress_cpu": o.hog_cpu,
        "plant_cpu": o.plant_cpu,
        "checks": checks,
        "duration_s": o.args.duration.as_secs_f64(),
        "wall_s": o.wall_s,
        "interrupted": o.interrupted,
        "error": o.error,
        "episodes": {
            "planned": o.episodes_planned,
            "run": t.episodes_seen,
            "completed": t.episodes_complete,
            "plant_completed": plant["episodes_completed"],
            "analyzed": science.len(),
            "converged": converged,
            "not_tracking": not_tracking,
            "converged_below": threshold,
            "list": list,
        },
        "ticks": {
            "recorded": t.rows,
            "expected_in_completed_episodes": expected,
            "plant_samples": plant["samples"],
            "late": t.late,
            "missed": t.missed,
            "lost": t.lost,
            "duplicates": t.duplicates,
            "malformed": t.malformed,
            "fallback": t.fallback,
            "overruns": plant["overruns"],
            "late_fraction": frac(t.late, t.rows),
            "missed_fraction": frac(t.missed, t.rows),
        },
        "baseline": baseline,
        "round_trip_us": percentiles_us(&t.round_trip),
        "bucket_s": o.args.bucket.as_secs_f64(),
        "buckets": buckets,
        "rss": rss,
        "rss_warmup_s": warm,
        "rss_samples": o.rss.iter().map(|s| {
            let mut row = vec![json!(s.t)];
            row.extend(s.kib.iter().map(|k| json!(k)));
            Value::Array(row)
        }).collect::<Vec<_>>(),
        "rss_columns": ["t_s", "plant_kib", "controller_kib", "analyzer_kib", "launcher_kib"],
    })
}

fn f(v: &Value) -> String {
    match v.as_f64() {
        Some(x) if x.fract() == 0.0 && x.abs() < 1e15 => format!("{x:.0}"),
        Some(x) => format!("{x:.1}"),
        None => "-".to_owned(),
    }
}

/// soak.md from soak.json.
pub fn soak_md(j: &Value) -> String {
    let mut s = String::new();
    let ep = &j["episodes"];
    let tk = &j["ticks"];
    let _ = writeln!(
        s,
        "# refspread soak {}\n\n{} at {} Hz, seed {}, {}{} s planned, {:.1} s run{}{}\n",
        j["run_id"].as_str().unwrap_or(""),
        j["pacing"].as_str().unwrap_or(""),
        f(&j["rate_hz"]),
        j["seed"],
        if j["stress"].as_bool() == Some(true) {
            format!(
                "CPU hog on CPU {} (the plant's: {}), ",
                j["stress_cpu"], j["plant_cpu"]
            )
        } else {
            String::new()
        },
        f(&j["duration_s"]),
        num(&j["wall_s"]),
        if j["interrupted"].as_bool() == Some(true) {
            " (interrupted)"
        } else {
            ""
        },
        j["error"]
            .as_str()
            .map_or(String::new(), |e| format!("; stopped early: {e}"))
    );
    let _ = writeln!(
        s,
        "Episodes: {} run, {} completed, {} converged (final |e_R| < {}), {} did not track (final |e_R| >= max(initial, threshold)).\n",
        ep["run"], ep["completed"], ep["converged"], ep["converged_below"], ep["not_tracking"]
    );
    let c = &j["checks"];
    let yes = |v: &Value| match v.as_bool() {
        Some(true) => "yes",
        Some(false) => "**no**",
        None => "-",
    };
    let r = &c["rss_growth_under_1_mib"];
    let _ = writeln!(
        s,
        "Checks: zero lost ticks: {}; late fraction no worse than the timer-only loop: {}; missed: {}; RSS growth under 1 MiB: plant {}, controller {}, analyzer {}.\n",
        yes(&c["zero_lost"]),
        yes(&c["late_not_worse_than_baseline"]),
        yes(&c["missed_not_worse_than_baseline"]),
        yes(&r["plant"]),
        yes(&r["controller"]),
        yes(&r["analyzer"])
    );
    let _ = writeln!(
        s,
        "| ticks | recorded | late | missed | lost | duplicates | fallback | overruns |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    let _ = writeln!(
        s,
        "| pipeline | {} | {} ({:.4} %) | {} ({:.4} %) | {} | {} | {} | {} |",
        tk["recorded"],
        tk["late"],
        100.0 * num(&tk["late_fraction"]),
        tk["missed"],
        100.0 * num(&tk["missed_fraction"]),
        tk["lost"],
        tk["duplicates"],
        tk["fallback"],
        tk["overruns"]
    );
    match j["baseline"].as_object() {
        Some(b) => {
            let _ = writeln!(
                s,
                "| timer-only baseline | {} | {} ({:.4} %) | {} ({:.4} %) | - | - | - | - |\n",
                b["ticks"],
                b["late"],
                100.0 * num(&b["late_fraction"]),
                b["missed"],
                100.0 * num(&b["missed_fraction"])
            );
            let l = &b["wake_lateness_us"];
            let _ = writeln!(
                s,
                "Baseline wake-up lateness [us]: p50 {} p90 {} p99 {} p99.9 {} max {}\n",
                f(&l["p50"]),
                f(&l["p90"]),
                f(&l["p99"]),
                f(&l["p999"]),
                f(&l["max"])
            );
        }
        None => {
            let _ = writeln!(s, "| timer-only baseline | not run | | | | | | |\n");
        }
    }
    let rt = &j["round_trip_us"];
    let _ = writeln!(
        s,
        "Round trip [us] over the run: count {} p50 {} p90 {} p99 {} p99.9 {} max {}\n",
        rt["count"],
        f(&rt["p50"]),
        f(&rt["p90"]),
        f(&rt["p99"]),
        f(&rt["p999"]),
        f(&rt["max"])
    );
    let _ = writeln!(
        s,
        "## Round trip per {} s\n\n| t [s] | ticks | late | missed | p50 | p90 | p99 | p99.9 | max |\n|---|---|---|---|---|---|---|---|---|",
        f(&j["bucket_s"])
    );
    for b in j["buckets"].as_array().into_iter().flatten() {
        let r = &b["round_trip_us"];
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            f(&b["t_start_s"]),
            b["ticks"],
            b["late"],
            b["missed"],
            f(&r["p50"]),
            f(&r["p90"]),
            f(&r["p99"]),
            f(&r["p999"]),
            f(&r["max"])
        );
    }
    let _ = writeln!(
        s,
        "\n## RSS [KiB] (growth: last minus first sample after {:.1} s of warm-up)\n\n| process | first | last | growth | max |\n|---|---|---|---|---|",
        num(&j["rss_warmup_s"])
    );
    for p in PROCS {
        let r = &j["rss"][p];
        let _ = writeln!(
            s,
            "| {p} | {} | {} | {} | {} |",
            f(&r["first_after_warmup_kib"]),
            f(&r["last_kib"]),
            f(&r["growth_kib"]),
            f(&r["max_kib"])
        );
    }
    let _ = writeln!(s, "\n![latency and RSS over time](soak.png)");
    s
}

/// soak.png: round-trip percentiles per bucket and RSS over time.
pub fn soak_png(j: &Value, path: &std::path::Path) -> Result<(), refspread::plot::PlotError> {
    let title = format!(
        "refspread soak {}: {} at {} Hz{}",
        j["run_id"].as_str().unwrap_or(""),
        j["pacing"].as_str().unwrap_or(""),
        f(&j["rate_hz"]),
        if j["stress"].as_bool() == Some(true) {
            ", --stress"
        } else {
            ""
        }
    );
    let mut fig = Figure::new(&title, 2, 1).size(1000, 800);
    let bucket_s = num(&j["bucket_s"]);
    let wall = num(&j["wall_s"]);
    let lat = fig
        .panel_mut(0, 0)
        .title(format!("round trip per {} s bucket", f(&j["bucket_s"])))
        .x_label("t [min]")
        .y_label("round trip [us]")
        .y_scale(Scale::Log10);
    let buckets = j["buckets"].as_array().cloned().unwrap_or_default();
    for (i, key) in ["p50", "p90", "p99", "p999", "max"].iter().enumerate() {
        let pts: Vec<(f64, f64)> = buckets
            .iter()
            .map(|b| {
                let t0 = num(&b["t_start_s"]);
                (
                    (t0 + 0.5 * bucket_s.min(wall - t0).max(0.0)) / 60.0,
                    num(&b["round_trip_us"][*key]),
                )
            })
            .collect();
        lat.add(Series::new(
            *key,
            pts,
            Style::solid(palette(i)).width(2).marker(Marker::Circle),
        ));
    }
    let mem = fig
        .panel_mut(1, 0)
        .title("resident set size")
        .x_label("t [min]")
        .y_label("RSS [MiB]");
    let samples = j["rss_samples"].as_array().cloned().unwrap_or_default();
    for (k, name) in PROCS.iter().enumerate() {
        let pts: Vec<(f64, f64)> = samples
            .iter()
            .filter_map(|r| {
                let kib = r[k + 1].as_f64()?;
                (kib > 0.0).then(|| (num(&r[0]) / 60.0, kib / 1024.0))
            })
            .collect();
        mem.add(Series::new(*name, pts, Style::solid(palette(k)).width(2)));
    }
    fig.save_png(path)
}

/// Write the three files; returns soak.json.
pub fn write(o: &Outcome) -> Result<Value, CliError> {
    let j = soak_json(o);
    let write = |name: &str, text: String| {
        let p = o.out.join(name);
        std::fs::write(&p, text)
            .map_err(|e| CliError::internal(format!("cannot write {}: {e}", p.display())))
    };
    write(
        "soak.json",
        serde_json::to_string_pretty(&j).expect("plain data serializes") + "\n",
    )?;
    let md = soak_md(&j);
    write("soak.md", md)?;
    if let Err(e) = soak_png(&j, &o.out.join("soak.png")) {
        refspread::say!("soak: {e}");
    }
    Ok(j)
}

/// `--json`: the object a script needs, from soak.json (which has the rest,
/// at `report`). Tick counts are top-level numbers, as in `run --json`.
pub fn summary_json(j: &Value, out: &Path) -> Value {
    let tk = &j["ticks"];
    let ep = &j["episodes"];
    let per_process = |key: &str| -> Value {
        PROCS
            .iter()
            .map(|p| ((*p).to_owned(), j["rss"][p][key].clone()))
            .collect::<serde_json::Map<_, _>>()
            .into()
    };
    json!({
        "run_id": j["run_id"],
        "scenario": j["scenario"],
        "system": j["system"],
        "pacing": j["pacing"],
        "rate_hz": j["rate_hz"],
        "seed": j["seed"],
        "stress": j["stress"],
        "duration_s": j["duration_s"],
        "wall_s": j["wall_s"],
        "interrupted": j["interrupted"],
        "error": j["error"],
        "ticks": tk["recorded"],
        "lost": tk["lost"],
        "late": tk["late"],
        "missed": tk["missed"],
        "fallback": tk["fallback"],
        "overruns": tk["overruns"],
        "duplicates": tk["duplicates"],
        "late_fraction": tk["late_fraction"],
        "missed_fraction": tk["missed_fraction"],
        "episodes": {
            "planned": ep["planned"],
            "completed": ep["completed"],
            "converged": ep["converged"],
            "not_tracking": ep["not_tracking"],
        },
        "round_trip_us": j["round_trip_us"],
        "rss_growth_kib": per_process("growth_kib"),
        "max_rss_kib": per_process("max_kib"),
        "baseline": j["baseline"],
        "checks": j["checks"],
        "out": out.display().to_string(),
        "report": out.join("soak.json").display().to_string(),
    })
}

/// The text summary for stdout, from soak.json.
pub fn summary_text(j: &Value, out: &Path) -> String {
    let ep = &j["episodes"];
    let tk = &j["ticks"];
    let rt = &j["round_trip_us"];
    let mut s = format!(
        "soak {}: {} episode(s) completed of {} planned, {} converged, {} did not track; ticks {} late {} missed {} lost {}; round trip p50 {} p99 {} max {} us\n",
        j["run_id"].as_str().unwrap_or(""),
        ep["completed"],
        ep["planned"],
        ep["converged"],
        ep["not_tracking"],
        tk["recorded"],
        tk["late"],
        tk["missed"],
        tk["lost"],
        f(&rt["p50"]),
        f(&rt["p99"]),
        f(&rt["max"])
    );
    if let Some(b) = j["baseline"].as_object() {
        let _ = writeln!(
            s,
            "timer-only baseline: {} ticks, late {:.4} %, missed {:.4} % (pipeline: late {:.4} %, missed {:.4} %)",
            b["ticks"],
            100.0 * num(&b["late_fraction"]),
            100.0 * num(&b["missed_fraction"]),
            100.0 * num(&tk["late_fraction"]),
            100.0 * num(&tk["missed_fraction"])
        );
    }
    let growth = PROCS
        .iter()
        .map(|p| format!("{p} {}", f(&j["rss"][p]["growth_kib"])))
        .collect::<Vec<_>>()
        .join(", ");
    let _ = writeln!(s, "RSS growth [KiB]: {growth}");
    let _ = writeln!(s, "report: {}", out.join("soak.md").display());
    s
}
