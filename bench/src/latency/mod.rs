//! `refspread latency`: the pipeline's overhead against the floors the
//! machine and iceoryx2 allow, measured side by side in one invocation.
//!
//! 0. Resolve `--scenario` (and `--rate`) and write its Bundle into `--out`:
//!    the in-process and the three-process pipeline run it, and the raw ring
//!    sends its system's payload sizes ([`payload`]).
//! 1. (a) `raw_ring`: three processes (`refspread latency-node`, [`ring`])
//!    with the pipeline's ports, payloads, buffer sizes and event wake-ups,
//!    but no computation; then its peers (`uds`, `udp`, `zenoh`, `zenoh_shm`:
//!    [`peers`]), the same loops over other transports.
//! 2. (b) `timer_only`: the timer-only loop at the same rate
//!    ([`refspread::transport::timer_floor`]), the OS floor of realtime pacing.
//! 3. (c) `in_process`: the plant, controller and analyzer components on
//!    three threads connected by crossbeam channels ([`InProcess::run_threaded`]).
//! 4. (d) `pipeline`: the real three-process pipeline (`refspread run`'s
//!    machinery, [`crate::pipeline::run::execute`]).
//!
//! One table of p50/p90/p99/p99.9/max per hop and round trip, the ratio of
//! the round-trip medians pipeline / raw ring (lockstep target <= 1.3), the
//! loop rates (target >= 70 %), and in realtime the late fractions (> 0.2
//! period) pipeline minus timer-only (target <= 1 percentage point).

mod dist;
pub mod link;
pub mod payload;
pub mod peers;
pub mod ring;

pub use dist::Dist;

use crate::error::CliError;
use crate::inprocess::InProcess;
use crate::pipeline::prepare::{ScenarioArgs, prepare_bundle};
use crate::pipeline::run::{ProcessArgs, RunArgs, default_run_id, execute};
use crate::pipeline::spawn::{Children, Restart, Waited};
use dist::hist;
use payload::{Payload, payload_of};
use peers::Transport;
use refspread::bundle::LoadedBundle;
use refspread::sim::SimOptions;
use refspread::system::Setup;
use refspread::transport::{
    BundleVisitor, MAX_RUN_ID_LEN, Pacing, Role, install_signal_handlers, pin_to_cpu,
    remove_run_files, stop_requested, timer_floor, validate_run_id, with_bundle,
};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// The long help of `refspread latency` (on the subcommand, see lib.rs).
pub const LONG_ABOUT: &str = "Measure the three-process pipeline against the floors of this machine, in ONE \
invocation, with the same rate, pacing and CPU placement for all:\n\n  \
(a) raw_ring    three processes with the pipeline's iceoryx2 ports, payloads (StateSample<NX,NU>, \
Command<NX,NU> of the scenario's system: NX = 8, NU = 3 for the plank-block, 14 and 6 for the tripod), buffers and event \
wake-ups, but no computation (the IPC floor)\n  \
(a') peers      the same three nodes, bytes, pacing and pinning over other transports (--peers): uds (Unix \
datagram sockets), udp (UDP on loopback), zenoh (peer mode, TCP on loopback), zenoh_shm (zenoh's \
shared memory); each with its CPU per round trip per process, and the pipeline's p50/p99 ratios to it\n  \
(b) timer_only  a loop that only waits for the absolute deadlines at --rate (the OS floor of \
realtime pacing: sleep, then spin the last --spin-us)\n  \
(c) in_process  plant, controller and analyzer on three threads over crossbeam channels\n  \
(d) pipeline    the real plant, controller and analyzer processes (`refspread run`)\n\n\
(c) and (d) run --scenario's Bundle (built at --rate into --out).\n\n\
It prints p50/p90/p99/p99.9/max [us] of every hop and of the round trip (sample published -> \
its command received by the plant; for timer_only: wake-up lateness) with the fraction above \
0.2 period (`late`), and for the rings and the pipeline the CPU per round trip of each process (cpu_us_per_round_trip: plant, controller, analyzer, total): its CPU time over the tick loop (loop_cpu_s: CLOCK_PROCESS_CPUTIME_ID, user + system, from the loop's first tick to its last, the trace files written between episodes left out) divided by the round trips, the same window in every row; cpu_s is the whole process (start-up, Bundle, files). Then the targets of issue 6: lockstep round-trip p50 pipeline/raw ring <= \
1.3 and ticks/s >= 70 % of the raw ring's; realtime late fraction pipeline - timer_only <= 1 \
percentage point with zero missed ticks. Progress goes to stderr. The VM is noisy: repeat and \
take medians (BENCHMARKS.md).";

/// `refspread latency`.
#[derive(Debug, Clone, clap::Args)]
#[command(after_help = "Examples:\n  \
refspread latency                               # lockstep (as fast as possible), 30010 ticks each\n  \
refspread latency --pacing realtime --rate 1000 # 1 kHz on absolute deadlines, 3001 ticks each (~10 s)\n  \
refspread latency --max --samples 3001 --json   # one episode each, one JSON object\n  \
refspread latency --scenario my.toml --max      # the pipeline of a scenario file\n  \
refspread latency --scenario tripod --case tcase2 --samples 3001  # the tripod (StateSample<14, 6>)\n  \
refspread latency --wait-spin-us 20 --pin none  # spin-then-block waits, no pinning\n  \
refspread latency --rt-priority 50              # SCHED_FIFO (needs CAP_SYS_NICE or RLIMIT_RTPRIO)")]
pub struct LatencyArgs {
    /// Built-in scenario (thesis, ground, tripod) or a scenario TOML file, of any registered
    /// system, run by the in-process and the three-process pipeline; the raw ring sends its
    /// system's payload sizes [default: thesis].
    #[arg(long)]
    pub scenario: Option<String>,
    /// Perturbation direction of the in-process and the three-process runs: case1, case2,
    /// case3 for the plank-block [default: case3]; tcase1, tcase2, tcase3 for the tripod
    /// [default: the scenario's].
    #[arg(long)]
    pub case: Option<String>,
    /// Control rate [Hz]: the realtime deadlines, the late threshold (0.2 period) and the
    /// pipeline's Bundle grid [default: the scenario's, 1000 for thesis].
    #[arg(long, conflicts_with = "max")]
    pub rate: Option<f64>,
    /// As fast as possible: lockstep pacing, the default (the late threshold stays 0.2 ms, 0.2
    /// period at 1 kHz).
    #[arg(long, conflicts_with = "pacing")]
    pub max: bool,
    /// `lockstep` (each loop waits for its command: measures the IPC cost and the loop rate) or
    /// `realtime` (ticks on absolute deadlines at --rate: measures late and missed ticks).
    #[arg(long, default_value = "lockstep")]
    pub pacing: Pacing,
    /// Ticks per measured loop [default: 30010 lockstep, 3001 realtime]. The in-process and the
    /// pipeline runs round up to whole 3 s episodes; in lockstep the timer-only loop runs at
    /// most 3 s.
    #[arg(long, value_parser = clap::value_parser!(u64).range(2..))]
    pub samples: Option<u64>,
    #[command(flatten)]
    pub process: ProcessArgs,
    /// Run id prefix: the ring runs as <id>-ring, the pipeline as <id>-pipe [default:
    /// l<pid>-<unix seconds>].
    #[arg(long)]
    pub run_id: Option<String>,
    /// Where the pipeline and the ring write their files [default: refspread-out/<run-id>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Peers measured beside the raw ring, each with the ring's topology, payload bytes, pacing and
    /// pinning: uds (Unix datagram sockets), udp (UDP on loopback), zenoh (peer mode, TCP on
    /// loopback), zenoh_shm (the same, payloads in zenoh's shared memory); comma-separated, or none.
    #[arg(long, value_delimiter = ',', default_value = "uds,udp,zenoh,zenoh_shm")]
    pub peers: Vec<String>,
    /// Print one JSON object (keys scenario, system, payload, raw_ring, uds, udp, zenoh, zenoh_shm, timer_only, in_process, pipeline, each with p50_us,
    /// p90_us, p99_us, p999_us, max_us, late_fraction; the rings and the pipeline also
    /// cpu_us_per_round_trip; ratio_p50_pipeline_over_raw, ratio_p50_pipeline_over_uds,
    /// ratio_p99_pipeline_over_uds (and so for every peer), ticks_per_s_lockstep, ...).
    #[arg(long)]
    pub json: bool,
}

/// Switch this process to SCHED_FIFO at `priority` (inherited by the
/// processes and threads it starts afterwards). A refusal is one line.
pub fn set_rt_priority(priority: u32) -> Result<(), CliError> {
    let p = libc::sched_param {
        sched_priority: priority as i32,
    };
    // SAFETY: sched_setscheduler reads the plain struct it is given.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) } != 0 {
        let e = std::io::Error::last_os_error();
        let why = if e.raw_os_error() == Some(libc::EPERM) {
            format!(
                "not permitted (EPERM): needs CAP_SYS_NICE or an RLIMIT_RTPRIO of at least {priority} (`ulimit -r {priority}`)"
            )
        } else {
            e.to_string()
        };
        return Err(CliError::bad(format!(
            "--rt-priority {priority}: cannot switch to SCHED_FIFO: {why}; run without --rt-priority"
        )));
    }
    Ok(())
}

/// One measured system.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct System {
    /// Round trip (timer_only: wake-up lateness).
    #[serde(flatten)]
    pub main: Dist,
    /// Ticks run.
    pub ticks: u64,
    /// Realtime: ticks without a command within one period.
    pub missed: Option<u64>,
    /// Loop rate: ticks per second from the first to the last publication of each episode.
    pub ticks_per_s: Option<f64>,
    /// Every hop (same keys as the pipeline's).
    pub hops: serde_json::Map<String, Value>,
    /// Peak RSS of each process [KiB].
    pub max_rss_kib: Option<Value>,
    /// CPU time of each process, start-up and files included [s].
    pub cpu_s: Option<Value>,
    /// CPU time of each process's tick loop [s] ([`refspread::transport::LoopCpu`]:
    /// `CLOCK_PROCESS_CPUTIME_ID` from the loop's first tick to its last, the
    /// trace files between episodes left out), the same window in every row.
    pub loop_cpu_s: Option<Value>,
    /// `loop_cpu_s` per round trip of each process and in total [us].
    pub cpu_us_per_round_trip: Option<Value>,
    /// Per-tick messages (sample and command) per second.
    pub messages_per_s: Option<f64>,
    /// A process was on the CPU for more than 90 % of the loop: it polls
    /// instead of blocking (its CPU per round trip shows what that costs).
    pub busy_polling: Option<bool>,
    /// Rings: the mean size of the samples the controller took and of the
    /// commands the plant took [bytes], as they came off the transport.
    pub bytes_per_message: Option<Value>,
    /// How the row was measured.
    pub note: String,
}

/// A process busier than this fraction of the loop's wall time polls.
const BUSY_FRACTION: f64 = 0.9;

/// The CPU per round trip of the three processes and in total [us], and
/// whether one of them was busy polling, from their CPU times over `wall_s`.
fn cpu_per_round_trip(cpu_s: [f64; 3], round_trips: u64, wall_s: f64) -> (Value, bool) {
    let per = |c: f64| c * 1e6 / round_trips.max(1) as f64;
    let busy = wall_s > 0.0 && cpu_s.iter().any(|c| *c > BUSY_FRACTION * wall_s);
    (
        json!({
            "plant": per(cpu_s[0]),
            "controller": per(cpu_s[1]),
            "analyzer": per(cpu_s[2]),
            "total": per(cpu_s.iter().sum()),
        }),
        busy,
    )
}

fn hop_value(d: &Dist) -> Value {
    serde_json::to_value(d).expect("plain data serializes")
}

fn progress(msg: &str) {
    refspread::say!("latency: {msg}");
}

fn check_stop() -> Result<(), CliError> {
    if stop_requested() {
        Err(CliError::interrupted(
            "latency: interrupted; every process was reaped and its iceoryx2 files removed",
        ))
    } else {
        Ok(())
    }
}

/// (a) The raw ring, or a peer: the ring's three nodes over `transport`,
/// with the payload sizes of the Bundle's system.
fn ring_row(
    m: &Measure,
    transport: Transport,
    run_id: &str,
    pins: [Option<usize>; 3],
    samples: u64,
) -> Result<System, CliError> {
    let (args, out) = (m.args, m.out.as_path());
    let exe = std::env::current_exe()
        .map_err(|e| CliError::internal(format!("cannot find this executable: {e}")))?;
    remove_run_files(run_id);
    let report = |role: Role| out.join(format!("ring-{transport}-{}.json", role.name()));
    let mut children = Children::new(run_id);
    for (role, cpu) in [
        (Role::Analyzer, pins[2]),
        (Role::Controller, pins[1]),
        (Role::Plant, pins[0]),
    ] {
        let mut c = Command::new(&exe);
        c.arg("latency-node")
            .arg("--role")
            .arg(role.name())
            .arg("--run-id")
            .arg(run_id)
            .arg("--bundle")
            .arg(&m.bundle)
            .arg("--pacing")
            .arg(args.pacing.as_str())
            .arg("--rate")
            .arg(m.rate.to_string())
            .arg("--samples")
            .arg(samples.to_string())
            .arg("--spin-us")
            .arg(args.process.spin_us.to_string())
            .arg("--wait-spin-us")
            .arg(if role == Role::Analyzer {
                "0".to_owned()
            } else {
                args.process.wait_spin_us(args.pacing).to_string()
            })
            .arg("--report")
            .arg(report(role))
            .arg("--transport")
            .arg(transport.as_str())
            .stdin(Stdio::null())
            .stdout(Stdio::null());
        if let Some(cpu) = cpu {
            c.arg("--cpu").arg(cpu.to_string());
        }
        children
            .spawn(role, c)
            .map_err(|e| CliError::internal(format!("cannot start the ring's {role}: {e}")))?;
    }
    let waited = children.wait(Restart::Never);
    drop(children); // reaps everything and removes the ring's iceoryx2 files
    match waited {
        Waited::AllOk => {}
        Waited::Failed(first, _) => {
            return Err(CliError::internal(format!(
                "latency: the {transport} ring's {} failed with exit code {} (see its message above); the others were stopped and run {run_id}'s files removed",
                first.role, first.code
            )));
        }
        Waited::Interrupted(_) => {
            check_stop().and(Err(CliError::interrupted("latency: interrupted")))?
        }
    }
    let read = |role: Role| -> Result<Value, CliError> {
        let p = report(role);
        let text = std::fs::read_to_string(&p)
            .map_err(|e| CliError::internal(format!("cannot read {}: {e}", p.display())))?;
        serde_json::from_str(&text)
            .map_err(|e| CliError::internal(format!("{} is not JSON: {e}", p.display())))
    };
    let p: ring::RingPlantReport = serde_json::from_value(read(Role::Plant)?)
        .map_err(|e| CliError::internal(format!("ring plant report: {e}")))?;
    let c: ring::RingPeerReport = serde_json::from_value(read(Role::Controller)?)
        .map_err(|e| CliError::internal(format!("ring controller report: {e}")))?;
    let a: ring::RingPeerReport = serde_json::from_value(read(Role::Analyzer)?)
        .map_err(|e| CliError::internal(format!("ring analyzer report: {e}")))?;
    if p.payload != m.payload {
        return Err(CliError::internal(format!(
            "latency: the {transport} ring sent {:?}, not the Bundle's {:?}",
            p.payload, m.payload
        )));
    }
    let mut main = p.round_trip;
    if args.pacing == Pacing::Realtime {
        // As the pipeline's plant counts it: commands later than 0.2 period, per tick.
        main.late_fraction = p.late as f64 / (p.ticks.saturating_sub(1)).max(1) as f64;
    }
    // The late fraction is a round-trip quantity: shown on that row only.
    let no_late = |d: &Dist| {
        hop_value(&Dist {
            late_fraction: f64::NAN,
            ..*d
        })
    };
    let mut hops = serde_json::Map::new();
    hops.insert(
        "plant_to_controller".into(),
        no_late(&p.plant_to_controller),
    );
    hops.insert(
        "controller_to_plant".into(),
        no_late(&p.controller_to_plant),
    );
    hops.insert("round_trip".into(), hop_value(&main));
    hops.insert("analyzer_lag".into(), no_late(&a.analyzer_lag));
    if args.pacing == Pacing::Realtime {
        hops.insert("plant_wake_lateness".into(), no_late(&p.wake_lateness));
    }
    let ticks_per_s = (p.wall_s > 0.0).then(|| (p.ticks - 1) as f64 / p.wall_s);
    let (cpu, busy) = cpu_per_round_trip(
        [p.loop_cpu_s, c.loop_cpu_s, a.loop_cpu_s],
        main.count,
        p.wall_s,
    );
    let what = match transport {
        Transport::Iceoryx2 => "pipeline ports and wake-ups".to_owned(),
        t => format!("{t} (`refspread latency-node --transport {t}`), the ring's protocol"),
    };
    Ok(System {
        main,
        ticks: p.ticks,
        missed: (args.pacing == Pacing::Realtime).then_some(p.missed),
        ticks_per_s,
        hops,
        max_rss_kib: Some(
            json!({"plant": p.max_rss_kib, "controller": c.max_rss_kib, "analyzer": a.max_rss_kib}),
        ),
        cpu_s: Some(json!({"plant": p.cpu_s, "controller": c.cpu_s, "analyzer": a.cpu_s})),
        loop_cpu_s: Some(
            json!({"plant": p.loop_cpu_s, "controller": c.loop_cpu_s, "analyzer": a.loop_cpu_s}),
        ),
        cpu_us_per_round_trip: Some(cpu),
        messages_per_s: ticks_per_s.map(|t| 2.0 * t),
        busy_polling: Some(busy),
        bytes_per_message: Some(json!({
            "sample": c.sample_bytes as f64 / c.samples.max(1) as f64,
            "command": p.command_bytes as f64 / p.commands_taken.max(1) as f64,
        })),
        note: format!(
            "3 processes, {what}, no computation; {} flow wait(s), {} overrun(s); controller answered {}, analyzer took {} samples and {} commands",
            p.flow_waits, p.overruns, c.commands, a.samples, a.commands
        ),
    })
}

/// (b) The timer-only loop, on the plant's CPU.
fn timer_only(m: &Measure, pins: [Option<usize>; 3], samples: u64) -> Result<System, CliError> {
    let (args, rate) = (m.args, m.rate);
    let period_ns = (1e9 / rate).round() as u64;
    let ticks = match args.pacing {
        Pacing::Realtime => samples,
        Pacing::Lockstep => samples.min((3.0 * rate).ceil() as u64 + 1),
    };
    let spin_ns = (args.process.spin_us * 1e3) as u64;
    let cpu = pins[0];
    let f = std::thread::scope(|s| {
        s.spawn(move || {
            if let Some(cpu) = cpu {
                let _ = pin_to_cpu(cpu);
            }
            timer_floor(period_ns, ticks, spin_ns, stop_requested)
        })
        .join()
    })
    .map_err(|_| CliError::internal("the timer-only loop panicked"))?;
    check_stop()?;
    let mut main = Dist::of(&f.lateness_ns, period_ns);
    main.late_fraction = f.late_fraction();
    let mut hops = serde_json::Map::new();
    hops.insert("wake_lateness".into(), hop_value(&main));
    Ok(System {
        main,
        ticks: f.ticks,
        missed: Some(f.missed),
        ticks_per_s: None,
        hops,
        max_rss_kib: None,
        cpu_s: None,
        loop_cpu_s: None,
        cpu_us_per_round_trip: None,
        messages_per_s: None,
        busy_polling: None,
        bytes_per_message: None,
        note: format!(
            "wake-up lateness at {rate} Hz (sleep to {} us before each deadline, then spin)",
            args.process.spin_us
        ),
    })
}

/// What the in-process episodes measured.
struct Threaded {
    /// Round trips [ns].
    rt: hdrhistogram::Histogram<u64>,
    ticks: u64,
    /// First to last publication, summed over episodes [ns].
    span_ns: u64,
    steps: u64,
    /// The analyzer's summary of the last episode.
    last: Option<refspread_analyzer::Summary>,
}

/// `episodes` in-process episodes on the Bundle of system `Y`.
struct Episodes(u32);

impl BundleVisitor for Episodes {
    type Output = Result<Threaded, CliError>;
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
        bundle: LoadedBundle<NX, NU>,
        scenario: Y::Scenario,
    ) -> refspread::transport::Result<Self::Output>
    where
        Y: refspread::system::System<NQ, NX, NC, NU>,
    {
        let setup = match Setup::<Y, NQ, NX, NC, NU>::new(&scenario) {
            Ok(s) => s,
            Err(e) => return Ok(Err(CliError::bad(e.to_string()))),
        };
        let runner = InProcess {
            setup: &setup,
            bundle: &bundle,
            sim: SimOptions::default(),
            strategy: setup.control().unspecified,
        };
        let (direction, eps) = setup.perturbation();
        let x0 = setup.initial_state(eps, &direction);
        let mut m = Threaded {
            rt: hist(),
            ticks: 0,
            span_ns: 0,
            steps: 0,
            last: None,
        };
        for _ in 0..self.0 {
            if let Err(e) = check_stop() {
                return Ok(Err(e));
            }
            let out = runner.run_threaded(x0);
            for w in out.samples.windows(2) {
                if w[1].command_tick == w[0].tick && w[1].command_received_ns != 0 {
                    m.rt.record(w[1].command_received_ns.saturating_sub(w[0].sent_ns).max(1))
                        .ok();
                }
            }
            if let (Some(a), Some(b)) = (out.samples.first(), out.samples.last()) {
                m.span_ns += b.sent_ns.saturating_sub(a.sent_ns);
                m.steps += out.samples.len() as u64 - 1;
            }
            m.ticks += out.samples.len() as u64;
            m.last = Some(out.summary);
        }
        Ok(Ok(m))
    }
}

/// (c) The in-process crossbeam pipeline (three threads, unpaced) on the
/// scenario's Bundle, of whichever system its header names.
fn in_process(m: &Measure, episodes: u32, period_ns: u64) -> Result<System, CliError> {
    let Threaded {
        rt,
        ticks,
        span_ns,
        steps,
        last,
    } = with_bundle(&m.bundle, Episodes(episodes))??;
    let main = Dist::of(&rt, period_ns);
    let mut hops = serde_json::Map::new();
    if let Some(s) = &last {
        for (k, p) in &s.latency_us {
            if *k == "round_trip" || *k == "analyzer_lag" {
                continue;
            }
            let v = serde_json::to_value(p).expect("plain data serializes");
            hops.insert(
                (*k).to_owned(),
                hop_value(&Dist::from_percentiles(&v, f64::NAN)),
            );
        }
    }
    hops.insert("round_trip".into(), hop_value(&main));
    Ok(System {
        main,
        ticks,
        missed: None,
        ticks_per_s: (span_ns > 0).then(|| steps as f64 / (span_ns as f64 * 1e-9)),
        hops,
        max_rss_kib: None,
        cpu_s: None,
        loop_cpu_s: None,
        cpu_us_per_round_trip: None,
        messages_per_s: None,
        busy_polling: None,
        bytes_per_message: None,
        note: format!(
            "3 threads over crossbeam bounded(1) channels, unpaced, {episodes} episode(s); round trip over all, other hops of the last episode"
        ),
    })
}

/// From the plant's trace: the round trips (sample k sent -> command k
/// received, read from sample k+1), and the loop's span and steps summed
/// over episodes (first to last publication of each; the trace writing
/// between episodes is not part of the loop).
fn trace_round_trips(path: &Path) -> Result<(Vec<u64>, u64, u64), CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::internal(format!("cannot read {}: {e}", path.display())))?;
    let mut rts = vec![];
    let (mut span, mut steps) = (0u64, 0u64);
    // (episode, tick, sent) of the previous row, and the episode's first publication.
    let mut prev: Option<(u32, u64, u64)> = None;
    let mut first_sent = 0u64;
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() < 12 {
            continue;
        }
        let (Ok(ep), Ok(tick), Ok(cmd_tick), Ok(sent), Ok(received)) = (
            f[0].parse::<u32>(),
            f[1].parse::<u64>(),
            f[8].parse::<i64>(),
            f[10].parse::<u64>(),
            f[11].parse::<u64>(),
        ) else {
            continue;
        };
        match prev {
            Some((pe, pt, ps)) if pe == ep => {
                if cmd_tick == pt as i64 && received != 0 {
                    rts.push(received.saturating_sub(ps).max(1));
                }
                steps += 1;
            }
            Some((_, _, ps)) => {
                span += ps.saturating_sub(first_sent);
                first_sent = sent;
            }
            None => first_sent = sent,
        }
        prev = Some((ep, tick, sent));
    }
    if let Some((_, _, ps)) = prev {
        span += ps.saturating_sub(first_sent);
    }
    Ok((rts, span, steps))
}

/// (d) The real pipeline on the scenario's Bundle.
fn pipeline(m: &Measure, run_id: &str, episodes: u32, period_ns: u64) -> Result<System, CliError> {
    let (args, out, bundle) = (m.args, m.out.as_path(), m.bundle.as_path());
    let run_args = RunArgs {
        scenario: ScenarioArgs::default(),
        pacing: args.pacing,
        episodes,
        out: Some(out.to_path_buf()),
        run_id: Some(run_id.to_owned()),
        bundle: Some(bundle.to_path_buf()),
        process: ProcessArgs {
            rt_priority: None, // already set on this process, inherited
            ..args.process.clone()
        },
        no_restart: true,
        max_restarts: 0,
        timing: Default::default(),
        connect_timeout: 30.0,
        json: true,
        transport: Default::default(),
    };
    let j = execute(&run_args)?;
    let (rts, span, steps) = trace_round_trips(&out.join("plant-trace.csv"))?;
    let mut rt_hist = hist();
    for v in rts {
        rt_hist.record(v).ok();
    }
    let ticks = j["ticks"].as_u64().unwrap_or(0);
    let late_fraction = match args.pacing {
        Pacing::Realtime => {
            j["late"].as_u64().unwrap_or(0) as f64
                / ticks.saturating_sub(episodes as u64).max(1) as f64
        }
        Pacing::Lockstep => Dist::of(&rt_hist, period_ns).late_fraction,
    };
    let main = Dist::from_percentiles(&j["latency_us"]["round_trip"], late_fraction);
    let mut hops = serde_json::Map::new();
    if let Some(l) = j["latency_us"].as_object() {
        for (k, v) in l {
            let late = if k == "round_trip" {
                late_fraction
            } else {
                f64::NAN
            };
            hops.insert(k.clone(), hop_value(&Dist::from_percentiles(v, late)));
        }
    }
    if args.pacing == Pacing::Realtime {
        hops.insert(
            "plant_wake_lateness".into(),
            hop_value(&Dist::from_percentiles(
                &j["plant_wake_lateness_us"],
                f64::NAN,
            )),
        );
    }
    let ticks_per_s = (span > 0).then(|| steps as f64 / (span as f64 * 1e-9));
    let cpu_of = |r: &str| j["loop_cpu_s"][r].as_f64().unwrap_or(f64::NAN);
    let (cpu, busy) = cpu_per_round_trip(
        [cpu_of("plant"), cpu_of("controller"), cpu_of("analyzer")],
        main.count,
        j["wall_s"].as_f64().unwrap_or(0.0),
    );
    Ok(System {
        main,
        ticks,
        missed: (args.pacing == Pacing::Realtime).then(|| j["missed"].as_u64().unwrap_or(0)),
        ticks_per_s,
        hops,
        max_rss_kib: Some(j["max_rss_kib"].clone()),
        cpu_s: Some(j["cpu_s"].clone()),
        loop_cpu_s: Some(j["loop_cpu_s"].clone()),
        cpu_us_per_round_trip: Some(cpu),
        messages_per_s: ticks_per_s.map(|t| 2.0 * t),
        busy_polling: Some(busy),
        bytes_per_message: None,
        note: format!(
            "refspread run {run_id}: {episodes} episode(s), late {}, missed {}, overruns {}, bit-identical {}",
            j["late"], j["missed"], j["overruns"], j["bit_identical_to_in_process"]
        ),
    })
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

/// The peers of `--peers`, in the order given (`none`: no peer).
fn peers_of(names: &[String]) -> Result<Vec<Transport>, CliError> {
    let mut out = vec![];
    for n in names {
        if n == "none" {
            continue;
        }
        match n.parse::<Transport>() {
            Ok(Transport::Iceoryx2) | Err(_) => {
                return Err(CliError::bad(format!(
                    "--peers {n}: unknown peer (expected uds, udp, zenoh, zenoh_shm or none)"
                )));
            }
            Ok(t) if !out.contains(&t) => out.push(t),
            Ok(_) => {}
        }
    }
    Ok(out)
}

/// The run id suffix of a ring (at most 5 characters, see `--run-id`).
fn ring_suffix(t: Transport) -> &'static str {
    match t {
        Transport::Iceoryx2 => "ring",
        Transport::Uds => "uds",
        Transport::Udp => "udp",
        Transport::Zenoh => "zen",
        Transport::ZenohShm => "zsh",
    }
}

/// The JSON key of a ring's row.
fn row_key(t: Transport) -> &'static str {
    match t {
        Transport::Iceoryx2 => "raw_ring",
        t => t.as_str(),
    }
}

/// What every measured system shares: the options, the rate, the
/// scenario's Bundle and its payload sizes, the output directory.
struct Measure<'a> {
    args: &'a LatencyArgs,
    /// Control rate [Hz] (`--rate`, or the scenario's).
    rate: f64,
    /// The scenario's name.
    scenario: String,
    /// Its registered system (`plank-block`, `tripod`).
    system: &'static str,
    /// Its Bundle in `out`.
    bundle: PathBuf,
    /// The payload sizes of its system.
    payload: Payload,
    out: PathBuf,
}

/// `refspread latency`.
pub fn main(args: &LatencyArgs) -> Result<(), CliError> {
    install_signal_handlers();
    let mut args = args.clone();
    if args.max {
        args.pacing = Pacing::Lockstep;
    }
    let args = &args;
    let scenario = ScenarioArgs {
        scenario: args.scenario.clone(),
        case: args.case.clone(),
        rate: args.rate,
        ..ScenarioArgs::default()
    }
    .resolve()?;
    let rate = scenario.rate_hz();
    let peers = peers_of(&args.peers)?;
    let pins = args.process.apply()?;
    let base = args.run_id.clone().unwrap_or_else(|| {
        let id = default_run_id();
        format!("l{}", &id[1..])
    });
    if base.len() + 5 > MAX_RUN_ID_LEN {
        return Err(CliError::bad(format!(
            "--run-id {base}: at most {} characters (the ring and the pipeline append -ring / -pipe)",
            MAX_RUN_ID_LEN - 5
        )));
    }
    validate_run_id(&base)?;
    let (ring_id, pipe_id) = (format!("{base}-ring"), format!("{base}-pipe"));
    let ring_ids = |t: Transport| format!("{base}-{}", ring_suffix(t));
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("refspread-out").join(&base));
    crate::output::ensure_dir(&out)?;
    let samples = args.samples.unwrap_or(match args.pacing {
        Pacing::Lockstep => 30010,
        Pacing::Realtime => 3001,
    });
    let period_ns = (1e9 / rate).round() as u64;

    progress(&format!(
        "scenario {}, {} at {rate} Hz, {samples} ticks per loop, pin {}, wait spin {} us, {}; load average {}",
        scenario.name(),
        args.pacing,
        args.process.pin,
        args.process.wait_spin_us(args.pacing),
        args.process
            .rt_priority
            .map_or("SCHED_OTHER".to_owned(), |p| format!("SCHED_FIFO {p}")),
        load_average()
    ));
    progress("preparing the Bundle");
    let prepared = prepare_bundle(&scenario, &out)?;
    let bundle = PathBuf::from(&prepared.path);
    let m = Measure {
        args,
        rate,
        scenario: scenario.name().to_owned(),
        system: scenario.system().name(),
        payload: payload_of(&bundle)?,
        bundle,
        out,
    };
    let per_episode = u64::from(prepared.ticks) + 1;
    let episodes = samples.div_ceil(per_episode).max(1) as u32;

    progress(&format!(
        "(a) raw iceoryx2 ring, run {ring_id}, {} + {} byte messages",
        m.payload.sample_bytes, m.payload.command_bytes
    ));
    let ring = ring_row(&m, Transport::Iceoryx2, &ring_id, pins, samples)?;
    check_stop()?;
    let mut peer_rows = vec![];
    for t in peers {
        let id = ring_ids(t);
        progress(&format!("(a') peer {t}, run {id}"));
        peer_rows.push((t, ring_row(&m, t, &id, pins, samples)?));
        check_stop()?;
    }
    progress("(b) timer-only loop");
    let timer = timer_only(&m, pins, samples)?;
    progress(&format!(
        "(c) in-process crossbeam pipeline, {episodes} episode(s)"
    ));
    let inproc = in_process(&m, episodes, period_ns)?;
    progress(&format!(
        "(d) three-process pipeline, run {pipe_id}, {episodes} episode(s)"
    ));
    let pipe = pipeline(&m, &pipe_id, episodes, period_ns)?;

    let j = report_json(&m, samples, &ring, &peer_rows, &timer, &inproc, &pipe);
    if args.json {
        println!("{j}");
    } else {
        print!("{}", report_text(&j, args));
    }
    Ok(())
}

fn report_json(
    m: &Measure,
    samples: u64,
    ring: &System,
    peers: &[(Transport, System)],
    timer: &System,
    inproc: &System,
    pipe: &System,
) -> Value {
    let args = m.args;
    let lockstep = args.pacing == Pacing::Lockstep;
    let ratio_p50 = pipe.main.p50_us / ring.main.p50_us;
    let ratio_tps = match (pipe.ticks_per_s, ring.ticks_per_s) {
        (Some(p), Some(r)) if lockstep => Some(p / r),
        _ => None,
    };
    let excess = pipe.main.late_fraction - timer.main.late_fraction;
    let targets = if lockstep {
        json!({
            "p50_ratio_at_most_1_3": ratio_p50 <= 1.3,
            "ticks_per_s_at_least_70_percent": ratio_tps.map(|r| r >= 0.7),
        })
    } else {
        json!({
            "late_excess_at_most_1_pp": excess <= 0.01,
            "zero_missed": pipe.missed == Some(0),
        })
    };
    let mut j = json!({
        "scenario": m.scenario,
        "system": m.system,
        "payload": m.payload,
        "pacing": args.pacing.as_str(),
        "rate_hz": m.rate,
        "samples": samples,
        "pin": args.process.pin,
        "spin_us": args.process.spin_us,
        "wait_spin_us": args.process.wait_spin_us(args.pacing),
        "rt_priority": args.process.rt_priority,
        "load_average": load_average(),
        "cpus": refspread::transport::allowed_cpus().len(),
        "raw_ring": ring,
        "timer_only": timer,
        "in_process": inproc,
        "pipeline": pipe,
        "ratio_p50_pipeline_over_raw": ratio_p50,
        "ticks_per_s_lockstep": if lockstep { pipe.ticks_per_s } else { None },
        "ticks_per_s_raw_ring_lockstep": if lockstep { ring.ticks_per_s } else { None },
        "ratio_ticks_per_s_pipeline_over_raw": ratio_tps,
        "late_fraction_pipeline_minus_timer": excess,
        "targets": targets,
        "out": m.out.display().to_string(),
    });
    for (t, row) in peers {
        let key = row_key(*t);
        j[key] = serde_json::to_value(row).expect("plain data serializes");
        j[format!("ratio_p50_pipeline_over_{key}")] = json!(pipe.main.p50_us / row.main.p50_us);
        j[format!("ratio_p99_pipeline_over_{key}")] = json!(pipe.main.p99_us / row.main.p99_us);
    }
    j["ratio_p99_pipeline_over_raw_ring"] = json!(pipe.main.p99_us / ring.main.p99_us);
    if let Some((_, uds)) = peers.iter().find(|(t, _)| *t == Transport::Uds) {
        let total = |s: &System| {
            s.cpu_us_per_round_trip
                .as_ref()
                .and_then(|c| c["total"].as_f64())
                .unwrap_or(f64::NAN)
        };
        j["targets"]["p50_and_p99_at_most_uds"] =
            json!(pipe.main.p50_us <= uds.main.p50_us && pipe.main.p99_us <= uds.main.p99_us);
        j["targets"]["cpu_per_round_trip_at_most_uds"] = json!(total(pipe) <= total(uds));
    }
    j
}

/// The rows of the text report, in order (those not measured are skipped).
const ROWS: [&str; 8] = [
    "raw_ring",
    "uds",
    "udp",
    "zenoh",
    "zenoh_shm",
    "timer_only",
    "in_process",
    "pipeline",
];

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn report_text(j: &Value, args: &LatencyArgs) -> String {
    let mut s = format!(
        "refspread latency: scenario {} (system {}, {} + {} byte messages), {} at {} Hz, {} ticks per loop, pin {}, wait spin {} us, {}, load average {}\n\n",
        j["scenario"].as_str().unwrap_or("?"),
        j["system"].as_str().unwrap_or("?"),
        j["payload"]["sample_bytes"],
        j["payload"]["command_bytes"],
        j["pacing"].as_str().unwrap_or("?"),
        j["rate_hz"],
        j["samples"],
        args.process.pin,
        args.process.wait_spin_us(args.pacing),
        args.process
            .rt_priority
            .map_or("SCHED_OTHER".to_owned(), |p| format!("SCHED_FIFO {p}")),
        j["load_average"].as_str().unwrap_or("?")
    );
    s.push_str(&format!(
        "{:<11} {:<22} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8}\n",
        "[us]", "hop", "count", "p50", "p90", "p99", "p99.9", "max", "late %"
    ));
    for sys in ROWS {
        let hops = &j[sys]["hops"];
        let order = [
            "plant_to_controller",
            "controller_compute",
            "controller_to_plant",
            "round_trip",
            "analyzer_lag",
            "plant_wake_lateness",
            "wake_lateness",
        ];
        for hop in order {
            let h = &hops[hop];
            if h.is_null() {
                continue;
            }
            let late = f(&h["late_fraction"]);
            s.push_str(&format!(
                "{:<11} {:<22} {:>8} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>8}\n",
                sys,
                hop,
                h["count"].as_u64().unwrap_or(0),
                f(&h["p50_us"]),
                f(&h["p90_us"]),
                f(&h["p99_us"]),
                f(&h["p999_us"]),
                f(&h["max_us"]),
                if late.is_finite() {
                    format!("{:.2}", late * 100.0)
                } else {
                    String::new()
                }
            ));
        }
    }
    s.push('\n');
    s.push_str(&format!(
        "{:<11} {:>10} {:>10} {:>10} {:>10}  (CPU per round trip [us])\n",
        "", "plant", "controller", "analyzer", "total"
    ));
    for sys in ROWS {
        let c = &j[sys]["cpu_us_per_round_trip"];
        if c.is_null() {
            continue;
        }
        s.push_str(&format!(
            "{sys:<11} {:>10.2} {:>10.2} {:>10.2} {:>10.2}{}\n",
            f(&c["plant"]),
            f(&c["controller"]),
            f(&c["analyzer"]),
            f(&c["total"]),
            if j[sys]["busy_polling"] == true {
                "  BUSY POLLING"
            } else {
                ""
            }
        ));
    }
    s.push('\n');
    for sys in ROWS {
        if sys == "timer_only" || j[sys].is_null() {
            continue;
        }
        if let Some(t) = j[sys]["ticks_per_s"].as_f64() {
            s.push_str(&format!(
                "{sys:<11} {t:>10.0} ticks/s  ({})\n",
                j[sys]["note"].as_str().unwrap_or("")
            ));
        } else {
            s.push_str(&format!(
                "{sys:<11} {:>10}          ({})\n",
                "",
                j[sys]["note"].as_str().unwrap_or("")
            ));
        }
    }
    s.push_str(&format!(
        "timer_only  {}\n\n",
        j["timer_only"]["note"].as_str().unwrap_or("")
    ));
    let yes = |v: &Value| match v.as_bool() {
        Some(true) => "met",
        Some(false) => "NOT met",
        None => "n/a",
    };
    s.push_str(&format!(
        "round-trip p50 pipeline / raw ring: {:.2} (lockstep target <= 1.3: {})\n",
        f(&j["ratio_p50_pipeline_over_raw"]),
        if args.pacing == Pacing::Lockstep {
            yes(&j["targets"]["p50_ratio_at_most_1_3"])
        } else {
            "lockstep only"
        }
    ));
    if args.pacing == Pacing::Lockstep {
        s.push_str(&format!(
            "ticks/s pipeline / raw ring: {:.2} (target >= 0.70: {})\n",
            f(&j["ratio_ticks_per_s_pipeline_over_raw"]),
            yes(&j["targets"]["ticks_per_s_at_least_70_percent"])
        ));
    } else {
        s.push_str(&format!(
            "late fraction pipeline - timer-only: {:+.2} percentage points (target <= 1: {}); missed: pipeline {}, raw ring {}, timer {} (target 0: {})\n",
            f(&j["late_fraction_pipeline_minus_timer"]) * 100.0,
            yes(&j["targets"]["late_excess_at_most_1_pp"]),
            j["pipeline"]["missed"],
            j["raw_ring"]["missed"],
            j["timer_only"]["missed"],
            yes(&j["targets"]["zero_missed"])
        ));
    }
    for key in ["raw_ring", "uds", "udp", "zenoh", "zenoh_shm"] {
        let p50 = &j[format!("ratio_p50_pipeline_over_{key}")];
        if !p50.is_null() {
            s.push_str(&format!(
                "pipeline / {key}: p50 {:.2}, p99 {:.2}\n",
                f(p50),
                f(&j[format!("ratio_p99_pipeline_over_{key}")])
            ));
        }
    }
    if let Some(t) = j["targets"]["p50_and_p99_at_most_uds"].as_bool() {
        s.push_str(&format!(
            "pipeline round trip p50 and p99 <= uds: {}; CPU per round trip <= uds: {}\n",
            yes(&json!(t)),
            yes(&j["targets"]["cpu_per_round_trip_at_most_uds"])
        ));
    }
    s.push_str(&format!(
        "max RSS [KiB]: pipeline {}, raw ring {}\nfiles: {}\n",
        j["pipeline"]["max_rss_kib"],
        j["raw_ring"]["max_rss_kib"],
        j["out"].as_str().unwrap_or("?")
    ));
    s
}
