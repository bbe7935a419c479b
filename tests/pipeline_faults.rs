//! Process faults (issue 7, part 1): real processes killed with SIGKILL
//! mid-run. A dead controller is noticed within a few periods and the plant
//! runs on the extended feedforward (flag FALLBACK) until a restarted
//! controller resumes closed-loop control; a dead analyzer leaves the plant
//! and the controller alone; a dead plant makes the controller and the
//! analyzer flush their reports and exit; nothing needs cleaning by hand.
//!
//! Bounds on noticing times are generous (a loaded 2-vCPU VM); the measured
//! times are in docs/reliability.md.

use crate::pipeline_support::{
    Guard, Launched, TraceRow, assert_run_gone, bundle_in, in_process_digests, plant_trace,
    processes_of_run,
};
use refspread::wire::flags;
use serde_json::Value;
use std::path::Path;
use std::time::{Duration, Instant};

/// `CLOCK_MONOTONIC` now, as the processes stamp their messages.
fn monotonic_ns() -> u64 {
    refspread::wire::monotonic_ns()
}

/// The pid of run `id`'s `role` process started by the launcher under test
/// (waiting until it exists and the plant has started ticking).
fn role_pid(id: &str, role: &str, out: &Path) -> i32 {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        assert!(Instant::now() < deadline, "the run did not start");
        let found = processes_of_run(id).into_iter().find(|p| {
            std::fs::read(format!("/proc/{p}/cmdline"))
                .map(|c| {
                    c.starts_with(crate::pipeline_support::EXE.as_bytes())
                        && String::from_utf8_lossy(&c).contains(&format!("\0{role}\0"))
                })
                .unwrap_or(false)
        });
        if let (Some(p), true) = (found, out.join("plant-trace.csv").exists()) {
            return p;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// How soon a killed controller must be noticed. The plant checks the
/// controller's liveness while it waits for a command, every period for the
/// first 100 ms of a wait (`plant/src/shell/pacing.rs`), so it notices a
/// death within a period or two on an idle machine; a plant that noticed only
/// through a long liveness poll or the silence timeout would take a second or
/// more. The bound separates the two mechanisms; it is not a latency target
/// (a machine under load 8-10 delayed the notice to 52 ms once, against a
/// former 50 ms bound). The notice latency is the launcher's fault report's
/// `at_ns`, measured in docs/reliability.md (0.8-3.3 ms idle).
const NOTICED_WITHIN_MS: f64 = 500.0;

/// `refspread run extra...`, and its `role` SIGKILLed `after` it appeared:
/// the run and when the kill was sent (`CLOCK_MONOTONIC` ns).
fn start_and_kill(
    g: &mut Guard,
    tag: &str,
    extra: &[&str],
    role: &str,
    after: Duration,
) -> (Launched, u64) {
    let run = g.start_run(tag, extra);
    let pid = role_pid(&run.id, role, &run.out);
    std::thread::sleep(after);
    let killed = kill9(pid);
    (run, killed)
}

fn kill9(pid: i32) -> u64 {
    let at = monotonic_ns();
    // SAFETY: kill has no memory effects.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    at
}

/// The first step in which any command of episode 1 came into force, from
/// the run's `timing.csv` (column `due_tick`; `u64::MAX` if none did).
fn first_due_tick(out: &Path) -> u64 {
    let text = std::fs::read_to_string(out.join("timing.csv")).expect("timing.csv");
    text.lines()
        .skip(1)
        .filter(|l| l.starts_with("1,"))
        .filter_map(|l| l.split(',').nth(4)?.parse::<u64>().ok())
        .min()
        .unwrap_or(u64::MAX)
}

/// Assert that the steps that ran on feedforward alone (FALLBACK) are those
/// of `(t0, t1]` (by sample tick: a sample's flags are its step's), plus
/// at most a prefix of the run with no command in force yet: its commands
/// missed their deadline (MISSED, tick 0 on a loaded machine), or a realtime
/// plant measured the first command's latency above a period, so that it
/// came into force in a later step (`timing.csv`'s due_tick). Returns the
/// length of that prefix.
fn assert_fallback_between(r: &[TraceRow], out: &Path, t0: u64, t1: u64) -> u64 {
    let first_due = first_due_tick(out);
    let prefix = r
        .iter()
        .skip(1)
        .take_while(|x| x.tick <= t0 && x.flags & flags::FALLBACK != 0)
        .inspect(|x| {
            assert!(
                x.flags & flags::MISSED != 0 || x.tick <= first_due,
                "tick {} ran on feedforward, not missed, and a command was in force from step {first_due}",
                x.tick
            )
        })
        .count() as u64;
    for x in r {
        let ran_on_fallback = x.flags & flags::FALLBACK != 0;
        let expected = (x.tick > t0 && x.tick <= t1) || (x.tick >= 1 && x.tick <= prefix);
        assert_eq!(
            ran_on_fallback, expected,
            "tick {} flags {} (death {t0}, resume {t1}, missed prefix {prefix})",
            x.tick, x.flags
        );
    }
    prefix
}

/// The periods between the samples of ticks `(t0, t1]` and those before
/// them [ms], sorted.
struct Periods(Vec<f64>);

impl Periods {
    fn of(r: &[TraceRow], t0: u64, t1: u64) -> Periods {
        let mut gaps: Vec<f64> = r
            .windows(2)
            .filter(|w| w[1].tick > t0 && w[1].tick <= t1)
            .map(|w| (w[1].sent_ns - w[0].sent_ns) as f64 / 1e6)
            .collect();
        gaps.sort_by(f64::total_cmp);
        assert!(!gaps.is_empty(), "no tick in ({t0}, {t1}]");
        Periods(gaps)
    }

    /// The median: a VM stall delays a few ticks, which the schedule then re-anchors.
    fn median(&self) -> f64 {
        self.0[self.0.len() / 2]
    }
}

impl std::fmt::Display for Periods {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let g = &self.0;
        write!(
            f,
            "median period {} ms over {} ticks (quartiles {} / {} ms, min {} max {} ms)",
            self.median(),
            g.len(),
            g[g.len() / 4],
            g[3 * g.len() / 4],
            g[0],
            g[g.len() - 1]
        )
    }
}

fn fault<'a>(j: &'a Value, event: &str) -> &'a Value {
    j["faults"]
        .as_array()
        .and_then(|f| f.iter().find(|x| x["event"] == event))
        .unwrap_or_else(|| panic!("no {event} fault in {}", j["faults"]))
}

fn json_file(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("report file")).expect("JSON")
}

#[test]
fn a_killed_controller_is_noticed_at_once_the_plant_keeps_its_rate_on_feedforward_and_a_restarted_controller_resumes()
 {
    let mut g = Guard::new("fault-ctl-rt");
    let (Launched { id, out, index: i }, killed) = start_and_kill(
        &mut g,
        "fctl",
        &["--pacing", "realtime", "--json"],
        "controller",
        Duration::from_millis(800),
    );
    let f = g.wait(i, Duration::from_secs(60)).ok();
    let j = f.json();
    assert!(f.stderr.contains("restarted it"), "{}", f.stderr);
    assert_eq!(j["restarts"]["controller"], 1, "{j}");
    assert_eq!(j["lost"], 0, "{j}");
    assert_eq!(j["duplicate_ticks"], 0, "{j}");
    assert_eq!(j["ticks"], 3001);
    let died = fault(&j, "controller_died");
    let resumed = fault(&j, "closed_loop_resumed");
    let noticed_ms = (died["at_ns"].as_u64().unwrap() - killed) as f64 / 1e6;
    assert!(
        noticed_ms < NOTICED_WITHIN_MS,
        "noticed after {noticed_ms} ms: {j}"
    );
    let resume_ms = (resumed["at_ns"].as_u64().unwrap()
        - resumed["command_sent_ns"].as_u64().unwrap()) as f64
        / 1e6;
    assert!(
        resume_ms < 20.0,
        "resumed {resume_ms} ms after the first command"
    );
    // The trace: feedforward exactly between the death and the first new command.
    let (t0, t1) = (
        died["tick"].as_u64().unwrap(),
        resumed["tick"].as_u64().unwrap(),
    );
    assert!(t1 > t0, "{j}");
    let r = plant_trace(&out);
    let prefix = assert_fallback_between(&r, &out, t0, t1);
    assert_eq!(j["fallback"].as_u64().unwrap(), t1 - t0 + prefix);
    // The rate is kept: the feedforward ticks are a period apart (the median:
    // a VM stall delays a few ticks, which the schedule then re-anchors).
    let periods = Periods::of(&r, t0, t1);
    assert!(
        (periods.median() - 1.0).abs() < 0.1,
        "feedforward ticks: {periods}"
    );
    // The restarted controller rebuilt its (i, k) bookkeeping from the samples:
    // the run still tracks.
    assert!(j["e_R_final"].as_f64().unwrap() < 0.5, "{j}");
    let c = json_file(&out.join("controller.json"));
    assert_ne!(c["first_sample"], serde_json::json!([1, 0]), "{c}");
    assert_run_gone(&id);
}

#[test]
fn a_stopped_controller_in_realtime_leaves_the_plant_on_its_deadline_grid_until_the_loop_closes_again()
 {
    let mut g = Guard::new("fault-stop-rt");
    let run = g.start_run("fstop", &["--pacing", "realtime", "--json"]);
    let pid = role_pid(&run.id, "controller", &run.out);
    std::thread::sleep(Duration::from_millis(800));
    // SAFETY: kill has no memory effects (the Guard kills a stopped process too).
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGCONT) };
    let f = g.wait(run.index, Duration::from_secs(60)).ok();
    let j = f.json();
    assert_eq!(j["ticks"], 3001, "{j}");
    assert_eq!(j["lost"], 0, "{j}");
    let p = json_file(&run.out.join("plant.json"));
    let silent = fault(&p, "controller_silent")["tick"].as_u64().unwrap();
    let resumed = fault(&p, "closed_loop_resumed")["tick"].as_u64().unwrap();
    let missed = p["missed"].as_u64().unwrap();
    assert!(
        resumed > silent && missed >= 200,
        "silent at {silent}, resumed at {resumed}, missed {missed}: {p}"
    );
    // Every tick of the silence waited until the next deadline and no
    // longer, so its samples went out a period apart. Waits bounded one
    // period after each send drifted the plant off its grid by the
    // integration and the wake-up, tick after tick: every period of the
    // silence 1.065 ms, 18 overruns (re-anchorings) in 300 ms. The median
    // leaves out what a loaded machine's stalls add to a few ticks.
    let periods = Periods::of(&plant_trace(&run.out), silent + 1, resumed);
    assert!(
        (periods.median() - 1.0).abs() < 0.02,
        "the ticks of the silence: {periods}; overruns {}, slip {} ms",
        p["overruns"],
        p["slip_ms"]
    );
    assert_run_gone(&run.id);
}

#[test]
fn a_killed_controller_in_lockstep_is_noticed_without_a_liveness_poll_and_untouched_episodes_stay_bit_identical()
 {
    killed_controller_in_lockstep("fault-ctl-ls", 40, &[]);
}

/// A lockstep run of `episodes` episodes over the transport `extra` names,
/// its controller SIGKILLed 300 ms in: the death is noticed within
/// [`NOTICED_WITHIN_MS`], the restarted controller resumes closed loop, no
/// command is lost, and every episode the fault did not touch is
/// bit-identical to the in-process run (1 to 3 are touched).
pub fn killed_controller_in_lockstep(tag: &str, episodes: u32, extra: &[&str]) {
    let mut g = Guard::new(tag);
    let n = episodes.to_string();
    let mut args = vec!["--episodes", n.as_str(), "--json"];
    args.extend_from_slice(extra);
    let (Launched { id, out, index: i }, killed) = start_and_kill(
        &mut g,
        "fctlls",
        &args,
        "controller",
        Duration::from_millis(300),
    );
    let j = g.wait(i, Duration::from_secs(60)).ok().json();
    assert_eq!(j["lost"], 0, "{j}");
    assert_eq!(j["episodes"], episodes, "{j}");
    assert_eq!(j["restarts"]["controller"], 1, "{j}");
    let died = fault(&j, "controller_died");
    let noticed_ms = (died["at_ns"].as_u64().unwrap() - killed) as f64 / 1e6;
    assert!(
        noticed_ms < NOTICED_WITHIN_MS,
        "noticed after {noticed_ms} ms"
    );
    fault(&j, "closed_loop_resumed");
    // Every episode the fault did not touch is bit-identical to the in-process run.
    let reference = in_process_digests(&bundle_in(&out));
    let r = plant_trace(&out);
    let mut touched = 0;
    for ep in 1..=episodes {
        let e: Vec<_> = r.iter().filter(|x| x.episode == ep).collect();
        assert_eq!(e.len(), reference.len(), "episode {ep}");
        if e.iter().any(|x| x.flags & flags::FALLBACK != 0) {
            touched += 1;
            continue;
        }
        let digests: Vec<u64> = e.iter().map(|x| x.digest).collect();
        assert_eq!(digests, reference, "episode {ep} untouched by the fault");
    }
    assert!((1..=3).contains(&touched), "{touched} episodes touched");
    assert_run_gone(&id);
}

#[test]
fn a_killed_analyzer_leaves_the_plant_trace_bit_identical_and_its_restart_reinitialises_the_local_model()
 {
    let mut g = Guard::new("fault-ana");
    // 40 lockstep episodes: longer than the analyzer's buffer, so the plant
    // paces itself on the analyzer (flow control) and must notice its death.
    let (Launched { id, out, index: i }, _) = start_and_kill(
        &mut g,
        "fana",
        &["--episodes", "40", "--json"],
        "analyzer",
        Duration::from_millis(300),
    );
    let f = g.wait(i, Duration::from_secs(60)).ok();
    let j = f.json();
    assert_eq!(j["restarts"]["analyzer"], 1, "{j}");
    assert_eq!(j["lost"], 0);
    assert_eq!(j["fallback"], 0, "the controller was not affected: {j}");
    fault(&j, "analyzer_died");
    // The plant and the controller did exactly what they do without a fault.
    let reference = in_process_digests(&bundle_in(&out));
    let r = plant_trace(&out);
    for ep in 1..=40u32 {
        let d: Vec<u64> = r
            .iter()
            .filter(|x| x.episode == ep)
            .map(|x| x.digest)
            .collect();
        assert_eq!(d, reference, "episode {ep}");
    }
    let a = json_file(&out.join("summary.json"));
    assert_eq!(a["local_model_reinitialized"], true, "{a}");
    assert!(
        a["episodes"][0]["reinitialized"].as_u64().unwrap() >= 1,
        "{a}"
    );
    assert!(
        f.stderr.contains("re-initialised from the current e_R"),
        "{}",
        f.stderr
    );
    assert_run_gone(&id);
}

#[test]
fn a_killed_plant_makes_the_others_flush_and_exit_and_the_next_start_cleans_up_by_itself() {
    let mut g = Guard::new("fault-plant");
    let run = g.prepare("fplant", &[]);
    let (id, out) = (run.id.as_str(), run.out.as_path());
    let with = |role: &str, extra: &[&str]| {
        let mut args = vec!["--out", run.out_s.as_str()];
        args.extend_from_slice(extra);
        run.args(role, &args)
    };
    let a = g.start("analyzer", &with("analyzer", &["--no-plot"]));
    // This controller stays for the next plant.
    let c = g.start("controller", &with("controller", &["--wait"]));
    let p = g.start("plant", &with("plant", &["--pacing", "realtime"]));
    while !out.join("plant-trace.csv").exists() {
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(500));
    let killed = kill9(g.pid(p));
    let fa = g.wait(a, Duration::from_secs(10));
    assert_eq!(fa.code, 1, "{}", fa.stderr);
    // One line says what happened.
    let line = fa
        .stderr
        .lines()
        .find(|l| l.contains("is gone"))
        .unwrap_or("");
    assert!(
        line.starts_with("error: analyzer: run") && line.contains("the plant (pid"),
        "{}",
        fa.stderr
    );
    let summary = json_file(&out.join("summary.json"));
    assert!(
        summary["error"].as_str().unwrap().contains("is gone"),
        "{summary}"
    );
    let ms = (summary["ended_ns"].as_u64().unwrap() - killed) as f64 / 1e6;
    assert!(ms < 500.0, "the analyzer noticed after {ms} ms");
    // The --wait controller says so once its report is written.
    let deadline = Instant::now() + Duration::from_secs(10);
    while !std::fs::read_to_string(g.dir.join("controller.stderr"))
        .unwrap_or_default()
        .contains("waiting for a new plant")
    {
        assert!(Instant::now() < deadline, "the controller did not notice");
        std::thread::sleep(Duration::from_millis(10));
    }
    let ctl = json_file(&out.join("controller.json"));
    assert!(ctl["error"].as_str().unwrap().contains("is gone"), "{ctl}");
    let ms = (ctl["ended_ns"].as_u64().unwrap() - killed) as f64 / 1e6;
    assert!(ms < 500.0, "the controller noticed after {ms} ms");
    let _ = g.wait(p, Duration::from_secs(5));
    // The next start of the same run: no manual cleanup, and it says what it removed.
    let a2 = g.start("analyzer2", &with("analyzer", &["--no-plot"]));
    let p2 = g.start("plant2", &with("plant", &[]));
    let fp = g.wait(p2, Duration::from_secs(60)).ok();
    let fa2 = g.wait(a2, Duration::from_secs(30)).ok();
    let fc = g.wait(c, Duration::from_secs(30)).ok();
    let all = format!("{}{}{}{}", fa.stderr, fp.stderr, fa2.stderr, fc.stderr);
    assert!(
        all.contains("removed the stale iceoryx2 resources"),
        "{all}"
    );
    assert!(
        fc.stderr.contains("waiting for a new plant (--wait)"),
        "{}",
        fc.stderr
    );
    crate::pipeline_support::assert_bit_identical(out, 1);
    assert_run_gone(id);
}

#[test]
fn without_restarts_a_dead_controller_leaves_the_plant_on_feedforward_to_the_end() {
    let mut g = Guard::new("fault-norestart");
    // Feedforward alone (open loop) from mid-run stays in the validity
    // domain only without a perturbation: --eps 0.
    let (Launched { id, out, index: i }, _) = start_and_kill(
        &mut g,
        "fnr",
        &[
            "--pacing",
            "realtime",
            "--no-restart",
            "--json",
            "--eps",
            "0",
        ],
        "controller",
        Duration::from_millis(500),
    );
    let f = g.wait(i, Duration::from_secs(60)).ok();
    assert!(
        f.stderr.contains("not restarted (--no-restart)"),
        "{}",
        f.stderr
    );
    let j = f.json();
    assert_eq!(j["restarts"]["controller"], 0);
    assert_eq!(j["lost"], 0);
    // Feedforward alone from the death on (steps t0..2999).
    let t0 = fault(&j, "controller_died")["tick"].as_u64().unwrap();
    let prefix = assert_fallback_between(&plant_trace(&out), &out, t0, 3000);
    assert_eq!(j["fallback"].as_u64().unwrap(), 3000 - t0 + prefix, "{j}");
    assert_run_gone(&id);
}

#[test]
fn sigterm_flushes_every_process_trace_and_report() {
    let mut g = Guard::new("fault-sigterm");
    let Launched { id, out, index: i } = g.start_run("fterm", &["--pacing", "realtime"]);
    role_pid(&id, "controller", &out);
    std::thread::sleep(Duration::from_millis(700));
    // SAFETY: kill has no memory effects.
    unsafe { libc::kill(g.pid(i), libc::SIGTERM) };
    let f = g.wait(i, Duration::from_secs(30));
    assert_eq!(f.code, 130, "{}", f.stderr);
    let plant = json_file(&out.join("plant.json"));
    let samples = plant["samples"].as_u64().unwrap();
    assert!(samples > 100, "{plant}");
    // Every published sample is in the trace, once.
    let r = plant_trace(&out);
    assert_eq!(r.len() as u64, samples);
    assert!(r.iter().enumerate().all(|(k, x)| x.tick == k as u64));
    for file in ["controller.json", "summary.json"] {
        let v = json_file(&out.join(file));
        assert!(
            v["error"].as_str().unwrap_or("").contains("SIGINT/SIGTERM"),
            "{file}: {v}"
        );
    }
    let analyzed = std::fs::read_to_string(out.join("trace.csv"))
        .unwrap()
        .lines()
        .count();
    assert!(analyzed > 50, "the analyzer's trace has {analyzed} lines");
    assert_run_gone(&id);
}

#[test]
fn a_run_whose_every_process_was_killed_leaves_nothing_the_next_run_with_its_id_cannot_clean() {
    let mut g = Guard::new("fault-all");
    let Launched { id, out, index: i } = g.start_run("fall", &["--pacing", "realtime"]);
    role_pid(&id, "controller", &out);
    std::thread::sleep(Duration::from_millis(300));
    // Everything at once, the launcher first (no restarts, no clean-up by anyone).
    kill9(g.pid(i));
    for p in processes_of_run(&id) {
        kill9(p);
    }
    let _ = g.wait(i, Duration::from_secs(10));
    let deadline = Instant::now() + Duration::from_secs(5);
    while !processes_of_run(&id).is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(
        !refspread::transport::run_files(&id).is_empty(),
        "the killed run left no stale files: nothing to test"
    );
    let f = g
        .run(
            "again",
            &[
                "run",
                "--run-id",
                &id,
                "--out",
                &out.to_string_lossy(),
                "--json",
            ],
            Duration::from_secs(60),
        )
        .ok();
    assert!(
        f.stderr
            .contains("removed what an earlier run with this id left"),
        "{}",
        f.stderr
    );
    assert_eq!(f.json()["bit_identical_to_in_process"], true);
    assert_run_gone(&id);
}

/// `e_R` of episode 1 at `tick` in the analyzer's `trace.csv`.
fn e_r_at(out: &Path, tick: u64) -> f64 {
    let text = std::fs::read_to_string(out.join("trace.csv")).expect("trace.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = header.iter().position(|c| *c == "e_R").expect("e_R column");
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .find(|f| f[0] == "1" && f[1] == tick.to_string())
        .unwrap_or_else(|| panic!("no tick {tick} in trace.csv"))[col]
        .parse()
        .expect("e_R")
}

#[test]
fn a_killed_tripod_controller_falls_back_on_feedforward_and_its_restart_resumes_closed_loop_control()
 {
    let mut g = Guard::new("fault-tripod");
    // Killed 1.5 s in: in contact (tau = 1 s), where the contact gains act.
    let (Launched { id, out, index: i }, killed) = start_and_kill(
        &mut g,
        "ftri",
        &["--scenario", "tripod", "--pacing", "realtime", "--json"],
        "controller",
        Duration::from_millis(1500),
    );
    let f = g.wait(i, Duration::from_secs(90)).ok();
    let j = f.json();
    assert_eq!(j["system"], "tripod", "{j}");
    assert!(f.stderr.contains("restarted it"), "{}", f.stderr);
    assert_eq!(j["restarts"]["controller"], 1, "{j}");
    assert_eq!(j["lost"], 0, "{j}");
    assert_eq!(j["duplicate_ticks"], 0, "{j}");
    assert_eq!(j["ticks"], 3001);
    let died = fault(&j, "controller_died");
    let resumed = fault(&j, "closed_loop_resumed");
    let noticed_ms = (died["at_ns"].as_u64().unwrap() - killed) as f64 / 1e6;
    assert!(
        noticed_ms < NOTICED_WITHIN_MS,
        "noticed after {noticed_ms} ms: {j}"
    );
    // Feedforward exactly between the death and the restarted controller's first command.
    let (t0, t1) = (
        died["tick"].as_u64().unwrap(),
        resumed["tick"].as_u64().unwrap(),
    );
    assert!(t1 > t0 && t1 < 3000, "{j}");
    let prefix = assert_fallback_between(&plant_trace(&out), &out, t0, t1);
    assert_eq!(j["fallback"].as_u64().unwrap(), t1 - t0 + prefix);
    // Closed loop resumed: from the restart on |e_R| decays under the
    // contact gains (measured: 2.3e-3 at the restart after 90 ms on
    // feedforward, 2.9e-4 at tf); on feedforward alone it grows (the open-loop
    // tripod ends at |e_R| = 2.15 from 0.03 at 1.5 s, `simulate --loop open`).
    let (at_restart, end) = (e_r_at(&out, t1), e_r_at(&out, 3000));
    assert!(
        end < 0.5 * at_restart,
        "|e_R| {at_restart} at the restart (tick {t1}), {end} at tf"
    );
    let final_ = j["e_R_final"].as_f64().unwrap();
    assert!(
        (final_ - end).abs() <= 1e-9 * end,
        "e_R_final {final_}, trace {end}"
    );
    assert_run_gone(&id);
}
