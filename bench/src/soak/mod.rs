//! `refspread soak`: the three-process pipeline for a long time, episodes
//! back to back, each from its own seeded perturbation.
//!
//! How it works:
//! 1. Build the scenario's Bundle in `--out`. The number of episodes is the
//!    duration divided by an episode's length (`(ticks + 1) / rate`, 3.001 s
//!    at 1 kHz), rounded up.
//! 2. `--stress`: a spinning thread pinned to the plant's CPU, for the whole
//!    command (baseline included), stopped at the end.
//! 3. The timer-only baseline (on unless `--no-timer-baseline`): the plant's
//!    deadline wait alone ([`refspread::transport::timer_floor`]) at the same
//!    rate for the same duration, pinned like the plant, just before the soak.
//! 4. The pipeline, started with `refspread run`'s machinery (its role
//!    commands, CPU placement, [`Children`] reaping and iceoryx2 cleanup);
//!    the plant gets `--perturb-seed` and draws each episode's perturbation
//!    from (seed, episode). While it runs, the launcher streams the plant's
//!    trace ([`tail::TraceTail`]: per-bucket histograms, no rows kept),
//!    samples every process's RSS from /proc once a second and prints a
//!    progress line on stderr.
//! 5. At the end, also after Ctrl-C or a failed process: `soak.json`,
//!    `soak.md` and `soak.png` in `--out` ([`report`]), and on stdout a
//!    summary (text, or one JSON object with `--json`).

mod report;
mod tail;

use crate::error::CliError;
use crate::pipeline::prepare::{ScenarioArgs, prepare_bundle};
use crate::pipeline::run::{ProcessArgs, RunArgs, default_run_id, role_command};
use crate::pipeline::spawn::{Children, Restart, Waited};
use refspread::transport::{
    Pacing, Role, Run, TimerFloor, allowed_cpus, default_out_dir, install_signal_handlers,
    pin_to_cpu, remove_run_files, stop_requested, timer_floor, validate_run_id,
};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tail::TraceTail;

/// Parse `90s`, `10m`, `1h`, `1.5h`, `500ms` or plain seconds.
pub fn parse_duration(s: &str) -> Result<Duration, String> {
    let t = s.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let v: f64 = num
        .parse()
        .map_err(|_| format!("{s:?}: expected a duration like 90s, 10m or 1h"))?;
    let scale = match unit.trim() {
        "" | "s" => 1.0,
        "ms" => 1e-3,
        "m" | "min" => 60.0,
        "h" => 3600.0,
        u => {
            return Err(format!(
                "{s:?}: unknown unit {u:?} (expected ms, s, m or h)"
            ));
        }
    };
    let secs = v * scale;
    if !(secs.is_finite() && secs > 0.0 && secs <= 30.0 * 86400.0) {
        return Err(format!("{s:?}: must be positive and at most 30 days"));
    }
    Ok(Duration::from_secs_f64(secs))
}

/// `refspread soak`.
#[derive(Debug, Clone, clap::Args)]
#[command(after_help = "Examples:\n  \
refspread soak                                   # 1 h at 1 kHz realtime after a 1 h timer-only baseline\n  \
refspread soak --duration 10m --out out/soak10m  # the README's figure\n  \
refspread soak --duration 10s --json             # one JSON object on stdout (soak.json has the rest)\n  \
refspread soak --duration 1m --stress            # a CPU hog on the plant's CPU\n\n\
The run directory (--out) holds the same files however long the soak runs: soak.json/md/png, \
plant-trace.csv and trace.csv (one row per tick of every episode, keyed by an episode column), \
plant.json, controller.json, summary.json, timing.csv (when each command came into force), \
latency/*.hgrm, latency.png and the Bundle; \
docs/soak.md shows how to load them in pandas.")]
pub struct SoakArgs {
    /// How long to run the pipeline (90s, 10m, 1h), rounded up to whole episodes; the
    /// timer-only baseline runs as long again before it.
    #[arg(long, default_value = "1h", value_parser = parse_duration)]
    pub duration: Duration,
    /// `realtime` (ticks on absolute deadlines at the control rate) or `lockstep`.
    #[arg(long, default_value = "realtime")]
    pub pacing: Pacing,
    /// Built-in scenario (thesis, ground, tripod) or a scenario TOML file, of any registered
    /// system [default: thesis].
    #[arg(long)]
    pub scenario: Option<String>,
    /// The case whose scenario is soaked (its Bundle); each episode's perturbation is drawn
    /// from --seed between the system's two seeded directions, whatever the case.
    #[arg(long)]
    pub case: Option<String>,
    /// Control rate [Hz] [default: the scenario's, 1000 for thesis].
    #[arg(long)]
    pub rate: Option<f64>,
    /// Seed of the per-episode perturbations (the plant's --perturb-seed).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory [default: refspread-out/<run-id>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run id [default: r<pid>-<unix seconds>].
    #[arg(long)]
    pub run_id: Option<String>,
    /// Run a CPU hog (a spinning thread) on the plant's CPU for the whole command, baseline
    /// included: the degraded figures.
    #[arg(long)]
    pub stress: bool,
    /// `--stress` on this CPU instead of the plant's (e.g. the analyzer's).
    #[arg(long, requires = "stress")]
    pub stress_cpu: Option<usize>,
    /// Run the timer-only baseline before the soak (the default; realtime only).
    #[arg(long, overrides_with = "no_timer_baseline")]
    pub timer_baseline: bool,
    /// Skip the timer-only baseline.
    #[arg(long)]
    pub no_timer_baseline: bool,
    /// Width of the latency/late/missed buckets of the report.
    #[arg(long, default_value = "1m", value_parser = parse_duration)]
    pub bucket: Duration,
    /// An episode converged when its final |e_R| is below this (the thesis case3 at eps 1
    /// ends at 0.134); it did not track when its final |e_R| is above this and no smaller
    /// than its initial error.
    #[arg(long, default_value_t = 0.25)]
    pub converged_below: f64,
    #[command(flatten)]
    pub process: ProcessArgs,
    /// Seconds the processes wait for each other at start-up.
    #[arg(long, default_value_t = 30.0)]
    pub connect_timeout: f64,
    /// Print one JSON object instead of the text summary (keys: scenario, system, ticks, lost, late, missed,
    /// episodes {planned, completed, converged, not_tracking}, round_trip_us {p50, p99, max,
    /// ...}, rss_growth_kib {plant, controller, analyzer, launcher}, baseline, checks,
    /// interrupted, error, report: the path of soak.json with everything else), also when
    /// interrupted or a process failed.
    #[arg(long)]
    pub json: bool,
}

/// RSS of the three processes and of the launcher, sampled once a second.
pub struct RssSample {
    /// Seconds since the pipeline started.
    pub t: f64,
    /// Plant, controller, analyzer, launcher [KiB] (0 once gone).
    pub kib: [u64; 4],
}

/// The roles in report order.
pub const PROCS: [&str; 4] = ["plant", "controller", "analyzer", "launcher"];

fn rss_kib(pid: i32) -> u64 {
    let path = if pid == 0 {
        "/proc/self/status".to_owned()
    } else {
        format!("/proc/{pid}/status")
    };
    std::fs::read_to_string(path)
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.split_whitespace().next()?.parse().ok())
        })
        .unwrap_or(0)
}

/// A spinning thread on `cpu`, stopped on drop.
struct Hog {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Hog {
    fn start(cpu: Option<usize>) -> Hog {
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let thread = std::thread::spawn(move || {
            if let Some(cpu) = cpu {
                let _ = pin_to_cpu(cpu);
            }
            while !s.load(Ordering::Relaxed) {
                std::hint::spin_loop();
            }
        });
        Hog {
            stop,
            thread: Some(thread),
        }
    }
}

impl Drop for Hog {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn hms(s: f64) -> String {
    let s = s.max(0.0) as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// A progress line at most once a second: overwritten in a terminal, one
/// line every 10 s otherwise.
struct Progress {
    tty: bool,
    last: Option<Instant>,
    dirty: bool,
}

impl Progress {
    fn show(&mut self, line: &str) {
        let every = if self.tty { 1 } else { 10 };
        if self
            .last
            .is_some_and(|l| l.elapsed() < Duration::from_secs(every))
        {
            return;
        }
        self.last = Some(Instant::now());
        if self.tty {
            eprint!("\r\x1b[K{line}");
            self.dirty = true;
        } else {
            refspread::say!("{line}");
        }
    }

    fn done(&mut self) {
        if self.dirty {
            eprintln!();
            self.dirty = false;
        }
        self.last = None;
    }
}

/// Everything the report needs.
pub struct Outcome {
    /// The command's options.
    pub args: SoakArgs,
    /// Run id.
    pub run_id: String,
    /// Output directory.
    pub out: PathBuf,
    /// The scenario's name.
    pub scenario: String,
    /// Its registered system (`plank-block`, `tripod`).
    pub system: &'static str,
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// The CPU the hog spins on (`--stress`).
    pub hog_cpu: Option<usize>,
    /// The plant's CPU.
    pub plant_cpu: Option<usize>,
    /// Episodes asked of the plant.
    pub episodes_planned: u32,
    /// The baseline, if run.
    pub baseline: Option<(TimerFloor, f64)>,
    /// The trace's counters.
    pub tail: TraceTail,
    /// RSS over time.
    pub rss: Vec<RssSample>,
    /// Wall time of the pipeline [s].
    pub wall_s: f64,
    /// Why it stopped early.
    pub error: Option<String>,
    /// Ctrl-C / SIGTERM.
    pub interrupted: bool,
}

/// `refspread soak`.
pub fn main(args: &SoakArgs) -> Result<(), CliError> {
    install_signal_handlers();
    let run_id = args.run_id.clone().unwrap_or_else(default_run_id);
    validate_run_id(&run_id)?;
    let pins = args.process.apply()?;
    if !(args.converged_below.is_finite() && args.converged_below > 0.0) {
        return Err(CliError::bad(format!(
            "--converged-below {}: must be a positive number",
            args.converged_below
        )));
    }
    let out = args.out.clone().unwrap_or_else(|| default_out_dir(&run_id));
    crate::output::ensure_dir(&out)?;
    let scenario = ScenarioArgs {
        scenario: args.scenario.clone(),
        case: args.case.clone(),
        rate: args.rate,
        ..Default::default()
    }
    .resolve()?;
    let prepared = prepare_bundle(&scenario, &out)?;
    let bundle_path = PathBuf::from(&prepared.path);
    let rate_hz = prepared.rate_hz;
    let ticks = u64::from(prepared.ticks);
    let period_ns = (1e9 / rate_hz).round() as u64;
    let episode_s = (ticks + 1) as f64 / rate_hz;
    let episodes = (args.duration.as_secs_f64() / episode_s).ceil().max(1.0);
    if episodes > f64::from(u32::MAX) {
        return Err(CliError::bad("--duration: too many episodes"));
    }
    let episodes = episodes as u32;
    let plant_cpu = pins[0].or_else(|| allowed_cpus().first().copied());
    let spin_ns = ((args.process.spin_us * 1e3) as u64).min(period_ns / 4);
    let realtime = args.pacing == Pacing::Realtime;

    let hog_cpu = args.stress_cpu.or(plant_cpu);
    let _hog = args.stress.then(|| Hog::start(hog_cpu));
    let mut progress = Progress {
        tty: std::io::stderr().is_terminal(),
        last: None,
        dirty: false,
    };
    refspread::say!(
        "soak {run_id}: {episodes} episode(s) of {episode_s:.3} s ({} planned), {} at {rate_hz} Hz, seed {}{}; report in {}",
        hms(args.duration.as_secs_f64()),
        args.pacing,
        args.seed,
        if args.stress {
            format!(
                ", CPU hog on CPU {}",
                hog_cpu.map_or("?".to_owned(), |c| c.to_string())
            )
        } else {
            String::new()
        },
        out.display()
    );

    // The timer-only baseline.
    let mut baseline = None;
    // Lockstep has no deadlines: nothing to compare with a timer.
    if !args.no_timer_baseline && realtime {
        let n = (args.duration.as_secs_f64() * rate_hz).round() as u64;
        let started = Instant::now();
        let th = std::thread::spawn(move || {
            if let Some(cpu) = plant_cpu {
                let _ = pin_to_cpu(cpu);
            }
            timer_floor(period_ns, n, spin_ns, stop_requested)
        });
        while !th.is_finished() {
            std::thread::sleep(Duration::from_millis(200));
            progress.show(&format!(
                "soak: timer-only baseline {} / {}",
                hms(started.elapsed().as_secs_f64()),
                hms(args.duration.as_secs_f64())
            ));
        }
        progress.done();
        let floor = th
            .join()
            .map_err(|_| CliError::internal("the timer-only baseline panicked"))?;
        refspread::say!(
            "soak: timer-only baseline: {} ticks, late {} ({:.4} %), missed {} ({:.4} %)",
            floor.ticks,
            floor.late,
            100.0 * floor.late_fraction(),
            floor.missed,
            100.0 * floor.missed_fraction()
        );
        baseline = Some((floor, started.elapsed().as_secs_f64()));
    }

    let mut tail = TraceTail::new(
        out.join("plant-trace.csv"),
        ticks,
        period_ns,
        realtime,
        args.bucket.as_nanos() as u64,
    );
    let mut outcome = Outcome {
        args: args.clone(),
        run_id: run_id.clone(),
        out: out.clone(),
        scenario: scenario.name().to_owned(),
        system: scenario.system().name(),
        rate_hz,
        episodes_planned: episodes,
        hog_cpu: args.stress.then_some(hog_cpu).flatten(),
        plant_cpu,
        baseline,
        tail: TraceTail::new(PathBuf::new(), ticks, period_ns, realtime, 1),
        rss: vec![],
        wall_s: 0.0,
        error: None,
        interrupted: false,
    };
    if stop_requested() {
        outcome.interrupted = true;
        outcome.tail = tail;
        return finish(outcome);
    }

    // A previous run with this id: refuse if alive, else clean up after it.
    let run = Run::new(&run_id)?;
    if let Some(n) = run.nodes().iter().find(|n| n.alive) {
        return Err(CliError::bad(format!(
            "run id {run_id} is in use ({} pid {} is alive); choose another --run-id",
            n.name, n.pid
        )));
    }
    drop(run);
    remove_run_files(&run_id);
    let _ = std::fs::remove_file(out.join("plant-trace.csv"));

    let run_args = RunArgs {
        scenario: ScenarioArgs::default(),
        pacing: args.pacing,
        episodes,
        out: Some(out.clone()),
        run_id: Some(run_id.clone()),
        bundle: Some(bundle_path.clone()),
        process: ProcessArgs {
            rt_priority: None, // already set on this process, inherited
            ..args.process.clone()
        },
        no_restart: true,
        max_restarts: 0,
        timing: Default::default(),
        connect_timeout: args.connect_timeout,
        json: false,
        transport: Default::default(),
    };
    let exe = std::env::current_exe()
        .map_err(|e| CliError::internal(format!("cannot find this executable: {e}")))?;
    let mut children = Children::new(&run_id);
    for (role, cpu) in [
        (Role::Analyzer, pins[2]),
        (Role::Controller, pins[1]),
        (Role::Plant, pins[0]),
    ] {
        let mut cmd = role_command(&exe, role, &run_id, &bundle_path, &out, cpu, &run_args);
        if role == Role::Plant {
            cmd.arg("--perturb-seed").arg(args.seed.to_string());
        }
        children
            .spawn(role, cmd)
            .map_err(|e| CliError::internal(format!("cannot start the {role}: {e}")))?;
    }
    let pid_of = |r: Role| {
        children
            .pids()
            .iter()
            .find(|(role, _)| *role == r)
            .map_or(-1, |(_, p)| *p)
    };
    let pids = [
        pid_of(Role::Plant),
        pid_of(Role::Controller),
        pid_of(Role::Analyzer),
        0,
    ];
    let started = Instant::now();
    // Children::wait reaps, stops the others on a failure or Ctrl-C, and
    // removes the run's iceoryx2 files when dropped: all on its own thread.
    let waiter = std::thread::spawn(move || {
        let w = children.wait(Restart::Never);
        drop(children);
        w
    });
    let mut next_rss = Instant::now();
    let mut rss = vec![];
    while !waiter.is_finished() {
        std::thread::sleep(Duration::from_millis(100));
        if Instant::now() >= next_rss {
            next_rss += Duration::from_secs(1);
            rss.push(RssSample {
                t: started.elapsed().as_secs_f64(),
                kib: pids.map(|p| if p < 0 { 0 } else { rss_kib(p) }),
            });
            if let Err(e) = tail.poll() {
                refspread::say!("soak: cannot read the plant's trace: {e}");
            }
            let r = rss.last().map_or([0; 4], |s: &RssSample| s.kib);
            progress.show(&format!(
                "soak: {} / {}  episodes {}/{}  late {} missed {} lost {}  rt p99 {:.0} us  RSS MiB plant {:.1} controller {:.1} analyzer {:.1}",
                hms(started.elapsed().as_secs_f64()),
                hms(episodes as f64 * episode_s),
                tail.episodes_complete,
                episodes,
                tail.late,
                tail.missed,
                tail.lost,
                tail.p99_us(),
                r[0] as f64 / 1024.0,
                r[1] as f64 / 1024.0,
                r[2] as f64 / 1024.0
            ));
        }
    }
    progress.done();
    let waited = waiter
        .join()
        .map_err(|_| CliError::internal("the process waiter panicked"))?;
    outcome.wall_s = started.elapsed().as_secs_f64();
    tail.poll()
        .map_err(|e| CliError::internal(format!("cannot read the plant's trace: {e}")))?;
    outcome.tail = tail;
    outcome.rss = rss;
    match waited {
        Waited::AllOk => {}
        Waited::Failed(first, all) => {
            let codes = all
                .iter()
                .map(|e| format!("{} {}", e.role, e.code))
                .collect::<Vec<_>>()
                .join(", ");
            outcome.error = Some(format!(
                "the {} failed with exit code {} (exit codes: {codes}); the others were stopped; see the {}'s message above",
                first.role, first.code, first.role
            ));
        }
        Waited::Interrupted(_) => outcome.interrupted = true,
    }
    finish(outcome)
}

fn finish(outcome: Outcome) -> Result<(), CliError> {
    let j = report::write(&outcome)?;
    if outcome.args.json {
        println!("{}", report::summary_json(&j, &outcome.out));
    } else {
        print!("{}", report::summary_text(&j, &outcome.out));
    }
    if outcome.interrupted {
        return Err(CliError::interrupted(format!(
            "soak {}: interrupted; the report of what ran is in {}",
            outcome.run_id,
            outcome.out.display()
        )));
    }
    if let Some(e) = &outcome.error {
        return Err(CliError::internal(format!(
            "soak {}: {e}; the report of what ran is in {}",
            outcome.run_id,
            outcome.out.display()
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::parse_duration;
    use std::time::Duration;

    #[test]
    fn durations_parse_with_units() {
        assert_eq!(parse_duration("90s"), Ok(Duration::from_secs(90)));
        assert_eq!(parse_duration("10m"), Ok(Duration::from_secs(600)));
        assert_eq!(parse_duration("1h"), Ok(Duration::from_secs(3600)));
        assert_eq!(parse_duration("1.5h"), Ok(Duration::from_secs(5400)));
        assert_eq!(parse_duration("3"), Ok(Duration::from_secs(3)));
        assert_eq!(parse_duration("500ms"), Ok(Duration::from_millis(500)));
        assert!(parse_duration("10x").is_err());
        assert!(parse_duration("0s").is_err());
        assert!(parse_duration("").is_err());
        assert!(parse_duration("-1s").is_err());
    }
}
